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
 *
 * Sessions: a HELLO opens a session; the robot numbers it (next_session, which
 * the sketch keeps in EEPROM so that numbers never repeat across resets), stops
 * whatever ran, and answers WELCOME with the number and what it has (watchdog,
 * whiskers, ray angles).  A COMMAND or SENSE of another session, or whose seq is
 * not 1 ... TDLAB_SEQ_WINDOW ahead of the last accepted seq (mod 65536), is
 * refused and counted (stale, and in rejected); the same seq and type as the last
 * accepted frame is a retransmission: a COMMAND is acknowledged DUPLICATE and
 * not run again, a SENSE is answered again.  A retransmitted HELLO (same seq and
 * nonce, nothing accepted since) gets the same WELCOME, not a new session.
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
    uint8_t n_whiskers;                   /* how many whiskers the robot has (reported in WELCOME) */
    int8_t angle_deg[TDLAB_MAX_RAYS];     /* each sensor's direction, degrees, + = left (reported in WELCOME) */
} tdlab_sensors;

typedef struct {
    uint16_t watchdog_ms;
    uint8_t code;          /* the running motion (1 ... 5), or 0 when detached */
    uint8_t moving;        /* 1 while a motion (codes 1-4) runs */
    uint32_t motion_end;   /* when the running motion ends */
    uint32_t last_command; /* when the last valid command arrived */
    uint8_t fed;           /* 1 once a valid command arrived (the watchdog is armed) */
    uint16_t session;      /* the open session's number; 0: none (every COMMAND and SENSE is refused) */
    uint16_t next_session; /* the number the next HELLO gets (never 0) */
    uint8_t last_type;     /* type and seq of the last accepted frame */
    uint16_t last_seq;
    uint16_t hello_nonce;  /* the nonce of the HELLO that opened the session */
    uint16_t tx_seq;       /* seq of the next frame the robot sends */
    uint16_t rejected;     /* frames refused since start, stale ones included (mod 65536) */
    uint16_t stale;        /* frames refused for their session or seq (mod 65536) */
    uint8_t stale_latched;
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
    r->next_session = 1;
}

/* The session number after `session` (0 is never one). */
static inline uint16_t tdlab_session_after(uint16_t session) { return (uint16_t)(session == 0xFFFFu ? 1 : session + 1); }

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

/* Refuse a frame for its session or seq: counted, latched for the next READINGS, not answered. */
static inline size_t tdlab_robot_stale(tdlab_robot *r) {
    r->stale++;
    r->rejected++;
    r->stale_latched = 1;
    return 0;
}

/* WELCOME: the nonce, then what this robot has, so that the computer can check its configuration. */
static inline size_t tdlab_robot_welcome(tdlab_robot *r, const tdlab_sensors *s, uint8_t *reply) {
    uint8_t payload[6 + TDLAB_MAX_RAYS];
    uint8_t rays = s->n_rays > TDLAB_MAX_RAYS ? TDLAB_MAX_RAYS : s->n_rays;
    tdlab_put16(payload, r->hello_nonce);
    tdlab_put16(payload + 2, r->watchdog_ms);
    payload[4] = s->n_whiskers;
    payload[5] = rays;
    for (uint8_t i = 0; i < rays; i++) payload[6 + i] = (uint8_t)s->angle_deg[i];
    return tdlab_frame_pack(TDLAB_WELCOME, r->session, r->tx_seq++, payload, 6 + (size_t)rays, reply);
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
    if (tdlab_frame_check(body, n) != TDLAB_OK ||
        (body[1] != TDLAB_COMMAND && body[1] != TDLAB_SENSE && body[1] != TDLAB_HELLO)) {
        r->rejected++;
        return 0;
    }
    uint8_t type = body[1];
    uint16_t session = tdlab_get16(body + 2);
    uint16_t seq = tdlab_get16(body + 4);
    if (type == TDLAB_HELLO) {
        uint16_t nonce = tdlab_get16(body + TDLAB_HEADER_SIZE);
        if (!(r->session && r->last_type == TDLAB_HELLO && r->last_seq == seq && r->hello_nonce == nonce)) {
            r->session = r->next_session; /* a new session: whatever the last one ran stops */
            r->next_session = tdlab_session_after(r->next_session);
            r->last_type = TDLAB_HELLO;
            r->last_seq = seq;
            r->hello_nonce = nonce;
            r->code = 0;
            r->moving = 0;
        }
        return tdlab_robot_welcome(r, s, reply);
    }
    if (r->session == 0 || session != r->session) return tdlab_robot_stale(r);
    uint16_t ahead = (uint16_t)(seq - r->last_seq);
    int again = ahead == 0 && type == r->last_type;
    if (!again && (ahead == 0 || ahead > TDLAB_SEQ_WINDOW)) return tdlab_robot_stale(r);
    r->last_type = type;
    r->last_seq = seq;
    if (type == TDLAB_COMMAND) {
        uint8_t code = body[TDLAB_HEADER_SIZE];
        uint16_t ttl = tdlab_get16(body + TDLAB_HEADER_SIZE + 1);
        uint8_t status;
        if (again) {
            r->last_command = now; /* a retransmission is still a sign of life */
            status = TDLAB_DUPLICATE;
        } else {
            status = tdlab_robot_run(r, code, ttl, now);
        }
        tdlab_put16(payload, seq);
        payload[2] = status;
        return tdlab_frame_pack(TDLAB_ACK, r->session, r->tx_seq++, payload, 3, reply);
    }
    uint8_t flags = (uint8_t)((r->moving ? TDLAB_FLAG_MOVING : 0) | (r->watchdog_latched ? TDLAB_FLAG_WATCHDOG : 0) |
                              (r->code == 0 ? TDLAB_FLAG_DETACHED : 0) | (r->stale_latched ? TDLAB_FLAG_STALE : 0));
    r->watchdog_latched = 0;
    r->stale_latched = 0;
    uint8_t rays = s->n_rays > TDLAB_MAX_RAYS ? TDLAB_MAX_RAYS : s->n_rays;
    tdlab_put16(payload, seq);
    payload[2] = flags;
    payload[3] = s->whiskers;
    tdlab_put16(payload + 4, r->rejected);
    payload[6] = rays;
    for (uint8_t i = 0; i < rays; i++) {
        /* measured after `now` (the sketch read the clock first): it is fresh, age 0, not "never" */
        int32_t age = (int32_t)(now - s->measured_ms[i]);
        uint32_t clipped = !s->measured[i] ? 0xFFFFu : age < 0 ? 0u : (uint32_t)age > 0xFFFFu ? 0xFFFFu : (uint32_t)age;
        tdlab_put16(payload + 7 + 4 * i, s->distance_mm[i]);
        tdlab_put16(payload + 9 + 4 * i, (uint16_t)clipped);
    }
    return tdlab_frame_pack(TDLAB_READINGS, r->session, r->tx_seq++, payload, 7 + 4 * (size_t)rays, reply);
}

#endif /* TDLAB_ROBOT_CORE_H */
