/*
 * tdlab_sim.c - runs the built firmware (firmware/build/tdlab_robot.elf) on simavr's ATmega328P at 16 MHz,
 * with the robot's hardware modelled around it, for tdlab's tests (tests/test_firmware_avr.py).
 *
 * Two modes:
 *   tdlab_sim [--sonar TRIG:ECHO ...] ELF          lockstep: one request per line on stdin, one answer line;
 *                                                  emulated time advances only on "run"
 *   tdlab_sim --pty [--sonar TRIG:ECHO ...] ELF    the UART on a pseudo-terminal (simavr's uart_pty part);
 *                                                  prints the terminal's path, then runs at wall-clock pace
 *                                                  until SIGTERM/SIGINT
 * Modelled: the UART (lockstep: bytes fed at the baud rate, honouring the UART's XON/XOFF), every digital
 * pin's edges with their emulated time (servo pulses), inputs driven by the test (whiskers), HC-SR04s
 * (--sonar: on the trigger's falling edge the echo pin goes high after 200 us for 2*d/343 m/s, or 38 ms
 * for "no echo", as the module does), and an I2C master (simavr's TWI messages, with the statuses
 * simavr 1.6 gets wrong set by the harness: see twi_status_interrupt).
 *
 * Lockstep requests (pins are Arduino numbers: 0-7 PORTD, 8-13 PORTB, 14-19 PORTC = A0-A5):
 *   run MS             advance emulated time by MS milliseconds (fractions allowed) -> "ok T_US"
 *   time               -> the emulated time in microseconds
 *   serial HEX         bytes the computer sends on the UART ("ok")
 *   out                what the firmware sent on the UART since the last "out" (hex, or -)
 *   pin P LEVEL        drive an input pin ("ok")
 *   edges              every edge of an output pin since the last "edges": "P:LEVEL:T_US ..." (or -)
 *   echo I MM          sonar I sees an obstacle at MM millimetres (0: no echo) ("ok")
 *   i2c_write A HEX    a master writes HEX to address A (decimal) in one transaction -> "ok" or "nack"
 *   i2c_read A N       a master reads N bytes from address A -> hex
 *   twsr               the TWI status register (hex)
 * Build: cc -O2 -I/usr/include/simavr firmware/sim/tdlab_sim.c -lsimavr -lsimavrparts -lelf -lpthread -lutil
 */
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_irq.h>
#include <sim_cycle_timers.h>
#include <avr_ioport.h>
#include <avr_twi.h>
#include <avr_uart.h>
#include <parts/uart_pty.h>

#define F_CPU 16000000UL
#define N_PINS 20
#define MAX_SONARS 8
#define MAX_EDGES 200000

static avr_t *avr;
static avr_irq_t *pin_irq[N_PINS];
static int pin_level[N_PINS];

/* ---- time */
static double now_us(void) { return (double)avr->cycle * 1e6 / F_CPU; }

static void run_until(avr_cycle_count_t target) {
    while (avr->cycle < target) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            printf("crashed at %.1f us (state %d)\n", now_us(), state);
            fflush(stdout);
            exit(3);
        }
    }
}

static void run_us(double us) { run_until(avr->cycle + (avr_cycle_count_t)(us * F_CPU / 1e6)); }

/* ---- pins */
static struct { int pin, level; double t; } edges[MAX_EDGES];
static int n_edges = 0;

static void on_sonar_trigger(int pin, int level);

static void on_pin(struct avr_irq_t *irq, uint32_t value, void *param) {
    int pin = (int)(intptr_t)param;
    (void)irq;
    if ((int)value == pin_level[pin]) return;
    pin_level[pin] = (int)value;
    if (n_edges < MAX_EDGES) {
        edges[n_edges].pin = pin;
        edges[n_edges].level = (int)value;
        edges[n_edges].t = now_us();
        n_edges++;
    }
    on_sonar_trigger(pin, (int)value);
}

static avr_irq_t *arduino_pin_irq(int pin) {
    char port = pin < 8 ? 'D' : pin < 14 ? 'B' : 'C';
    int bit = pin < 8 ? pin : pin < 14 ? pin - 8 : pin - 14;
    return avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit);
}

static void drive_pin(int pin, int level) {
    pin_level[pin] = level; /* an input: not an edge of the firmware's */
    avr_raise_irq(pin_irq[pin], level);
}

