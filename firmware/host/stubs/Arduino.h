/* Arduino.h stand-in: just enough of the Arduino core to compile and run tdlab_robot.ino on a computer. */
#ifndef TDLAB_STUB_ARDUINO_H
#define TDLAB_STUB_ARDUINO_H
#include <stddef.h>
#include <stdint.h>

#include <deque>
#include <vector>

#define HIGH 1
#define LOW 0
#define INPUT 0
#define OUTPUT 1
#define SDA 18 /* A4 on the Uno */
#define SCL 19 /* A5 */

extern unsigned long stub_millis;
extern int stub_pin_level[64];
inline unsigned long millis() { return stub_millis; }
inline void pinMode(uint8_t, uint8_t) {}
inline int digitalRead(uint8_t pin) { return stub_pin_level[pin]; }
inline void digitalWrite(uint8_t, uint8_t) {}
inline void delayMicroseconds(unsigned int) {}
inline unsigned long pulseIn(uint8_t, uint8_t, unsigned long) { return 0; }
/* micros() runs on by 1 ms a call, so that a wait for an echo that never comes times out */
inline unsigned long micros() {
    static unsigned long t = 0;
    return t += 1000;
}
/* a pin's input register: one byte per pin, bit 0 its level (set with stub_pin_level by sketch_host) */
extern volatile uint8_t stub_pin_input[64];
inline uint8_t digitalPinToPort(uint8_t pin) { return pin; }
inline uint8_t digitalPinToBitMask(uint8_t) { return 1; }
inline volatile uint8_t *portInputRegister(uint8_t port) { return &stub_pin_input[port]; }
inline void noInterrupts() {}
inline void interrupts() {}

struct StubSerial {
    std::deque<uint8_t> in;
    std::vector<uint8_t> out;
    void begin(long) {}
    int available() { return (int)in.size(); }
    int read() {
        int b = in.front();
        in.pop_front();
        return b;
    }
    size_t write(uint8_t b) {
        out.push_back(b);
        return 1;
    }
    size_t write(const uint8_t *data, size_t n) {
        out.insert(out.end(), data, data + n);
        return n;
    }
};
extern StubSerial Serial;
#endif
