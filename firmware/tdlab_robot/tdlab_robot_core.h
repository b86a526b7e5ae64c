/*
 * tdlab_robot_core.h - what the motor controller does with what it receives.
 *
 * Plain C99 with the time passed in (milliseconds), so that the sketch calls
 * it from loop() and the I2C callbacks, and tdlab's test suite runs the very
 * same code on the host.  Nothing here blocks: a motion is a start time and
 * an end time, and tdlab_robot_tick() (called from loop()) ends motions and
 * enforces the watchdog.  tdlab's emulated robot (src/tdlab/emulator/)
 * follows the same rules, checked against this file by the tests.
 *
 * Command codes (the thesis'): 1 forward, 2 left, 3 right, 4 backward,
 * 5 nothing (servos held at their stop pulse), any other value stops and
 * detaches the servos.
 */
#ifndef TDLAB_ROBOT_CORE_H
#define TDLAB_ROBOT_CORE_H

#include "tdlab_frame.h"

#define TDLAB_WATCHDOG_MS 500
#define TDLAB_CODE_FORWARD 1
#define TDLAB_CODE_LEFT 2
#define TDLAB_CODE_RIGHT 3
#define TDLAB_CODE_BACKWARD 4
#define TDLAB_CODE_NOTHING 5
#define TDLAB_PULSE_STOP 1500 /* µs: a continuous-rotation servo's stop (trim it in the sketch) */
#define TDLAB_PULSE_DETACHED 0

typedef struct {
    uint8_t n_rays;
    uint16_t distance_mm[TDLAB_MAX_RAYS]; /* TDLAB_NO_ECHO, TDLAB_OUT_OF_RANGE or millimetres */
    uint32_t measured_ms[TDLAB_MAX_RAYS]; /* when each sensor last measured */
    uint8_t measured[TDLAB_MAX_RAYS];     /* 0 if it never measured */
    uint8_t whiskers;                     /* bit i: whisker i closed */
} tdlab_sensors;

typedef struct {
    uint16_t watchdog_ms;
    uint8_t code;          /* the running motion (1 ... 5), or 0 when detached */
    uint8_t moving;        /* 1 while a motion (codes 1-4) runs */
    uint32_t motion_end;   /* when the running motion ends */
    uint32_t last_command; /* when the last valid command arrived */
    uint8_t fed;           /* 1 once a valid command arrived (the watchdog is armed) */
    uint8_t have_seq;
    uint16_t last_seq;     /* the last COMMAND's seq: a retransmission of it is never run again */
    uint16_t tx_seq;       /* seq of the next frame the robot sends */
    uint16_t rejected;     /* frames refused since start (mod 65536) */
    uint8_t watchdog_latched;
    uint16_t watchdog_stops;
} tdlab_robot;

/* How long each code's motion lasts (the thesis' timings). */
static inline uint16_t tdlab_motion_ms(uint8_t code) {
    switch (code) {
        case TDLAB_CODE_FORWARD: case TDLAB_CODE_LEFT: case TDLAB_CODE_RIGHT: return 200;
        case TDLAB_CODE_BACKWARD: return 600;
        default: return 0;
    }
}

/* The servo pulses (µs, TDLAB_PULSE_DETACHED = detach) of the robot's current state. */
static inline void tdlab_robot_pulses(const tdlab_robot *r, uint16_t *left_us, uint16_t *right_us) {
    uint16_t l = TDLAB_PULSE_DETACHED, rr = TDLAB_PULSE_DETACHED;
    if (r->code != 0 && !r->moving) {
        l = rr = TDLAB_PULSE_STOP;
    } else if (r->moving) {
        switch (r->code) {
            case TDLAB_CODE_FORWARD: l = 1700; rr = 1300; break;
            case TDLAB_CODE_LEFT: l = 1700; rr = 1700; break;
            case TDLAB_CODE_RIGHT: l = 1300; rr = 1300; break;
            case TDLAB_CODE_BACKWARD: l = 1300; rr = 1700; break;
            default: break;
        }
    }
    *left_us = l;
    *right_us = rr;
}

static inline void tdlab_robot_init(tdlab_robot *r, uint16_t watchdog_ms) {
    uint8_t *p = (uint8_t *)r;
    for (size_t i = 0; i < sizeof(*r); i++) p[i] = 0;
    r->watchdog_ms = watchdog_ms ? watchdog_ms : TDLAB_WATCHDOG_MS;
}

/* Whether a millisecond clock has reached `deadline` (wrap-safe for gaps below 2^31 ms). */
static inline int tdlab_reached(uint32_t now, uint32_t deadline) { return (int32_t)(now - deadline) >= 0; }