/* ---- HC-SR04 */
static struct { int trigger, echo; unsigned mm; double rose; } sonars[MAX_SONARS];
static int n_sonars = 0;

static avr_cycle_count_t echo_low(struct avr_t *a, avr_cycle_count_t when, void *param) {
    (void)a;
    (void)when;
    drive_pin(sonars[(intptr_t)param].echo, 0);
    return 0;
}

static avr_cycle_count_t echo_high(struct avr_t *a, avr_cycle_count_t when, void *param) {
    int i = (int)(intptr_t)param;
    double width = sonars[i].mm ? sonars[i].mm * 2.0 / 0.343 : 38000.0; /* µs */
    (void)when;
    drive_pin(sonars[i].echo, 1);
    avr_cycle_timer_register_usec(a, (uint32_t)(width + 0.5), echo_low, param);
    return 0;
}

static void on_sonar_trigger(int pin, int level) {
    for (int i = 0; i < n_sonars; i++) {
        if (sonars[i].trigger != pin) continue;
        if (level) sonars[i].rose = now_us();
        else if (now_us() - sonars[i].rose >= 9.5) /* the module needs a 10 µs trigger pulse */
            avr_cycle_timer_register_usec(avr, 200, echo_high, (void *)(intptr_t)i);
    }
}

/* ---- UART, lockstep */
static uint8_t uart_in[4096];
static size_t uart_in_head = 0, uart_in_tail = 0;
static int uart_xon = 1;
static uint8_t uart_out[8192];
static size_t uart_out_len = 0;
static avr_irq_t *uart_input;

static avr_cycle_count_t uart_feed(struct avr_t *a, avr_cycle_count_t when, void *param) {
    (void)param;
    if (uart_in_head < uart_in_tail && uart_xon) avr_raise_irq(uart_input, uart_in[uart_in_head++]);
    if (uart_in_head < uart_in_tail) return when + F_CPU / 11520; /* one byte time at 115200 baud, 8N1 */
    (void)a;
    return 0;
}

static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    if (uart_out_len < sizeof uart_out) uart_out[uart_out_len++] = (uint8_t)value;
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; uart_xon = 1; }
static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; uart_xon = 0; }

/* ---- I2C master */
static avr_irq_t *twi_input;
static int twi_acked = 0;
static uint8_t twi_read_byte = 0;
static int twi_read_ready = 0;

static void on_twi_out(struct avr_irq_t *irq, uint32_t value, void *param) {
    avr_twi_msg_irq_t msg;
    (void)irq;
    (void)param;
    msg.u.v = value;
    if (msg.u.twi.msg & TWI_COND_ACK) twi_acked = 1;
    if (msg.u.twi.msg & TWI_COND_READ) {
        twi_read_byte = msg.u.twi.data;
        twi_read_ready = 1;
    }
}

static uint8_t twsr(void) { return avr->data[0xB9] & 0xF8; }

#define TWI_BYTE_US 100.0 /* one byte at 100 kHz is 90 µs; the slave's interrupt runs in it */
#define TWI_VECTOR 24     /* TWI_vect on the ATmega328P */

/*
 * simavr 1.6, worked around.  As a slave the ATmega gets a master's START and bytes as simavr TWI
 * messages, but (1) a START with the write flag also hands its data field to the slave as a received
 * byte (status 0x80 right after 0x60), so the harness sends the first byte in the START message;
 * (2) a STOP leaves the status at 0x60 (0xA8 without the write flag) instead of 0xA0, so Wire.onReceive
 * would never run; (3) nothing raises the status of the next byte a master reads (0xB8) or of its final
 * NACK (0xC0).  For (2) and (3) the harness does what the hardware does: it sets TWSR's status and
 * raises the TWI interrupt itself.
 */
/* One byte's time on the bus: the firmware's interrupt runs within it (about 15 µs after the status). */
static void twi_settle(void) { run_us(TWI_BYTE_US); }

static void twi_status_interrupt(uint8_t status) {
    avr->data[0xB9] = (uint8_t)((avr->data[0xB9] & 0x07) | status);
    for (int i = 0; i < avr->interrupts.vector_count; i++) {
        if (avr->interrupts.vector[i]->vector == TWI_VECTOR) {
            avr_raise_interrupt(avr, avr->interrupts.vector[i]);
            return;
        }
    }
}

