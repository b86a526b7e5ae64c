/*
 * sketch_host.cpp - runs tdlab_robot.ino itself on a computer against stand-ins of the Arduino core
 * (firmware/host/stubs), for tdlab's tests.  One request per line on stdin, one answer line:
 *   ms N            set millis() ("ok")
 *   loop            run loop() once ("ok")
 *   serial HEX      bytes arriving on the serial port ("ok")
 *   out             what the sketch wrote to the serial port since the last "out" (hex, or -)
 *   i2c HEX         an I2C master writes these bytes (the receive callback runs) ("ok")
 *   request         an I2C master reads: what the request callback wrote (hex)
 *   pin P LEVEL     set a digital input ("ok")
 *   servos          left_us right_us (0 = detached)
 * Build: c++ -std=c++11 -I firmware/host/stubs -I firmware/tdlab_robot firmware/host/sketch_host.cpp
 */
#include <stdio.h>
#include <string.h>

#include "Arduino.h"
#include "Servo.h"
#include "Wire.h"

unsigned long stub_millis = 0;
int stub_pin_level[64];
volatile uint8_t stub_pin_input[64];
int stub_servo_us[64];
StubSerial Serial;
StubWire Wire;

#include "tdlab_robot.ino"

static void hex_out(const std::vector<uint8_t> &data) {
    if (data.empty()) printf("-");
    for (uint8_t b : data) printf("%02x", b);
    printf("\n");
}

static std::vector<uint8_t> hex_in(const char *text) {
    std::vector<uint8_t> bytes;
    unsigned int b;
    while (text[0] && text[1] && sscanf(text, "%2x", &b) == 1) {
        bytes.push_back((uint8_t)b);
        text += 2;
    }
    return bytes;
}

int main() {
    for (int i = 0; i < 64; i++) stub_pin_level[i] = HIGH; /* whiskers open: pulled up */
    setup();
    char line[4096];
    while (fgets(line, sizeof line, stdin)) {
        char verb[16] = {0}, arg[4000] = {0};
        unsigned long a = 0, b = 0;
        line[strcspn(line, "\r\n")] = 0;
        if (sscanf(line, "%15s %3999s", verb, arg) < 1) continue;
        if (!strcmp(verb, "ms")) {
            sscanf(arg, "%lu", &a);
            stub_millis = a;
            printf("ok\n");
        } else if (!strcmp(verb, "loop")) {
            loop();
            printf("ok\n");
        } else if (!strcmp(verb, "serial")) {
            for (uint8_t x : hex_in(arg)) Serial.in.push_back(x);
            printf("ok\n");
        } else if (!strcmp(verb, "out")) {
            hex_out(Serial.out);
            Serial.out.clear();
        } else if (!strcmp(verb, "i2c")) {
            std::vector<uint8_t> bytes = hex_in(arg);
            for (uint8_t x : bytes) Wire.in.push_back(x);
            Wire.receive((int)bytes.size());
            printf("ok\n");
        } else if (!strcmp(verb, "request")) {
            Wire.out.clear();
            Wire.request();
            hex_out(Wire.out);
        } else if (!strcmp(verb, "pin")) {
            sscanf(line, "%*s %lu %lu", &a, &b);
            stub_pin_level[a] = (int)b;
            stub_pin_input[a] = (uint8_t)(b ? 1 : 0);
            printf("ok\n");
        } else if (!strcmp(verb, "servos")) {
            printf("%d %d\n", stub_servo_us[LEFT_SERVO_PIN], stub_servo_us[RIGHT_SERVO_PIN]);
        } else {
            printf("?\n");
        }
        fflush(stdout);
    }
    return 0;
}
