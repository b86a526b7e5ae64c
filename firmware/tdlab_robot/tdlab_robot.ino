/*
 * tdlab_robot.ino - the motor controller of the thesis robot (Arduino Uno + Parallax robotics shield).
 *
 * Speaks both links at once:
 *   I2C slave at address 0x04 (A4 = SDA, A5 = SCL):
 *     - one byte = the thesis' command code (1 forward, 2 left, 3 right, 4 backward, 5 nothing,
 *       any other value stops and detaches the servos), so the thesis' Pi program works unchanged;
 *     - 6 to 32 bytes = a framed body (tdlab_frame.h); the reply is read with one 32-byte read.
 *   USB serial at 115200 baud: COBS frames delimited by 0x00, checked by CRC-16/XMODEM.
 *
 * Nothing blocks: the I2C callbacks only copy bytes; loop() runs the frames, ends motions on time
 * (millis(), no delay()) and enforces the watchdog: no valid command for TDLAB_WATCHDOG_MS (500 ms)
 * detaches the servos once the running motion (at most 600 ms) has ended, so a crashed or
 * unplugged computer cannot leave the robot driving.
 * The rules themselves are in tdlab_robot_core.h (plain C, tested on the host by tdlab's suite).
 *
 * Optional sensors on the Arduino (sensors.source: link): set TDLAB_N_RAYS > 0 and the HC-SR04
 * pins below; whiskers on pins 5 and 7 (Parallax whisker kit: contact pulls the pin LOW).
 */
#include <Servo.h>
#include <Wire.h>

#include "tdlab_robot_core.h"

#define I2C_ADDRESS 0x04
#define SERIAL_BAUD 115200
#define LEFT_SERVO_PIN 13
#define RIGHT_SERVO_PIN 12
#define LEFT_WHISKER_PIN 5
#define RIGHT_WHISKER_PIN 7
#define TDLAB_N_RAYS 0 /* HC-SR04s wired to the Arduino; 0 = the Pi reads them (sensors.source: gpio) */
#define ECHO_TIMEOUT_US 25000UL /* about 4.3 m there and back */
#define MAX_RANGE_MM 4000

#if TDLAB_N_RAYS > 0
static const uint8_t TRIGGER_PINS[TDLAB_N_RAYS] = {8};
static const uint8_t ECHO_PINS[TDLAB_N_RAYS] = {9};
#endif

static tdlab_robot robot;
static tdlab_sensors sensors;
static Servo left_servo, right_servo;
static uint16_t attached_left = 0, attached_right = 0;

/* I2C: bytes handed from the callbacks to loop() */
static volatile uint8_t i2c_in[TDLAB_MAX_BODY];
static volatile uint8_t i2c_in_len = 0;
static volatile uint8_t i2c_in_ready = 0;
static uint8_t i2c_reply[32];
static volatile uint8_t i2c_reply_len = 0;

/* serial: one frame being received */
static uint8_t serial_in[TDLAB_MAX_ENCODED + 1];
static uint8_t serial_in_len = 0;
static uint8_t serial_overflow = 0;

static void on_i2c_receive(int count) {
    uint8_t n = 0;
    while (Wire.available()) {
        uint8_t byte = (uint8_t)Wire.read();
        if (n < TDLAB_MAX_BODY) i2c_in[n++] = byte;
    }
    i2c_in_len = n;
    i2c_in_ready = 1; /* handled in loop(): no motion, no delay() in an interrupt */
    (void)count;
}

static void on_i2c_request(void) {
    uint8_t out[32] = {0};
    for (uint8_t i = 0; i < i2c_reply_len && i < 32; i++) out[i] = i2c_reply[i];
    Wire.write(out, 32); /* padded with 0x00 after the crc */
}

/* Give one servo its pulse width (TDLAB_PULSE_DETACHED: detach); `current` remembers what it has. */
static void apply_servo(Servo &servo, uint8_t pin, uint16_t &current, uint16_t pulse_us) {
    if (pulse_us == TDLAB_PULSE_DETACHED) {
        if (current) servo.detach();
    } else {
        if (!current) servo.attach(pin);
        if (current != pulse_us) servo.writeMicroseconds(pulse_us);
    }
    current = pulse_us;
}

static void apply_servos(void) {
    uint16_t l, r;
    tdlab_robot_pulses(&robot, &l, &r);
    apply_servo(left_servo, LEFT_SERVO_PIN, attached_left, l);
    apply_servo(right_servo, RIGHT_SERVO_PIN, attached_right, r);
}