static int i2c_write(int address, const uint8_t *data, size_t n) {
    twi_acked = 0;
    if (n == 0) return 0;
    avr_raise_irq(twi_input, avr_twi_irq_msg(TWI_COND_START | TWI_COND_ADDR | TWI_COND_WRITE, address, data[0]));
    twi_settle();
    if (!twi_acked) return 0;
    twi_settle(); /* the first byte (see above) */
    for (size_t i = 1; i < n; i++) {
        avr_raise_irq(twi_input, avr_twi_irq_msg(TWI_COND_WRITE, address, data[i]));
        twi_settle();
    }
    twi_status_interrupt(0xA0); /* STOP: simavr 1.6 would leave 0x60 */
    twi_settle();
    return 1;
}

static size_t i2c_read(int address, uint8_t *out, size_t n) {
    size_t got = 0;
    twi_read_ready = 0;
    avr_raise_irq(twi_input, avr_twi_irq_msg(TWI_COND_START | TWI_COND_ADDR, address, 0));
    twi_settle(); /* status 0xA8: the firmware's onRequest fills its reply, the first byte goes out */
    for (size_t i = 0; i < n; i++) {
        if (i > 0) {
            twi_status_interrupt(i + 1 < n ? 0xB8 : 0xC0); /* master ACKs a byte, NACKs the last */
            twi_settle();
        }
        if (!twi_read_ready) break;
        out[got++] = twi_read_byte;
        twi_read_ready = 0;
    }
    return got;
}

/* ---- helpers */
static size_t from_hex(const char *text, uint8_t *out, size_t room) {
    size_t n = 0;
    unsigned int byte;
    while (text[0] && text[1] && n < room && sscanf(text, "%2x", &byte) == 1) {
        out[n++] = (uint8_t)byte;
        text += 2;
    }
    return n;
}

static void print_hex(const uint8_t *data, size_t n) {
    if (n == 0) printf("-");
    for (size_t i = 0; i < n; i++) printf("%02x", data[i]);
    printf("\n");
}

/* simavr's messages go to stderr: stdout carries the answers only. */
static void log_to_stderr(struct avr_t *a, const int level, const char *format, va_list ap) {
    (void)a;
    if (level <= LOG_WARNING) vfprintf(stderr, format, ap);
}

static volatile sig_atomic_t stopping = 0;
static void on_signal(int s) { (void)s; stopping = 1; }

static void run_pty(void) {
    static uart_pty_t pty;
    struct timespec t0, t;
    char link[64];
    /* uart_pty prints its own notes on stdout: send them to stderr, so that our first line is the path */
    fflush(stdout);
    int saved = dup(1);
    dup2(2, 1);
    uart_pty_init(avr, &pty);
    uart_pty_connect(&pty, '0');
    fflush(stdout);
    dup2(saved, 1);
    close(saved);
    printf("%s\n", pty.pty.slavename);
    fflush(stdout);
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    while (!stopping) {
        run_us(1000.0);
        /* wall-clock pace: never ahead of real time (on a loaded machine it falls behind: the firmware's
           times are emulated time, the computer's timeouts wall-clock time) */
        for (;;) {
            clock_gettime(CLOCK_MONOTONIC, &t);
            double wall_us = (t.tv_sec - t0.tv_sec) * 1e6 + (t.tv_nsec - t0.tv_nsec) / 1e3;
            if (wall_us >= now_us() || stopping) break;
            usleep(200);
        }
    }
    /* uart_pty_connect made /tmp/simavr-uart0 point to our terminal: remove it if it still does.
       (uart_pty_stop is not called: its thread may sit in select() for good; exiting ends it.) */
    ssize_t n = readlink("/tmp/simavr-uart0", link, sizeof link - 1);
    if (n > 0) {
        link[n] = 0;
        if (!strcmp(link, pty.pty.slavename)) unlink("/tmp/simavr-uart0");
    }
    fflush(stdout);
    _exit(0);
}

