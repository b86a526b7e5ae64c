/*
 * tdlab_robot.ino - the motor controller of the thesis robot (Arduino Uno + Parallax robotics shield).
 *
 * Speaks both links at once:
 *   I2C slave at address 0x04 (A4 = SDA, A5 = SCL):
 *     - one byte = the thesis' command code (1 forward, 2 left, 3 right, 4 backward, 5 nothing,
 *       any other value stops and detaches the servos), so the thesis' Pi program works unchanged;
 *     - 8 to 32 bytes = a framed body (tdlab_frame.h); the reply is read with one 32-byte read
 *       (a READINGS reply there carries at most TDLAB_MAX_I2C_RAYS rays: its n says how many).
 *   USB serial at 115200 baud: COBS frames delimited by 0x00, checked by CRC-16/XMODEM.
 *
 * The I2C callbacks only copy bytes; loop() runs the frames, ends motions on time (millis(), no
 * delay(); a sensor's ping holds loop() for up to 25 ms, so no ping starts within 26 ms of a
 * motion's end or the watchdog's deadline) and enforces the watchdog: no valid command for TDLAB_WATCHDOG_MS (500 ms)
 * detaches the servos once the running motion (at most 600 ms) has ended, so a crashed or
 * unplugged computer cannot leave the robot driving.
 * The rules themselves are in tdlab_robot_core.h (plain C, tested on the host by tdlab's suite).
 *
 * Sensors on the Arduino (sensors.source: link): TDLAB_N_RAYS HC-SR04s (default 5, the thesis robot's, at
 * TDLAB_RAY_ANGLES 0°, ±45°, ±90°, reported in WELCOME so that the computer can check its configuration);
 * whiskers on pins 5 and 7 (Parallax whisker kit: contact pulls the pin LOW).  Every pin, the sensor count
 * and the timings are compile-time options: make -C firmware OPTIONS="-DTDLAB_N_RAYS=0" builds the robot
 * whose HC-SR04s are on the Pi (sensors.source: gpio).
 */
#include <Servo.h>
#include <Wire.h>
#ifdef __AVR__
#include <avr/eeprom.h>
#endif

#include "tdlab_robot_core.h"

#ifndef I2C_ADDRESS
#define I2C_ADDRESS 0x04
#endif
#ifndef SERIAL_BAUD
#define SERIAL_BAUD 115200
#endif
#ifndef LEFT_SERVO_PIN
#define LEFT_SERVO_PIN 13
#endif
#ifndef RIGHT_SERVO_PIN
#define RIGHT_SERVO_PIN 12
#endif
#ifndef LEFT_WHISKER_PIN
#define LEFT_WHISKER_PIN 5
#endif
#ifndef RIGHT_WHISKER_PIN
#define RIGHT_WHISKER_PIN 7
#endif
#ifndef TDLAB_N_RAYS
#define TDLAB_N_RAYS 5 /* HC-SR04s wired to the Arduino; 0 = the Pi reads them (sensors.source: gpio) */
#endif
#ifndef TDLAB_RAY_ANGLES
#define TDLAB_RAY_ANGLES {-90, -45, 0, 45, 90} /* degrees, + = left: config.sensors.rays, in this order */
#endif
#ifndef TDLAB_TRIGGER_PINS
#define TDLAB_TRIGGER_PINS {2, 4, 8, 10, 14} /* 14 = A0 */
#endif
#ifndef TDLAB_ECHO_PINS
#define TDLAB_ECHO_PINS {3, 6, 9, 11, 15} /* 15 = A1 */
#endif
#ifndef PING_INTERVAL_MS
#define PING_INTERVAL_MS 30 /* one sensor per ping, in turn: each is measured every N_RAYS * 30 ms */
#endif
#ifndef ECHO_TIMEOUT_US
#define ECHO_TIMEOUT_US 25000UL /* about 4.3 m there and back */
#endif
#ifndef MAX_RANGE_MM
#define MAX_RANGE_MM 4000
#endif
#define EEPROM_SESSION_ADDRESS 0 /* the last session number given out (2 bytes) */

#if TDLAB_N_RAYS > TDLAB_MAX_RAYS
#error "TDLAB_N_RAYS is more than a READINGS frame holds (TDLAB_MAX_RAYS)"
#endif
#if TDLAB_N_RAYS > 0
static const uint8_t TRIGGER_PINS[TDLAB_N_RAYS] = TDLAB_TRIGGER_PINS;
static const uint8_t ECHO_PINS[TDLAB_N_RAYS] = TDLAB_ECHO_PINS;
static const int8_t RAY_ANGLES[TDLAB_N_RAYS] = TDLAB_RAY_ANGLES;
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

