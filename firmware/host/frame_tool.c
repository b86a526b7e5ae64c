/*
 * frame_tool.c - runs the firmware's C headers on a computer, for tdlab's tests.
 *
 * Reads one request per line on stdin and answers one line on stdout (hex):
 *   crc HEX              -> CRC-16/XMODEM, 4 hex digits
 *   enc HEX              -> COBS encoding
 *   dec HEX              -> COBS decoding, or ERR
 *   pack TYPE SESSION SEQ HEX -> the body of a frame (TYPE, SESSION and SEQ in decimal)
 *   check HEX            -> the refusal reason of a body (0 = accepted)
 *   robot WATCHDOG_MS FIRST_SESSION -> a fresh robot core ("ok")
 *   sensors N WHISKERS D0 T0 M0 A0 ... -> the sensors (distance mm, measured at ms, measured flag, angle) ("ok")
 *   body NOW HEX         -> the reply body to a received body, or - for none
 *   code NOW CODE        -> a one-byte I2C command ("ok")
 *   tick NOW             -> run the clock ("ok")
 *   state                -> code moving left_us right_us rejected watchdog_stops session stale
 * Build: cc -std=c99 -Wall -Wextra -Werror -I firmware/tdlab_robot firmware/host/frame_tool.c
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tdlab_robot_core.h"

static size_t from_hex(const char *text, uint8_t *out, size_t room) {
    size_t n = 0;
    while (text[0] && text[1] && n < room) {
        unsigned int byte;
        if (sscanf(text, "%2x", &byte) != 1) break;
        out[n++] = (uint8_t)byte;
        text += 2;
    }
    return n;
}

static void print_hex(const uint8_t *data, size_t n) {
    for (size_t i = 0; i < n; i++) printf("%02x", data[i]);
    printf("\n");
}

int main(void) {
    static char line[8192];
    static uint8_t in[2048], out[4096];
    static tdlab_robot robot;
    static tdlab_sensors sensors;
    tdlab_robot_init(&robot, TDLAB_WATCHDOG_MS);
    while (fgets(line, sizeof line, stdin)) {
        char verb[16] = {0}, hex[4096] = {0};
        unsigned long a = 0, b = 0;
        line[strcspn(line, "\r\n")] = 0;
        if (sscanf(line, "%15s", verb) != 1) continue;
        const char *rest = line + strlen(verb);
        if (!strcmp(verb, "crc")) {
            sscanf(rest, "%4095s", hex);
            size_t n = from_hex(hex, in, sizeof in);
            printf("%04x\n", tdlab_crc16(in, n));
        } else if (!strcmp(verb, "enc")) {
            sscanf(rest, "%4095s", hex);
            size_t n = from_hex(hex, in, sizeof in);
            print_hex(out, tdlab_cobs_encode(in, n, out));
        } else if (!strcmp(verb, "dec")) {
            sscanf(rest, "%4095s", hex);
            size_t n = from_hex(hex, in, sizeof in);
            size_t m = tdlab_cobs_decode(in, n, out);
            if (m == 0 && !(n == 1 && in[0] == 1)) printf("ERR\n"); /* "01" is the empty frame */ else print_hex(out, m);
        } else if (!strcmp(verb, "pack")) {
            unsigned long c = 0;
            sscanf(rest, "%lu %lu %lu %4095s", &a, &c, &b, hex);
            size_t n = from_hex(hex, in, sizeof in);
            print_hex(out, tdlab_frame_pack((uint8_t)a, (uint16_t)c, (uint16_t)b, in, n, out));
        } else if (!strcmp(verb, "check")) {
            sscanf(rest, "%4095s", hex);
            size_t n = from_hex(hex, in, sizeof in);
            printf("%d\n", tdlab_frame_check(in, n));
        } else if (!strcmp(verb, "robot")) {
            sscanf(rest, "%lu %lu", &a, &b);
            tdlab_robot_init(&robot, (uint16_t)a);
            if (b) robot.next_session = (uint16_t)b;
            printf("ok\n");
        } else if (!strcmp(verb, "sensors")) {
            char *p = (char *)rest;
            memset(&sensors, 0, sizeof sensors);
            sensors.n_rays = (uint8_t)strtoul(p, &p, 10);
            sensors.whiskers = (uint8_t)strtoul(p, &p, 10);
            sensors.n_whiskers = 2;
            for (uint8_t i = 0; i < sensors.n_rays && i < TDLAB_MAX_RAYS; i++) {
                sensors.distance_mm[i] = (uint16_t)strtoul(p, &p, 10);
                sensors.measured_ms[i] = (uint32_t)strtoul(p, &p, 10);
                sensors.measured[i] = (uint8_t)strtoul(p, &p, 10);
                sensors.angle_deg[i] = (int8_t)strtol(p, &p, 10);
            }
            printf("ok\n");
        } else if (!strcmp(verb, "body")) {
            sscanf(rest, "%lu %4095s", &a, hex);
            size_t n = from_hex(hex, in, sizeof in);
            size_t m = tdlab_robot_on_body(&robot, in, n, (uint32_t)a, &sensors, out);
            if (m == 0) printf("-\n"); else print_hex(out, m);
        } else if (!strcmp(verb, "code")) {
            sscanf(rest, "%lu %lu", &a, &b);
            tdlab_robot_on_code(&robot, (uint8_t)b, (uint32_t)a);
            printf("ok\n");
        } else if (!strcmp(verb, "tick")) {
            sscanf(rest, "%lu", &a);
            tdlab_robot_tick(&robot, (uint32_t)a);
            printf("ok\n");
        } else if (!strcmp(verb, "state")) {
            uint16_t l, r;
            tdlab_robot_pulses(&robot, &l, &r);
            printf("%u %u %u %u %u %u %u %u\n", robot.code, robot.moving, l, r, robot.rejected, robot.watchdog_stops,
                   robot.session, robot.stale);
        } else {
            printf("?\n");
        }
        fflush(stdout);
    }
    return 0;
}
