/*
 * omni_base_sim: the omni_base motor board in simavr.
 *
 * Runs the firmware ELF a user flashes on a simulated ATmega2560 at 16 MHz, with
 *   - USART0 bridged to a pseudo-terminal (raw, non-blocking), a symlink to it at --link PATH;
 *     host bytes reach the UART one at a time, only when its receiver has room (simavr's XON),
 *     so the firmware sees the line's own byte timing;
 *   - three motors with quadrature encoders wired to the firmware's pins (firmware/include/
 *     pins.h): duty from Timer4's OCR4A/B/C over ICR4 (when COM4x1 connects the pin and it is an
 *     output), direction from PA0..PA2, driver enable from PA3; each motor is first order,
 *     dw/dt = (30 rad/s * duty * dir - w) / 0.05 s, and its encoder (300 ppr x4, one edge per
 *     2*pi/1200 rad) toggles the A/B pins at the exact cycle the model angle crosses an edge (a
 *     cycle timer per wheel). docs/firmware-sim.md has the details.
 *
 * Two ways to run:
 *   real time (default): prints the pty path, runs until SIGINT/SIGTERM, never ahead of the wall
 *     clock (each slice is simulated only once real time has reached its end), and says on stderr
 *     when it falls behind;
 *   --lockstep: simulated time moves only on command; the commands are lines on stdin, each
 *     answered by one line on stdout (see usage()). Tests use this to stay deterministic.
 *
 * Not the firmware's logic: only the world around the chip. Everything the firmware decides is
 * read from pins and registers. This file takes the options, wires the parts together and runs
 * real time; around it are sim_run.c (simulated time), sim_commands.c (the commands on stdin),
 * sim_reset.c (power-up, resets, the EEPROM kept across runs), sim_profile.c (the CPU load and
 * profile), sim_wheels.c (the motors and encoders), sim_plant.c (the external plant), sim_link.c
 * (USART0 and its pty), sim_inputs.c (e-stop, driver fault, supply) and sim_imu.c (the IMU on
 * SPI).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>

#include "sim_commands.h"
#include "sim_harness.h"
#include "sim_imu.h"
#include "sim_inputs.h"
#include "sim_link.h"
#include "sim_plant.h"
#include "sim_profile.h"
#include "sim_reset.h"
#include "sim_run.h"
#include "sim_wheels.h"

/* Real-time mode simulates in slices of 0.5 ms. */
#define SLICE_CYCLES 8000

static avr_t *avr;

/* the byte faults' generator (sim_link.c draws from it) */
static uint64_t rng_state = 0x9E3779B97F4A7C15ull;

static volatile sig_atomic_t stop_requested;

static double rand01(void)
{
    /* xorshift64*: deterministic fault injection, same sequence every run */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (double)((rng_state * 0x2545F4914F6CDD1Dull) >> 11) / 9007199254740992.0;
}

void harness_die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("omni_base_sim: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    if (sim_link.path)
        unlink(sim_link.path);
    exit(2);
}

static void quiet_logger(avr_t *a, const int level, const char *format, va_list ap)
{
    (void)a;
    /* simavr's own messages go to stderr, never to the stdout the controller reads */
    static bool told_unsupported;
    if (level > LOG_WARNING)
        return;
    if (strstr(format, "UNSUPPORTED")) {
        /* simavr 1.6 has no phase-correct PWM on its 16-bit timers and says so at every OCR
         * write; the model reads OCR4x / ICR4 itself, so say it once */
        if (told_unsupported)
            return;
        told_unsupported = true;
        fputs("omni_base_sim: note: simavr does not run this timer mode (Timer4 mode 10); "
              "the motor model reads OCR4A/B/C and ICR4 directly\n", stderr);
        return;
    }
    fputs("simavr: ", stderr);
    vfprintf(stderr, format, ap);
}

/* ------------------------------------------------------------------------------------------ */
/* the body's motion for the IMU                                                              */

/* The base's geometry for the IMU's body motion (--wheel-radius-m, --base-radius-m): the
 * paper's three wheels at 0, 120 and 240 degrees, each rim speed R*w_i = -sin(a_i) vx +
 * cos(a_i) vy + L*wz in the body frame (omni_base/kinematics.py), so wz = R*sum(w_i)/(3L) and
 * the yaw is R*sum(theta_i)/(3L); the wheels do not slip here. */
