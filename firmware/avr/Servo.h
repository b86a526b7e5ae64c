/*
 * Servo.h - tdlab's own Timer1 servo driver for the ATmega328P (Debian ships no Arduino Servo library).
 *
 * The subset of the Arduino Servo API that tdlab_robot.ino uses: attach(pin), detach(),
 * writeMicroseconds(us).  Timer1 counts at 2 MHz (prescaler 8 at 16 MHz, 0.5 µs a tick); its
 * compare-A interrupt raises each attached servo's pin in turn for its pulse width, then waits for
 * the rest of a 20 ms frame (50 Hz), as hobby servos expect.  Pins are driven through their port
 * registers in the interrupt, so a pulse is as long as asked to within a few CPU cycles.
 * Built by firmware/Makefile only; the Arduino IDE uses its own Servo library instead.
 */
#ifndef TDLAB_SERVO_H
#define TDLAB_SERVO_H

#include <stdint.h>

#ifndef TDLAB_SERVO_MAX
#define TDLAB_SERVO_MAX 4 /* servos one Timer1 drives (each takes at most 2.5 ms of the 20 ms frame) */
#endif
#define TDLAB_SERVO_FRAME_US 20000
#define TDLAB_SERVO_MIN_US 500
#define TDLAB_SERVO_MAX_US 2500

class Servo {
  public:
    Servo();
    uint8_t attach(int pin); /* drive `pin` (1500 µs until told otherwise); returns the channel, 255 if full */
    void detach();           /* the pin goes LOW and stays LOW: a detached servo gets no pulse */
    void writeMicroseconds(int us); /* clamped to 500 ... 2500 µs */
    bool attached() const;

  private:
    uint8_t channel_;
};

#endif