int main(int argc, char **argv) {
    int pty_mode = 0;
    const char *elf = NULL;
    for (int i = 1; i < argc; i++) {
        int trig, echo;
        if (!strcmp(argv[i], "--pty")) pty_mode = 1;
        else if (!strcmp(argv[i], "--sonar") && i + 1 < argc && sscanf(argv[++i], "%d:%d", &trig, &echo) == 2 &&
                 n_sonars < MAX_SONARS && trig >= 0 && trig < N_PINS && echo >= 0 && echo < N_PINS) {
            sonars[n_sonars].trigger = trig;
            sonars[n_sonars].echo = echo;
            sonars[n_sonars].mm = 1000;
            n_sonars++;
        } else elf = argv[i];
    }
    if (!elf) {
        fprintf(stderr, "usage: tdlab_sim [--pty] [--sonar TRIG:ECHO ...] FIRMWARE.elf\n");
        return 2;
    }
    avr_global_logger_set(log_to_stderr);
    elf_firmware_t firmware;
    memset(&firmware, 0, sizeof firmware);
    if (elf_read_firmware(elf, &firmware) != 0) {
        fprintf(stderr, "tdlab_sim: cannot read %s\n", elf);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) return 2;
    avr_init(avr);
    avr->frequency = F_CPU;
    avr->log = 0;
    avr_load_firmware(avr, &firmware);

    for (int p = 0; p < N_PINS; p++) {
        pin_irq[p] = arduino_pin_irq(p);
        pin_level[p] = -1;
        avr_irq_register_notify(pin_irq[p], on_pin, (void *)(intptr_t)p);
    }
    drive_pin(5, 1); /* the whiskers: open contacts, pulled up to 5 V */
    drive_pin(7, 1);
    for (int i = 0; i < n_sonars; i++) drive_pin(sonars[i].echo, 0);

    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), on_twi_out, NULL);
    twi_input = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);

    if (pty_mode) {
        run_pty();
        return 0;
    }
    /* lockstep: the UART's bytes come from stdin requests */
    uint32_t no_stdio = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &no_stdio);
    no_stdio &= ~AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &no_stdio);
    uart_input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), on_xoff, NULL);

    static char line[8192];
    static uint8_t buffer[4096];
    while (fgets(line, sizeof line, stdin)) {
        char verb[16] = {0}, arg[8000] = {0};
        double ms = 0;
        int a = 0, b = 0;
        line[strcspn(line, "\r\n")] = 0;
        if (sscanf(line, "%15s", verb) != 1) continue;
        const char *rest = line + strlen(verb);
        if (!strcmp(verb, "run") && sscanf(rest, "%lf", &ms) == 1 && ms >= 0) {
            run_us(ms * 1000.0);
            printf("ok %.3f\n", now_us());
        } else if (!strcmp(verb, "time")) {
            printf("%.3f\n", now_us());
        } else if (!strcmp(verb, "serial") && sscanf(rest, "%7999s", arg) == 1) {
            size_t n = from_hex(arg, buffer, sizeof buffer);
            int idle = uart_in_head == uart_in_tail;
            if (idle) uart_in_head = uart_in_tail = 0;
            for (size_t i = 0; i < n && uart_in_tail < sizeof uart_in; i++) uart_in[uart_in_tail++] = buffer[i];
            if (idle && n) avr_cycle_timer_register(avr, 1, uart_feed, NULL);
            printf("ok\n");
        } else if (!strcmp(verb, "out")) {
            print_hex(uart_out, uart_out_len);
            uart_out_len = 0;
        } else if (!strcmp(verb, "pin") && sscanf(rest, "%d %d", &a, &b) == 2 && a >= 0 && a < N_PINS) {
            drive_pin(a, b ? 1 : 0);
            printf("ok\n");
        } else if (!strcmp(verb, "edges")) {
            if (n_edges == 0) printf("-");
            for (int i = 0; i < n_edges; i++) printf("%s%d:%d:%.3f", i ? " " : "", edges[i].pin, edges[i].level, edges[i].t);
            printf("\n");
            n_edges = 0;
        } else if (!strcmp(verb, "echo") && sscanf(rest, "%d %d", &a, &b) == 2 && a >= 0 && a < n_sonars && b >= 0) {
            sonars[a].mm = (unsigned)b;
            printf("ok\n");
        } else if (!strcmp(verb, "i2c_write") && sscanf(rest, "%d %7999s", &a, arg) >= 1) {
            size_t n = from_hex(arg, buffer, sizeof buffer);
            printf("%s\n", i2c_write(a, buffer, n) ? "ok" : "nack");
        } else if (!strcmp(verb, "i2c_read") && sscanf(rest, "%d %d", &a, &b) == 2 && b > 0 && b <= 64) {
            print_hex(buffer, i2c_read(a, buffer, (size_t)b));
        } else if (!strcmp(verb, "twsr")) {
            printf("%02x\n", twsr());
        } else {
            printf("? %s\n", line);
        }
        fflush(stdout);
    }
    return 0;
}