static double body_wheel_radius_m = 0.05, body_base_radius_m = 0.23;
static void harness_body(double *yaw_rad, double *vx_m_s, double *vy_m_s)
{
    if (ext_body_valid()) {
        ext_body_at(yaw_rad, vx_m_s, vy_m_s);
        return;
    }
    double sum_a = 0.0, vx = 0.0, vy = 0.0;
    for (int i = 0; i < N_WHEELS; i++) {
        const wheel_t *wh = &wheels[i];
        double t = cycles_to_s(avr->cycle - wh->seg_start);
        double alpha = 2.0 * M_PI / 3.0 * i;
        double w = wheel_speed_at(wh, t);
        sum_a += wheel_angle_at(wh, t);
        vx += -sin(alpha) * w;
        vy += cos(alpha) * w;
    }
    double r = body_wheel_radius_m;
    *yaw_rad = r * sum_a / (3.0 * body_base_radius_m);
    *vx_m_s = r * vx * 2.0 / 3.0;
    *vy_m_s = r * vy * 2.0 / 3.0;
}

/* ------------------------------------------------------------------------------------------ */
/* real time                                                                                   */

static double now_real_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

static void run_real_time(void)
{
    double real0 = now_real_s();
    avr_cycle_count_t cycle0 = avr->cycle;
    double last_warning = -1e9, worst_lag = 0.0;
    while (!stop_requested && run_cpu_alive()) {
        avr_cycle_count_t target = avr->cycle + SLICE_CYCLES;
        double target_s = cycles_to_s(target - cycle0);
        double now = now_real_s() - real0;
        if (now < target_s) {
            /* wait until real time has reached the slice's end: never ahead of the clock */
            struct timespec d = {0, (long)((target_s - now) * 1e9)};
            nanosleep(&d, NULL);
            continue;
        }
        double lag = now - target_s;
        if (lag > worst_lag)
            worst_lag = lag;
        if (lag > 0.02 && now - last_warning > 1.0) {
            fprintf(stderr, "omni_base_sim: behind real time by %.0f ms (worst %.0f ms)\n",
                lag * 1e3, worst_lag * 1e3);
            last_warning = now;
        }
        if (!ext_plant)
            commands_real_time(); /* with the twin, its commands come on the plant channel */
        run_until(target);
    }
}

static void usage(FILE *out)
{
    fputs("usage: omni_base_sim [--link PATH] [--lockstep] [--reverse-motor N] [--swap-encoder N]\n"
          "                     [--reversed-motor I] [--swapped-encoder I] [--stall-wheel I]\n"
          "                     [--reset-on-open] [--profile PATH] [--eeprom FILE|-]\n"
          "                     [--encoder-ppr N] [--external-plant [--plant-step-us N]]\n"
          "                     [--imu [--wheel-radius-m R] [--base-radius-m L]]\n"
          "                     FIRMWARE.elf\n"
          "Runs the omni_base motor-board firmware on a simulated ATmega2560 (16 MHz):\n"
          "USART0 on a pseudo-terminal (its path is printed on stdout), three modelled\n"
          "motors and encoders on the board's pins. Real time until SIGINT/SIGTERM,\n"
          "unless --lockstep.\n"
          "  --link PATH        also make PATH a symlink to the pty (re-made on replug)\n"
          "  --reverse-motor N  wheel N (1..3): motor leads swapped, it turns against DIR\n"
          "  --swap-encoder N   wheel N (1..3): encoder A and B swapped, it counts backwards\n"
          "  --reversed-motor I, --swapped-encoder I, --stall-wheel I\n"
          "                     the same (and a blocked wheel) by wheel INDEX 0..2, spelt as the\n"
          "                     Python emulator's options; all repeatable\n"
          "  --reset-on-open    reset the chip whenever a host opens the port, as an Arduino\n"
          "                     Mega's DTR auto-reset does\n"
          "  --encoder-ppr N    encoder pulses per motor revolution (x4 edges; default 300);\n"
          "                     the firmware must be built for the same ENCODER_PPR\n"
          "  --eeprom FILE      keep the chip's EEPROM in FILE across runs: a restart is a power\n"
          "                     cycle of the same board (its boot counter goes on); default\n"
          "                     PATH.eeprom with --link PATH, none without; '-': none (every\n"
          "                     start is a new, blank chip)\n"
          "  --profile PATH     count the awake cycles per instruction address; written to PATH\n"
          "                     (\"address cycles\" lines) at exit\n"
          "  --external-plant   the motors and the base are modelled by the process on the\n"
          "                     other end of stdin/stdout (the coupled twin of omni_base.sim.dynamics,\n"
          "                     docs/firmware-sim.md): it reads \"plant T_US H_US U1 U2 U3 EN\"\n"
          "                     (signed duties, driver enable) and answers \"angles A1 A2 A3 B1 B2 B3\n"
          "                     [V1 V2 V3 W1 W2 W3]\" (wheel angles in rad at T_US and T_US + H_US,\n"
          "                     and their speeds in rad/s)\n"
          "  --imu              an LSM6DSO on the SPI pins (CS D53), fed from the base's motion\n"
          "                     (the wheels through the kinematics, R 0.05 m and L 0.23 m unless\n"
          "                     --wheel-radius-m / --base-radius-m); without it no part answers\n"
          "  --plant-step-us N  its step, a multiple of 100 us in 100..100000 (default 4000); new\n"
          "                     duties reach it within 100 us whatever the step\n"
          "  --lockstep         simulated time moves only on commands, one line each on stdin:\n"
          "      run T_US | state | peek ADDR LEN | poke ADDR HEX | inject HEX (to the host)\n"
          "      feed HEX (to the firmware) | unplug | replug | reset [same-boot] | stall N 0|1\n"
          "      faults DROP_TX GARBLE_TX DROP_RX GARBLE_RX | deaf 0|1 | load-reset\n"
          "      profile PATH (with --profile) | estop open|closed | driver-fault 0|1\n"
          "      supply VOLTS | imu-errors OFFSET SCALE WALK NOISE SEED | quit\n"
          "    each answered by one line on stdout (\"ok ...\", \"state ...\" or \"error ...\").\n"
          "  In real time the input commands (estop open|closed: the wired e-stop loop on D10,\n"
          "  driver-fault 0|1: the drivers' fault output on D11, supply VOLTS: the battery\n"
          "  through the divider into A0) are read from stdin too, each answered on stdout;\n"
          "  with --external-plant they may precede a model's answer (no reply then).\n",
          out);
}

