/* Servo.h stand-in: records each pin's pulse width (0 = detached). */
#ifndef TDLAB_STUB_SERVO_H
#define TDLAB_STUB_SERVO_H
extern int stub_servo_us[64];
class Servo {
    int pin_ = -1;
  public:
    void attach(int pin) { pin_ = pin; stub_servo_us[pin] = 1500; }
    void detach() { if (pin_ >= 0) stub_servo_us[pin_] = 0; pin_ = -1; }
    void writeMicroseconds(int us) { if (pin_ >= 0) stub_servo_us[pin_] = us; }
};
#endif
