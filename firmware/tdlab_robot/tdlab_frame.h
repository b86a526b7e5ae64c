/*
 * tdlab_frame.h - framing of the tdlab robot link, protocol version 2.
 *
 * Plain C99, no Arduino dependency: the sketch includes it, and tdlab's test
 * suite compiles it with the system C compiler and checks every function
 * byte for byte against the Python side (src/tdlab/device/frames.py, which
 * documents every byte of a frame).
 *
 * body  = version(1) type(1) session(2) seq(2) payload(n) crc(2), multi-byte fields big-endian
 * crc   = CRC-16/XMODEM (poly 0x1021, init 0x0000) over version..payload
 * A session begins with HELLO -> WELCOME (the robot fixes the session number); frames of
 * another session, or whose seq is not newer than the last accepted one within
 * TDLAB_SEQ_WINDOW, are refused and counted (tdlab_robot_core.h).
 * wire  = COBS(body) 0x00            (serial; I2C sends the body as it is)
 */
#ifndef TDLAB_FRAME_H
#define TDLAB_FRAME_H

#include <stddef.h>
#include <stdint.h>

#define TDLAB_VERSION 2
#define TDLAB_COMMAND 0x01
#define TDLAB_SENSE 0x02
#define TDLAB_HELLO 0x03
#define TDLAB_ACK 0x81
#define TDLAB_READINGS 0x82
#define TDLAB_WELCOME 0x83

#define TDLAB_ACCEPTED 0
#define TDLAB_DUPLICATE 1
#define TDLAB_STOPPED 2

#define TDLAB_FLAG_MOVING 1
#define TDLAB_FLAG_WATCHDOG 2
#define TDLAB_FLAG_DETACHED 4
#define TDLAB_FLAG_STALE 8 /* a stale or foreign frame was refused since the last READINGS */

#define TDLAB_NO_ECHO 0xFFFF
#define TDLAB_OUT_OF_RANGE 0xFFFE

#define TDLAB_HEADER_SIZE 6
#define TDLAB_CRC_SIZE 2
#define TDLAB_MIN_BODY 8
#define TDLAB_MAX_BODY 64
#define TDLAB_MAX_RAYS 8
/* A seq is accepted if it is 1 ... TDLAB_SEQ_WINDOW ahead of the last accepted one (mod 65536). */
#define TDLAB_SEQ_WINDOW 1024
/* READINGS rays that fit in one 32-byte I2C reply (the Wire library's buffer). */
#define TDLAB_MAX_I2C_RAYS ((32 - TDLAB_MIN_BODY - 7) / 4)
/* A COBS encoding is at most one byte longer per 254 bytes, plus one. */
#define TDLAB_MAX_ENCODED (TDLAB_MAX_BODY + TDLAB_MAX_BODY / 254 + 1)

/* Why a body was refused (0 = accepted). */
#define TDLAB_OK 0
#define TDLAB_ERR_SHORT 1
#define TDLAB_ERR_LONG 2
#define TDLAB_ERR_CRC 3
#define TDLAB_ERR_VERSION 4
#define TDLAB_ERR_TYPE 5
#define TDLAB_ERR_LENGTH 6

/* CRC-16/XMODEM, bit by bit (no table: 512 bytes of flash saved). */
static inline uint16_t tdlab_crc16(const uint8_t *data, size_t n) {
    uint16_t crc = 0;
    for (size_t i = 0; i < n; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (uint8_t bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

/* COBS-encode n bytes into out (room for n + n/254 + 1 bytes); returns the encoded length. */
static inline size_t tdlab_cobs_encode(const uint8_t *in, size_t n, uint8_t *out) {
    size_t code_at = 0, o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < n; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = in[i];
            if (++code == 0xFF) {
                out[code_at] = code;
                code_at = o++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return o;
}

/* Decode a COBS encoding (without its 0x00 delimiter); returns the decoded length, or 0 if malformed. */
static inline size_t tdlab_cobs_decode(const uint8_t *in, size_t n, uint8_t *out) {
    size_t i = 0, o = 0;
    if (n == 0) return 0;
    while (i < n) {
        uint8_t code = in[i];
        if (code == 0 || i + code > n) return 0;
        for (uint8_t k = 1; k < code; k++) {
            if (in[i + k] == 0) return 0;
            out[o++] = in[i + k];
        }
        i += code;
        if (code != 0xFF && i < n) out[o++] = 0;
    }
    return o;
}

/* Write a body (header, payload, crc) into body; returns its length (0 if it would exceed TDLAB_MAX_BODY). */
static inline size_t tdlab_frame_pack(uint8_t type, uint16_t session, uint16_t seq, const uint8_t *payload,
                                      size_t n, uint8_t *body) {
    if (n + TDLAB_MIN_BODY > TDLAB_MAX_BODY) return 0;
    body[0] = TDLAB_VERSION;
    body[1] = type;
    body[2] = (uint8_t)(session >> 8);
    body[3] = (uint8_t)(session & 0xFF);
    body[4] = (uint8_t)(seq >> 8);
    body[5] = (uint8_t)(seq & 0xFF);
    for (size_t i = 0; i < n; i++) body[TDLAB_HEADER_SIZE + i] = payload[i];
    uint16_t crc = tdlab_crc16(body, TDLAB_HEADER_SIZE + n);
    body[TDLAB_HEADER_SIZE + n] = (uint8_t)(crc >> 8);
    body[TDLAB_HEADER_SIZE + n + 1] = (uint8_t)(crc & 0xFF);
    return n + TDLAB_MIN_BODY;
}

/* Check a body as frames.unpack_body does, in the same order; TDLAB_OK or the TDLAB_ERR_ reason. */
static inline int tdlab_frame_check(const uint8_t *body, size_t n) {
    if (n < TDLAB_MIN_BODY) return TDLAB_ERR_SHORT;
    if (n > TDLAB_MAX_BODY) return TDLAB_ERR_LONG;
    uint16_t expected = (uint16_t)(((uint16_t)body[n - 2] << 8) | body[n - 1]);
    if (tdlab_crc16(body, n - TDLAB_CRC_SIZE) != expected) return TDLAB_ERR_CRC;
    if (body[0] != TDLAB_VERSION) return TDLAB_ERR_VERSION;
    size_t payload = n - TDLAB_MIN_BODY;
    switch (body[1]) {
        case TDLAB_COMMAND: return payload == 3 ? TDLAB_OK : TDLAB_ERR_LENGTH;
        case TDLAB_SENSE: return payload == 0 ? TDLAB_OK : TDLAB_ERR_LENGTH;
        case TDLAB_HELLO: return payload == 2 ? TDLAB_OK : TDLAB_ERR_LENGTH;
        case TDLAB_ACK: return payload == 3 ? TDLAB_OK : TDLAB_ERR_LENGTH;
        case TDLAB_WELCOME:
            return (payload >= 6 && payload == 6 + (size_t)body[TDLAB_HEADER_SIZE + 5]) ? TDLAB_OK : TDLAB_ERR_LENGTH;
        case TDLAB_READINGS:
            return (payload >= 7 && payload == 7 + 4 * (size_t)body[TDLAB_HEADER_SIZE + 6]) ? TDLAB_OK
                                                                                          : TDLAB_ERR_LENGTH;
        default: return TDLAB_ERR_TYPE;
    }
}

static inline uint16_t tdlab_get16(const uint8_t *p) { return (uint16_t)(((uint16_t)p[0] << 8) | p[1]); }

static inline void tdlab_put16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)(v >> 8);
    p[1] = (uint8_t)(v & 0xFF);
}

#endif /* TDLAB_FRAME_H */
