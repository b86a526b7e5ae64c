/* Servo.cpp - tdlab's Timer1 servo driver (see Servo.h). */
#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/io.h>

#include "Servo.h"

#define TICKS_PER_US 2 /* 16 MHz / prescaler 8 */

struct ServoChannel {
    volatile uint8_t *port; /* the pin's PORTx register */
    uint8_t mask;           /* the pin's bit in it */
    volatile uint16_t ticks;
    volatile uint8_t active;
};

static ServoChannel channels[TDLAB_SERVO_MAX];
static uint8_t used = 0;
static volatile int8_t current = -1; /* the channel whose pulse is running; -1: the rest of the frame */
static uint8_t timer_started = 0;

static void start_timer(void) {
    uint8_t sreg = SREG;
    cli();
    TCCR1A = 0;             /* normal mode: Timer1 counts 0 ... 65535 */
    TCCR1B = _BV(CS11);     /* prescaler 8 */
    TCNT1 = 0;
    OCR1A = 100;
    TIFR1 = _BV(OCF1A);
    TIMSK1 |= _BV(OCIE1A);
    current = -1;
    timer_started = 1;
    SREG = sreg;
}

ISR(TIMER1_COMPA_vect) {
    if (current < 0) {
        TCNT1 = 0; /* a new 20 ms frame */
    } else if (channels[current].active) {
        *channels[current].port &= (uint8_t)~channels[current].mask;
    }
    current++;
    if (current < (int8_t)used) {
        OCR1A = (uint16_t)(TCNT1 + channels[current].ticks);
        if (channels[current].active) *channels[current].port |= channels[current].mask;
    } else {
        uint16_t frame = (uint16_t)(TDLAB_SERVO_FRAME_US * TICKS_PER_US);
        uint16_t now = TCNT1;
        OCR1A = (uint16_t)(now + 8 < frame ? frame : now + 8);
        current = -1;
    }
}

Servo::Servo() : channel_(255) {}

uint8_t Servo::attach(int pin) {
    if (channel_ == 255) {
        if (used >= TDLAB_SERVO_MAX) return 255;
        channel_ = used++;
    }
    uint8_t sreg = SREG;
    cli();
    ServoChannel &c = channels[channel_];
    c.port = portOutputRegister(digitalPinToPort(pin));
    c.mask = digitalPinToBitMask(pin);
    c.ticks = 1500 * TICKS_PER_US;
    *c.port &= (uint8_t)~c.mask;
    SREG = sreg;
    pinMode(pin, OUTPUT);
    c.active = 1;
    if (!timer_started) start_timer();
    return channel_;
}

void Servo::detach() {
    if (channel_ == 255) return;
    uint8_t sreg = SREG;
    cli();
    channels[channel_].active = 0;
    *channels[channel_].port &= (uint8_t)~channels[channel_].mask; /* cut a running pulse short */
    SREG = sreg;
}

void Servo::writeMicroseconds(int us) {
    if (channel_ == 255) return;
    if (us < TDLAB_SERVO_MIN_US) us = TDLAB_SERVO_MIN_US;
    if (us > TDLAB_SERVO_MAX_US) us = TDLAB_SERVO_MAX_US;
    uint8_t sreg = SREG;
    cli();
    channels[channel_].ticks = (uint16_t)(us * TICKS_PER_US);
    SREG = sreg;
}

bool Servo::attached() const { return channel_ != 255 && channels[channel_].active; }