static void read_sensors(uint32_t now) {
    sensors.whiskers = (uint8_t)((digitalRead(LEFT_WHISKER_PIN) == LOW ? 1 : 0) |
                                 (digitalRead(RIGHT_WHISKER_PIN) == LOW ? 2 : 0));
#if TDLAB_N_RAYS > 0
    /* one sensor per call, in turn, so that they never hear each other's echoes; pulseIn() holds
       loop() for up to ECHO_TIMEOUT_US (25 ms); the 64-byte serial buffer holds what arrives meanwhile,
       since the computer sends one short frame and waits for its answer */
    static uint8_t next = 0;
    static uint32_t last_ping = 0;
    if (now - last_ping >= 30) {
        last_ping = now;
        digitalWrite(TRIGGER_PINS[next], HIGH);
        delayMicroseconds(10);
        digitalWrite(TRIGGER_PINS[next], LOW);
        unsigned long echo_us = pulseIn(ECHO_PINS[next], HIGH, ECHO_TIMEOUT_US);
        uint32_t mm = (uint32_t)(echo_us * 343UL / 2000UL);
        sensors.distance_mm[next] = echo_us == 0 ? TDLAB_NO_ECHO : (mm > MAX_RANGE_MM ? TDLAB_OUT_OF_RANGE : (uint16_t)mm);
        sensors.measured_ms[next] = millis();
        sensors.measured[next] = 1;
        next = (uint8_t)((next + 1) % TDLAB_N_RAYS);
    }
#else
    (void)now;
#endif
}

static void handle_serial_frame(uint32_t now) {
    uint8_t body[TDLAB_MAX_BODY], reply[TDLAB_MAX_BODY], encoded[TDLAB_MAX_ENCODED];
    size_t n = serial_overflow ? 0 : tdlab_cobs_decode(serial_in, serial_in_len, body);
    if (n == 0) {
        robot.rejected++;
        return;
    }
    size_t m = tdlab_robot_on_body(&robot, body, n, now, &sensors, reply);
    if (m > 0) {
        size_t e = tdlab_cobs_encode(reply, m, encoded);
        Serial.write(encoded, e);
        Serial.write((uint8_t)0);
    }
}

void setup(void) {
    pinMode(LEFT_WHISKER_PIN, INPUT);
    pinMode(RIGHT_WHISKER_PIN, INPUT);
#if TDLAB_N_RAYS > 0
    for (uint8_t i = 0; i < TDLAB_N_RAYS; i++) {
        pinMode(TRIGGER_PINS[i], OUTPUT);
        pinMode(ECHO_PINS[i], INPUT);
    }
#endif
    sensors.n_rays = TDLAB_N_RAYS;
    tdlab_robot_init(&robot, TDLAB_WATCHDOG_MS);
    Serial.begin(SERIAL_BAUD);
    Wire.begin(I2C_ADDRESS);
    /* Wire.begin() turns on the ATmega's internal pull-ups, to 5 V; the Pi's pins take 3.3 V only.
       Turn them off: the Pi's own 1.8 kΩ pull-ups to 3.3 V hold the lines (docs/robot-hardware.md). */
    digitalWrite(SDA, LOW);
    digitalWrite(SCL, LOW);
    Wire.onReceive(on_i2c_receive);
    Wire.onRequest(on_i2c_request);
}

void loop(void) {
    uint32_t now = millis();
    read_sensors(now);

    if (i2c_in_ready) {
        uint8_t body[TDLAB_MAX_BODY], reply[TDLAB_MAX_BODY];
        noInterrupts();
        uint8_t n = i2c_in_len;
        for (uint8_t i = 0; i < n; i++) body[i] = i2c_in[i];
        i2c_in_ready = 0;
        interrupts();
        if (n == 1) {
            tdlab_robot_on_code(&robot, body[0], now);
        } else {
            size_t m = tdlab_robot_on_body(&robot, body, n, now, &sensors, reply);
            noInterrupts();
            for (uint8_t i = 0; i < m && i < 32; i++) i2c_reply[i] = reply[i];
            i2c_reply_len = (uint8_t)(m > 32 ? 0 : m);
            interrupts();
        }
    }

    while (Serial.available()) {
        uint8_t byte = (uint8_t)Serial.read();
        if (byte == 0) {
            if (serial_in_len > 0 || serial_overflow) handle_serial_frame(now);
            serial_in_len = 0;
            serial_overflow = 0;
        } else if (serial_in_len < sizeof serial_in) {
            serial_in[serial_in_len++] = byte;
        } else {
            serial_overflow = 1;
        }
    }

    tdlab_robot_tick(&robot, now);
    apply_servos();
}