/* Whether a ping (up to ECHO_TIMEOUT_US) started now would end after the robot's next deadline. */
static int deadline_near(uint32_t now) {
    uint32_t margin = ECHO_TIMEOUT_US / 1000UL + 1;
    if (robot.moving && tdlab_reached(now + margin, robot.motion_end)) return 1;
    if (robot.fed && robot.code != 0 && tdlab_reached(now + margin, robot.last_command + robot.watchdog_ms)) return 1;
    return 0;
}

/*
 * The width of the echo pulse on `pin` (µs), 0 if none ended within `timeout_us` of the call.
 * Timed with micros() (Timer0, which counts on while interrupts run), not pulseIn(), which counts its
 * own loop turns and reads 0.6 % short, 2.5 % when the servo or serial interrupts fall inside the echo.
 */
static unsigned long echo_width_us(uint8_t pin, unsigned long timeout_us) {
    volatile uint8_t *in = portInputRegister(digitalPinToPort(pin));
    uint8_t mask = digitalPinToBitMask(pin);
    unsigned long start = micros(), rose;
    while (*in & mask)  /* a previous echo still high */
        if (micros() - start >= timeout_us) return 0;
    while (!(*in & mask))
        if (micros() - start >= timeout_us) return 0;
    rose = micros();
    while (*in & mask)
        if (micros() - start >= timeout_us) return 0;
    return micros() - rose;
}

static void read_sensors(void) {
    sensors.whiskers = (uint8_t)((digitalRead(LEFT_WHISKER_PIN) == LOW ? 1 : 0) |
                                 (digitalRead(RIGHT_WHISKER_PIN) == LOW ? 2 : 0));
#if TDLAB_N_RAYS > 0
    /* one sensor per call, in turn, so that they never hear each other's echoes; a ping holds
       loop() for up to ECHO_TIMEOUT_US (25 ms); the 64-byte serial buffer holds what arrives meanwhile,
       since the computer sends one short frame and waits for its answer */
    static uint8_t next = 0;
    static uint32_t last_ping = 0;
    uint32_t start = millis();
    if (start - last_ping >= PING_INTERVAL_MS && !deadline_near(start)) {
        last_ping = start;
        digitalWrite(TRIGGER_PINS[next], HIGH);
        delayMicroseconds(10);
        digitalWrite(TRIGGER_PINS[next], LOW);
        unsigned long echo_us = echo_width_us(ECHO_PINS[next], ECHO_TIMEOUT_US);
        uint32_t mm = (uint32_t)(echo_us * 343UL / 2000UL);
        sensors.distance_mm[next] = echo_us == 0 ? TDLAB_NO_ECHO : (mm > MAX_RANGE_MM ? TDLAB_OUT_OF_RANGE : (uint16_t)mm);
        sensors.measured_ms[next] = millis(); /* loop() reads its clock after this: ages are never negative */
        sensors.measured[next] = 1;
        next = (uint8_t)((next + 1) % TDLAB_N_RAYS);
    }
#endif
}

/* Keep the last session number given out in EEPROM: a reset never hands out an earlier session's number. */
static void remember_session(void) {
#ifdef __AVR__
    static uint16_t saved = 0;
    if (robot.session != 0 && robot.session != saved) {
        eeprom_update_word((uint16_t *)EEPROM_SESSION_ADDRESS, robot.session);
        saved = robot.session;
    }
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
    remember_session();
}

void setup(void) {
    pinMode(LEFT_WHISKER_PIN, INPUT);
    pinMode(RIGHT_WHISKER_PIN, INPUT);
#if TDLAB_N_RAYS > 0
    for (uint8_t i = 0; i < TDLAB_N_RAYS; i++) {
        pinMode(TRIGGER_PINS[i], OUTPUT);
        pinMode(ECHO_PINS[i], INPUT);
        sensors.angle_deg[i] = RAY_ANGLES[i];
    }
#endif
    sensors.n_rays = TDLAB_N_RAYS;
    sensors.n_whiskers = 2;
    tdlab_robot_init(&robot, TDLAB_WATCHDOG_MS);
#ifdef __AVR__
    robot.next_session = tdlab_session_after(eeprom_read_word((uint16_t *)EEPROM_SESSION_ADDRESS));
#endif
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
    read_sensors(); /* first: a measurement is never stamped after the `now` its age is computed from */
    uint32_t now = millis();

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
            tdlab_sensors on_bus = sensors; /* a 32-byte read holds TDLAB_MAX_I2C_RAYS rays */
            if (on_bus.n_rays > TDLAB_MAX_I2C_RAYS) on_bus.n_rays = TDLAB_MAX_I2C_RAYS;
            size_t m = tdlab_robot_on_body(&robot, body, n, now, body[1] == TDLAB_SENSE ? &on_bus : &sensors, reply);
            remember_session();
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