/* Run a command code now, for at most ttl_ms; returns the ACK status. */
static inline uint8_t tdlab_robot_run(tdlab_robot *r, uint8_t code, uint16_t ttl_ms, uint32_t now) {
    r->last_command = now;
    r->fed = 1;
    uint16_t duration = tdlab_motion_ms(code);
    if (duration > 0) {
        if (ttl_ms < duration) duration = ttl_ms;
        r->code = code;
        r->moving = duration > 0;
        r->motion_end = now + duration;
        return TDLAB_ACCEPTED;
    }
    r->moving = 0;
    if (code == TDLAB_CODE_NOTHING) {
        r->code = code;
        return TDLAB_ACCEPTED;
    }
    r->code = 0;
    return TDLAB_STOPPED;
}

/* The thesis' one-byte I2C command: no ttl beyond its motion, no reply. */
static inline void tdlab_robot_on_code(tdlab_robot *r, uint8_t code, uint32_t now) {
    tdlab_robot_run(r, code, 0xFFFF, now);
}

/*
 * Ends finished motions and enforces the watchdog; call it as often as possible.
 * The watchdog detaches the servos once watchdog_ms have passed since the last valid command
 * and no motion is running: a motion is bounded by itself (at most 600 ms, and its ttl), so
 * the robot stops at the latest max(watchdog_ms, that motion's time) after the computer fell silent.
 */
static inline void tdlab_robot_tick(tdlab_robot *r, uint32_t now) {
    if (r->moving && tdlab_reached(now, r->motion_end)) r->moving = 0;
    if (r->fed && r->code != 0 && !r->moving && tdlab_reached(now, r->last_command + r->watchdog_ms)) {
        r->code = 0;
        r->moving = 0;
        r->watchdog_latched = 1;
        r->watchdog_stops++;
    }
}

/*
 * Handle one received body (serial: after COBS decoding; I2C: as written).
 * Writes the reply body into `reply` (room for TDLAB_MAX_BODY) and returns its
 * length; 0 means no reply (a refused frame, counted in `rejected`).
 */
static inline size_t tdlab_robot_on_body(tdlab_robot *r, const uint8_t *body, size_t n, uint32_t now,
                                         const tdlab_sensors *s, uint8_t *reply) {
    uint8_t payload[7 + 4 * TDLAB_MAX_RAYS];
    tdlab_robot_tick(r, now);
    if (tdlab_frame_check(body, n) != TDLAB_OK || (body[1] != TDLAB_COMMAND && body[1] != TDLAB_SENSE)) {
        r->rejected++;
        return 0;
    }
    uint16_t seq = tdlab_get16(body + 2);
    if (body[1] == TDLAB_COMMAND) {
        uint8_t code = body[4];
        uint16_t ttl = tdlab_get16(body + 5);
        uint8_t status;
        if (r->have_seq && seq == r->last_seq) {
            r->last_command = now; /* a retransmission is still a sign of life */
            status = TDLAB_DUPLICATE;
        } else {
            status = tdlab_robot_run(r, code, ttl, now);
            r->have_seq = 1;
            r->last_seq = seq;
        }
        tdlab_put16(payload, seq);
        payload[2] = status;
        return tdlab_frame_pack(TDLAB_ACK, r->tx_seq++, payload, 3, reply);
    }
    uint8_t flags = (uint8_t)((r->moving ? TDLAB_FLAG_MOVING : 0) | (r->watchdog_latched ? TDLAB_FLAG_WATCHDOG : 0) |
                              (r->code == 0 ? TDLAB_FLAG_DETACHED : 0));
    r->watchdog_latched = 0;
    uint8_t rays = s->n_rays > TDLAB_MAX_RAYS ? TDLAB_MAX_RAYS : s->n_rays;
    tdlab_put16(payload, seq);
    payload[2] = flags;
    payload[3] = s->whiskers;
    tdlab_put16(payload + 4, r->rejected);
    payload[6] = rays;
    for (uint8_t i = 0; i < rays; i++) {
        uint32_t age = s->measured[i] ? now - s->measured_ms[i] : 0xFFFFu;
        tdlab_put16(payload + 7 + 4 * i, s->distance_mm[i]);
        tdlab_put16(payload + 9 + 4 * i, (uint16_t)(age > 0xFFFFu ? 0xFFFFu : age));
    }
    return tdlab_frame_pack(TDLAB_READINGS, r->tx_seq++, payload, 7 + 4 * (size_t)rays, reply);
}

#endif /* TDLAB_ROBOT_CORE_H */
