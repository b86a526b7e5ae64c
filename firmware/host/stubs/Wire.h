/* Wire.h stand-in: the test injects what an I2C master writes and reads. */
#ifndef TDLAB_STUB_WIRE_H
#define TDLAB_STUB_WIRE_H
#include "Arduino.h"
struct StubWire {
    void (*receive)(int) = nullptr;
    void (*request)(void) = nullptr;
    std::deque<uint8_t> in;
    std::vector<uint8_t> out;
    int address = -1;
    void begin(int a) { address = a; }
    void onReceive(void (*f)(int)) { receive = f; }
    void onRequest(void (*f)(void)) { request = f; }
    int available() { return (int)in.size(); }
    int read() {
        int b = in.front();
        in.pop_front();
        return b;
    }
    size_t write(const uint8_t *data, size_t n) {
        out.insert(out.end(), data, data + n);
        return n;
    }
};
extern StubWire Wire;
#endif