/* Wheel NUMBER 1..3 (as --reverse-motor/--swap-encoder document them) or INDEX 0..2 (the spelling of
 * the Python emulator's --reversed-motor/--swapped-encoder/--stall-wheel); returns the index. */
static int wheel_arg(const char *s, int first)
{
    char *end;
    long n = strtol(s, &end, 10);
    if (*s == 0 || *end != 0 || n < first || n >= first + N_WHEELS)
        harness_die("wheel must be %d..%d, got '%s'", first, first + N_WHEELS - 1, s);
    return (int)n - first;
}

static avr_cycle_count_t plant_step_arg(const char *s)
{
    char *end;
    long us = strtol(s, &end, 10);
    if (*s == 0 || *end != 0 || us < 100 || us > 100000 || us % 100 != 0)
        harness_die("--plant-step-us must be a multiple of 100 in 100..100000, got '%s'", s);
    return (avr_cycle_count_t)us * (avr_cycle_count_t)(F_CPU_HZ / 1e6);
}

int main(int argc, char **argv)
{
    const char *elf = NULL;
    bool lockstep = false;
    bool eeprom_default = true;
    const char *eeprom_path = NULL, *profile_path = NULL;
    bool reverse[N_WHEELS] = {0}, swap[N_WHEELS] = {0}, stall[N_WHEELS] = {0};
    bool imu_part = false;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--link") && i + 1 < argc)
            sim_link.path = argv[++i];
        else if (!strcmp(argv[i], "--profile") && i + 1 < argc)
            profile_path = argv[++i];
        else if (!strcmp(argv[i], "--encoder-ppr") && i + 1 < argc) {
            char *end;
            long ppr = strtol(argv[++i], &end, 10);
            if (*end || ppr < 1 || ppr > 100000)
                harness_die("--encoder-ppr must be 1..100000, got '%s'", argv[i]);
            edge_rad = 2.0 * M_PI / (4.0 * (double)ppr);
        } else if (!strcmp(argv[i], "--eeprom") && i + 1 < argc) {
            eeprom_path = argv[++i];
            eeprom_default = false;
        }
        else if (!strcmp(argv[i], "--imu"))
            imu_part = true;
        else if ((!strcmp(argv[i], "--wheel-radius-m") || !strcmp(argv[i], "--base-radius-m")) &&
                 i + 1 < argc) {
            char *end;
            double v = strtod(argv[i + 1], &end);
            if (*end || !(v > 0.0 && v < 10.0))
                harness_die("%s must be a length in metres, got '%s'", argv[i], argv[i + 1]);
            *(argv[i][2] == 'w' ? &body_wheel_radius_m : &body_base_radius_m) = v;
            i++;
        } else if (!strcmp(argv[i], "--reset-on-open"))
            sim_link.reset_on_open = true;
        else if (!strcmp(argv[i], "--lockstep"))
            lockstep = true;
        else if (!strcmp(argv[i], "--external-plant"))
            ext_plant = true;
        else if (!strcmp(argv[i], "--plant-step-us") && i + 1 < argc)
            ext_step_cycles = plant_step_arg(argv[++i]);
        else if (!strcmp(argv[i], "--reverse-motor") && i + 1 < argc)
            reverse[wheel_arg(argv[++i], 1)] = true;
        else if (!strcmp(argv[i], "--swap-encoder") && i + 1 < argc)
            swap[wheel_arg(argv[++i], 1)] = true;
        else if (!strcmp(argv[i], "--reversed-motor") && i + 1 < argc)
            reverse[wheel_arg(argv[++i], 0)] = true;
        else if (!strcmp(argv[i], "--swapped-encoder") && i + 1 < argc)
            swap[wheel_arg(argv[++i], 0)] = true;
        else if (!strcmp(argv[i], "--stall-wheel") && i + 1 < argc)
            stall[wheel_arg(argv[++i], 0)] = true;
        else if (!strcmp(argv[i], "-h") || !strcmp(argv[i], "--help")) {
            usage(stdout);
            return 0;
        } else if (argv[i][0] != '-' && !elf)
            elf = argv[i];
        else {
            usage(stderr);
            return 2;
        }
    }
    if (!elf) {
        usage(stderr);
        return 2;
    }
    static char default_eeprom[4096];
    if (eeprom_default && sim_link.path) { /* the board at --link PATH keeps its EEPROM beside it */
        snprintf(default_eeprom, sizeof default_eeprom, "%s.eeprom", sim_link.path);
        eeprom_path = default_eeprom;
    }
    if (eeprom_path && !strcmp(eeprom_path, "-"))
        eeprom_path = NULL;

    avr_global_logger_set(quiet_logger);
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0)
        harness_die("cannot read firmware %s", elf);
    avr = avr_make_mcu_by_name("atmega2560");
    if (!avr)
        harness_die("simavr has no atmega2560 core");
    avr_init(avr);
    avr->frequency = (uint32_t)F_CPU_HZ;
    avr->log = LOG_WARNING;
    avr->sleep = load_count_sleep;
    avr_load_firmware(avr, &fw);
    avr->frequency = (uint32_t)F_CPU_HZ; /* the board's crystal, whatever the ELF says */
    avr->vcc = avr->avcc = avr->aref = 5000; /* mV: the Mega's 5 V rail (the ADC needs them) */
    reset_attach(avr, eeprom_path);

    uint32_t flags = 0; /* no console echo, no sleeping in status polls: we keep time ourselves */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    if (!link_attach(avr, reset_host_opened_port, rand01))
        harness_die("simavr has no USART0 in this core");

    profile_attach(avr, profile_path != NULL);
    run_attach(avr);
    wheels_wire(avr);
    ext_attach(avr, commands_input, &stop_requested);
    inputs_attach(avr);
    imu_attach(avr, imu_part, harness_body);
    for (int i = 0; i < N_WHEELS; i++) {
        wheels[i].reverse_motor = reverse[i];
        wheels[i].swap_encoder = swap[i];
        wheels[i].stalled = stall[i];
        if (ext_plant && stall[i])
            harness_die("--stall-wheel: the external plant models the wheels (not with --external-plant)");
        if (ext_plant)
            wheels[i].theta = 0.0; /* the model's angle: its counts are floor(angle / edge) */
    }
    reset_power_up();

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    /* Run in the background of a shell, a read of the terminal would stop the harness
     * (SIGTTIN); ignored, the read fails instead and the commands wait for the foreground. */
    signal(SIGTTIN, SIG_IGN);

    link_open_pty();
    printf("%s\n", sim_link.pty_name);
    fflush(stdout);

    if (lockstep)
        commands_lockstep(avr, &stop_requested);
    else
        run_real_time();

    int rc = run_cpu_alive() ? 0 : 1;
    if (!run_cpu_alive())
        fprintf(stderr, "omni_base_sim: the CPU stopped (state %d) at %.6f s\n", avr->state,
            cycles_to_s(avr->cycle));
    reset_save_eeprom();
    link_close_pty();
    if (profile_path && profile_write(profile_path) != 0)
        fprintf(stderr, "omni_base_sim: cannot write %s: %s\n", profile_path, strerror(errno));
    return rc;
}
