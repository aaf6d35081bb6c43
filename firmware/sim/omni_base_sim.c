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
 * read from pins and registers.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <avr_eeprom.h>
#include <avr_extint.h>
#include <avr_ioport.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_cycle_timers.h>
#include <sim_elf.h>
#include <sim_irq.h>

#include "sim_imu.h"
#include "sim_inputs.h"
#include "sim_link.h"

#define F_CPU_HZ 16000000.0
#define N_WHEELS 3

/* Reference motor and encoder (FIRMWARE-DESIGN.md). */
#define MOTOR_MAX_SPEED_RAD_S 30.0
#define MOTOR_TIME_CONSTANT_S 0.05
#define ENCODER_PPR_DEFAULT 300 /* x4 decoding, gear 1: 1200 edges per revolution */
static double edge_rad = 2.0 * M_PI / (4.0 * ENCODER_PPR_DEFAULT); /* --encoder-ppr */
#define EDGE_RAD edge_rad

/* The model samples its inputs every 100 us: 5 PWM periods, 1/500 of the motor's time constant. */
#define MODEL_STEP_CYCLES 1600
/* Host bytes are taken from the pty every 100 us of simulated time. */
#define SERVICE_CYCLES 1600
/* Load is measured per window of one control tick (250 Hz). */
#define LOAD_WINDOW_CYCLES 64000
/* Real-time mode simulates in slices of 0.5 ms. */
#define SLICE_CYCLES 8000

/* ATmega2560 data-space addresses (avr-libc iomxx0_1.h). */
enum {
    R_PINA = 0x20, R_DDRA = 0x21, R_PORTA = 0x22,
    R_TCCR4A = 0xA0, R_TCCR4B = 0xA1, R_ICR4L = 0xA6, R_OCR4AL = 0xA8,
    R_DDRH = 0x101, R_MCUSR = 0x54,
    R_UCSR0A = 0xC0, R_UCSR0B = 0xC1, R_UCSR0C = 0xC2, R_UBRR0L = 0xC4, R_UBRR0H = 0xC5,
};

typedef struct wheel_t {
    int index;
    /* wiring */
    char enc_port;            /* 'E' or 'D' */
    int pin_a, pin_b;         /* bit numbers in enc_port */
    int pwm_bit_h;            /* PH3..PH5 */
    int com_shift;            /* COM4x1 bit in TCCR4A */
    int ocr_addr;             /* OCR4xL */
    int dir_bit;              /* PA0..PA2 */
    bool reverse_motor;       /* motor leads swapped: it turns against DIR */
    bool swap_encoder;        /* A and B swapped: the encoder counts the wrong way */
    bool stalled;
    /* state at seg_start */
    double w;                 /* rad/s */
    double theta;             /* rad */
    double w_inf;             /* speed the input drives towards in this segment */
    avr_cycle_count_t seg_start;
    int64_t pos;              /* edges: floor(theta / EDGE_RAD) as last signalled on the pins */
    double t_next;            /* time of the next scheduled edge, s; < 0: none */
    /* latest sampled inputs */
    double duty;
    int dir;
    int enabled;
    avr_irq_t *irq_a, *irq_b;
} wheel_t;

static avr_t *avr;
static wheel_t wheels[N_WHEELS];
static avr_cycle_count_t model_seg_start;

/* the byte faults' generator (sim_link.c draws from it) */
static uint64_t rng_state = 0x9E3779B97F4A7C15ull;

/* accounting */
static avr_cycle_count_t sleep_cycles;
static avr_cycle_count_t win_start_cycle, win_start_sleep;
static double load_worst, load_sum;
static uint64_t load_windows;

/* EEPROM and SRAM before the current boot (for a reboot that keeps the boot id) */
static uint8_t eeprom_before_boot[4096];
static uint32_t eeprom_size;
static uint8_t *sram_before_boot;

/* --eeprom FILE: the chip's EEPROM kept across runs, so a restart of the harness is a power cycle
 * of the same board (its reset counter goes on) */
static const char *eeprom_path;
static uint8_t eeprom_saved[4096];
static unsigned eeprom_checks;
static void save_eeprom(void);

static volatile sig_atomic_t stop_requested;

/* --profile: cycles spent at each flash word address while awake */
static uint64_t *profile_cycles;
static const char *profile_path;
/* the same for the current 4 ms load window and for the worst one so far (PATH.worst) */
static uint64_t *window_cycles, *worst_cycles;
static uint32_t *window_touched; /* word addresses with cycles in the current window */
static uint32_t window_touched_n;
static void window_profile_close(bool worst);
static void reply(const char *fmt, ...);

static double rand01(void)
{
    /* xorshift64*: deterministic fault injection, same sequence every run */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (double)((rng_state * 0x2545F4914F6CDD1Dull) >> 11) / 9007199254740992.0;
}

static double cycles_to_s(avr_cycle_count_t c)
{
    return (double)c / F_CPU_HZ;
}

static void die(const char *fmt, ...)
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
/* motor + encoder model                                                                      */

static double angle_at(const wheel_t *wh, double t);
static double speed_at(const wheel_t *wh, double t);

/* The base's geometry for the IMU's body motion (--wheel-radius-m, --base-radius-m): the
 * paper's three wheels at 0, 120 and 240 degrees, each rim speed R*w_i = -sin(a_i) vx +
 * cos(a_i) vy + L*wz in the body frame (omni_base/kinematics.py), so wz = R*sum(w_i)/(3L) and
 * the yaw is R*sum(theta_i)/(3L); the wheels do not slip here. */
static double body_wheel_radius_m = 0.05, body_base_radius_m = 0.23;
/* With the external plant the model may send the body's own motion over its step (the line
 * "imu-body Y0 Y1 W0 W1 VX0 VY0 VX1 VY1" before its answer: yaw and yaw rate, body-frame
 * velocity at both ends), slip included: the IMU then follows that (yaw as the cubic through
 * both ends, the velocity a straight line). */
static bool ext_have_body;
static double ext_body[8], ext_body_next[8];
static bool ext_body_pending;
static bool ext_body_valid(void);
static void ext_body_at(double *yaw_rad, double *vx_m_s, double *vy_m_s);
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
        double w = speed_at(wh, t);
        sum_a += angle_at(wh, t);
        vx += -sin(alpha) * w;
        vy += cos(alpha) * w;
    }
    double r = body_wheel_radius_m;
    *yaw_rad = r * sum_a / (3.0 * body_base_radius_m);
    *vx_m_s = r * vx * 2.0 / 3.0;
    *vy_m_s = r * vy * 2.0 / 3.0;
}

static int any_input_command(const char *line, char *answer, size_t n)
{
    double v[8];
    if (!strncmp(line, "imu-body", 8)) {
        if (sscanf(line, "imu-body %lf %lf %lf %lf %lf %lf %lf %lf", &v[0], &v[1], &v[2], &v[3],
                   &v[4], &v[5], &v[6], &v[7]) != 8) {
            snprintf(answer, n, "error imu-body Y0 Y1 W0 W1 VX0 VY0 VX1 VY1");
            return -1;
        }
        for (int k = 0; k < 8; k++)
            if (!isfinite(v[k])) {
                snprintf(answer, n, "error imu-body: value %d is not finite", k);
                return -1;
            }
        memcpy(ext_body_next, v, sizeof v);
        ext_body_pending = true; /* for the step the next answer starts */
        snprintf(answer, n, "ok");
        return 1;
    }
    int done = inputs_command(line, answer, n);
    return done != 0 ? done : imu_command(line, answer, n);
}

static double angle_at(const wheel_t *wh, double t)
{
    /* closed form of the first-order motor over a segment with constant input */
    double dw = wh->w - wh->w_inf;
    double tau = MOTOR_TIME_CONSTANT_S;
    return wh->theta + wh->w_inf * t + dw * tau * (1.0 - exp(-t / tau));
}

static double speed_at(const wheel_t *wh, double t)
{
    return wh->w_inf + (wh->w - wh->w_inf) * exp(-t / MOTOR_TIME_CONSTANT_S);
}

/* Is the angle at t (from seg start) outside the current edge cell [pos, pos+1) * EDGE_RAD? */
static int cell_exit(const wheel_t *wh, double t)
{
    double a = angle_at(wh, t);
    if (a >= (double)(wh->pos + 1) * EDGE_RAD)
        return 1;
    if (a < (double)wh->pos * EDGE_RAD)
        return -1;
    return 0;
}

/* First time in (t0, t1] (seconds from seg start) the angle leaves the current cell; < 0: none.
 * The angle is monotonic on each side of the speed's zero, so split there and bisect. */
static double next_exit(const wheel_t *wh, double t0, double t1)
{
    double bounds[3] = {t0, t1, t1};
    int n = 2;
    double dw = wh->w - wh->w_inf;
    if (wh->w_inf != 0.0 && dw != 0.0) {
        double ratio = -wh->w_inf / dw; /* exp(-t/tau) at the zero of the speed */
        if (ratio > 0.0 && ratio < 1.0) {
            double tz = -MOTOR_TIME_CONSTANT_S * log(ratio);
            if (tz > t0 && tz < t1) {
                bounds[1] = tz;
                bounds[2] = t1;
                n = 3;
            }
        }
    }
    for (int k = 0; k + 1 < n; k++) {
        double lo = bounds[k], hi = bounds[k + 1];
        if (!cell_exit(wh, hi))
            continue;
        for (int it = 0; it < 40 && hi - lo > 1e-10; it++) {
            double mid = 0.5 * (lo + hi);
            if (cell_exit(wh, mid))
                hi = mid;
            else
                lo = mid;
        }
        return hi;
    }
    return -1.0;
}

static void update_ext_pull(wheel_t *wh)
{
    /* The encoder drives its pins: make that the port's external level too, so a firmware write
     * to PORTx/DDRx (pull-ups) does not override the model's levels in simavr. */
    uint8_t mask = 0, value = 0;
    for (int i = 0; i < N_WHEELS; i++) {
        wheel_t *o = &wheels[i];
        if (o->enc_port != wh->enc_port)
            continue;
        int st = (int)(o->pos & 3);
        int a = (st == 1 || st == 2), b = (st >= 2);
        if (o->swap_encoder) {
            int t = a;
            a = b;
            b = t;
        }
        mask |= (1 << o->pin_a) | (1 << o->pin_b);
        value |= (a << o->pin_a) | (b << o->pin_b);
    }
    avr_ioport_external_t ext = {.name = wh->enc_port, .mask = mask, .value = value};
    avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(wh->enc_port), &ext);
}

static void drive_pins(wheel_t *wh, bool force)
{
    /* quadrature: pos & 3 = 0,1,2,3 -> (A,B) = 00,10,11,01; counting up = A leads B */
    int st = (int)(wh->pos & 3);
    int a = (st == 1 || st == 2), b = (st >= 2);
    if (wh->swap_encoder) {
        int t = a;
        a = b;
        b = t;
    }
    update_ext_pull(wh);
    if (force || wh->irq_a->value != (uint32_t)a)
        avr_raise_irq(wh->irq_a, a);
    if (force || wh->irq_b->value != (uint32_t)b)
        avr_raise_irq(wh->irq_b, b);
}

static avr_cycle_count_t edge_timer(avr_t *a, avr_cycle_count_t when, void *param);

static void schedule_next_edge(wheel_t *wh, double from_t, double seg_len)
{
    double t = next_exit(wh, from_t, seg_len);
    wh->t_next = t;
    if (t < 0.0) {
        avr_cycle_timer_cancel(avr, edge_timer, wh);
        return;
    }
    avr_cycle_count_t at = wh->seg_start + (avr_cycle_count_t)ceil(t * F_CPU_HZ);
    if (at <= avr->cycle)
        at = avr->cycle + 1;
    avr_cycle_timer_register(avr, at - avr->cycle, edge_timer, wh);
}

static void apply_edge(wheel_t *wh, double t)
{
    wh->pos += cell_exit(wh, t);
    drive_pins(wh, false);
}

static avr_cycle_count_t edge_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)when;
    wheel_t *wh = param;
    if (wh->t_next < 0.0)
        return 0;
    double t = wh->t_next;
    apply_edge(wh, t);
    double seg_len = MODEL_STEP_CYCLES / F_CPU_HZ;
    double nt = next_exit(wh, t, seg_len);
    wh->t_next = nt;
    if (nt < 0.0)
        return 0;
    avr_cycle_count_t at = wh->seg_start + (avr_cycle_count_t)ceil(nt * F_CPU_HZ);
    return at <= avr->cycle ? avr->cycle + 1 : at;
}

static uint16_t rd16(int addr)
{
    return (uint16_t)(avr->data[addr] | (avr->data[addr + 1] << 8));
}

static void sample_inputs(wheel_t *wh)
{
    uint8_t porta = avr->data[R_PORTA], ddra = avr->data[R_DDRA];
    /* EN is an input with an external pull-down at reset: enabled only when driven high */
    wh->enabled = (ddra & (1 << 3)) && (porta & (1 << 3));
    wh->dir = ((ddra & (1 << wh->dir_bit)) && (porta & (1 << wh->dir_bit))) ? 1 : -1;
    uint16_t top = rd16(R_ICR4L);
    uint16_t ocr = rd16(wh->ocr_addr);
    bool connected = (avr->data[R_TCCR4A] & (1 << wh->com_shift)) &&
             (avr->data[R_DDRH] & (1 << wh->pwm_bit_h)) &&
             (avr->data[R_TCCR4B] & 0x07); /* the timer clock is on */
    double duty = 0.0;
    if (connected && top > 0)
        duty = ocr >= top ? 1.0 : (double)ocr / (double)top;
    wh->duty = duty;
}

static void advance_segment(wheel_t *wh, avr_cycle_count_t now)
{
    double t = cycles_to_s(now - wh->seg_start);
    wh->theta = angle_at(wh, t);
    wh->w = speed_at(wh, t);
    wh->seg_start = now;
}

static void start_segment(wheel_t *wh)
{
    sample_inputs(wh);
    double sign = wh->reverse_motor ? -1.0 : 1.0;
    wh->w_inf = wh->enabled ? MOTOR_MAX_SPEED_RAD_S * wh->duty * wh->dir * sign : 0.0;
    if (wh->stalled) {
        wh->w = 0.0;
        wh->w_inf = 0.0;
    }
    /* an edge due at (or numerically just before) the boundary is signalled now */
    int guard = 0;
    while (cell_exit(wh, 0.0) && guard++ < 4)
        apply_edge(wh, 0.0);
    schedule_next_edge(wh, 0.0, MODEL_STEP_CYCLES / F_CPU_HZ);
}

static bool ext_plant; /* --external-plant: the motors and the base are modelled outside */
static void ext_model_tick(avr_cycle_count_t now, bool may_request);

static avr_cycle_count_t model_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    if (ext_plant) {
        ext_model_tick(when, true);
        model_seg_start = when;
        return when + MODEL_STEP_CYCLES;
    }
    for (int i = 0; i < N_WHEELS; i++) {
        advance_segment(&wheels[i], when);
        start_segment(&wheels[i]);
    }
    model_seg_start = when;
    return when + MODEL_STEP_CYCLES;
}

static avr_cycle_count_t load_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    avr_cycle_count_t total = when - win_start_cycle;
    avr_cycle_count_t slept = sleep_cycles - win_start_sleep;
    if (total > 0) {
        double load = 1.0 - (double)slept / (double)total;
        if (load < 0.0)
            load = 0.0;
        bool worst = load > load_worst;
        if (worst)
            load_worst = load;
        window_profile_close(worst);
        load_sum += load;
        load_windows++;
    }
    win_start_cycle = when;
    win_start_sleep = sleep_cycles;
    return when + LOAD_WINDOW_CYCLES;
}

static void wire_wheels(void)
{
    static const struct {
        char port;
        int a, b, pwm_h, com, ocr, dir;
    } map[N_WHEELS] = {
        /* encoder A/B, PWM OC4x on PH3..5 (COM4A1/B1/C1 = bits 7/5/3), DIR PA0..2 */
        {'E', 4, 5, 3, 7, R_OCR4AL, 0},
        {'D', 0, 1, 4, 5, R_OCR4AL + 2, 1},
        {'D', 2, 3, 5, 3, R_OCR4AL + 4, 2},
    };
    for (int i = 0; i < N_WHEELS; i++) {
        wheel_t *wh = &wheels[i];
        wh->index = i;
        wh->enc_port = map[i].port;
        wh->pin_a = map[i].a;
        wh->pin_b = map[i].b;
        wh->pwm_bit_h = map[i].pwm_h;
        wh->com_shift = map[i].com;
        wh->ocr_addr = map[i].ocr;
        wh->dir_bit = map[i].dir;
        wh->theta = 0.5 * EDGE_RAD; /* mid-cell: not sitting on an edge at power-up */
        wh->pos = 0;
        wh->t_next = -1.0;
        wh->irq_a = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(wh->enc_port), wh->pin_a);
        wh->irq_b = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(wh->enc_port), wh->pin_b);
        if (!wh->irq_a || !wh->irq_b)
            die("no IO port %c in this core", wh->enc_port);
    }
}

/* After power-up or reset: pins at the model's levels, timers (avr_reset drops them) again. */
static void start_model_timers(void)
{
    /* simavr polls a low pin every cycle in level mode (the reset default) and keeps raising the
     * interrupt even after the firmware selected "any edge": the encoders are edge sources */
    for (int n = 0; n < 8; n++)
        avr_extint_set_strict_lvl_trig(avr, (uint8_t)n, 0);
    for (int i = 0; i < N_WHEELS; i++) {
        wheel_t *wh = &wheels[i];
        advance_segment(wh, avr->cycle);
        drive_pins(wh, true);
    }
    inputs_reset(); /* the e-stop loop, the drivers' fault output */
    imu_reset();    /* the IMU's registers and its sampling */
    if (ext_plant)
        ext_model_tick(avr->cycle, false); /* no request here: it may precede the pty line */
    else
        for (int i = 0; i < N_WHEELS; i++)
            start_segment(&wheels[i]);
    model_seg_start = avr->cycle;
    /* The external plant's samples (and so its requests) stay on the 100 us grid of simulated
     * time even after a reset at any cycle: every T_US is then a whole microsecond, which the
     * model's integer-nanosecond clock takes exactly (docs/firmware-sim.md). */
    avr_cycle_count_t first = MODEL_STEP_CYCLES;
    if (ext_plant)
        first -= avr->cycle % MODEL_STEP_CYCLES;
    avr_cycle_timer_register(avr, first, model_timer, NULL);
    win_start_cycle = avr->cycle;
    win_start_sleep = sleep_cycles;
    avr_cycle_timer_register(avr, LOAD_WINDOW_CYCLES, load_timer, NULL);
}

/* ------------------------------------------------------------------------------------------ */
/* external plant (--external-plant): the coupled twin of omni_base.sim.dynamics               */
/*
 * The motors and the base are modelled outside the harness (the Python dynamic model,
 * omni_base/sim/dynamics.py); the harness only turns the firmware's pins into the model's inputs
 * and the model's wheel angles into encoder edges. One line each way, on stdout / stdin (in
 * lock-step mode interleaved with the command answers, before a command's own answer):
 *   harness: "plant T_US H_US U1 U2 U3 EN": from simulated time T_US on, the signed duty of each
 *            motor (OCR4x/ICR4 x DIR sign x motor polarity) and the driver enable; advance H_US;
 *   model:   "angles A1 A2 A3 B1 B2 B3 [V1 V2 V3 W1 W2 W3]": the wheel angles (rad) at T_US
 *            and at T_US + H_US, and optionally the wheel speeds (rad/s) at both.
 * The inputs are sampled every 100 us; when they change (the firmware's control tick wrote new
 * duties) before the current step ends, the harness asks again at once with a T_US inside the
 * step: the model goes back to the step's start, advances to T_US with the old inputs and takes
 * the new ones from there. So an input reaches the model within one 100 us sample, whatever
 * the step. Between the two ends of a step the wheel follows the cubic through both angles and
 * speeds (Hermite; without speeds, a straight line), taken as a straight line over each 100 us
 * sample (within 0.1 urad of the cubic), and each edge is a cycle timer at the exact cycle that
 * line crosses it (as for the built-in model). With the speeds a step of a whole control tick
 * places the edges as finely as a 1 ms one.
 */
static avr_cycle_count_t ext_step_cycles = 64000; /* --plant-step-us, default 4 ms */
static avr_cycle_count_t ext_start, ext_end;      /* the current step */
static bool ext_have_step;
static double ext_a0[N_WHEELS], ext_a1[N_WHEELS]; /* wheel angles at its start and end */
static double ext_v0[N_WHEELS], ext_v1[N_WHEELS]; /* and speeds (= the chord without them) */
static double ext_u[N_WHEELS];                    /* the inputs it was computed with */
static int ext_en;
static uint64_t ext_requests, ext_cuts;

static void ext_inputs(double u[N_WHEELS], int *en)
{
    *en = 0;
    for (int i = 0; i < N_WHEELS; i++) {
        wheel_t *wh = &wheels[i];
        sample_inputs(wh);
        double sign = wh->reverse_motor ? -1.0 : 1.0;
        u[i] = wh->duty * wh->dir * sign;
        *en = wh->enabled; /* one EN pin drives the three drivers */
    }
}

static double ext_angle(int i, avr_cycle_count_t now)
{
    if (!ext_have_step)
        return wheels[i].theta;
    double f = (double)(now - ext_start) / (double)(ext_end - ext_start);
    if (f >= 1.0)
        return ext_a1[i];
    /* cubic Hermite on [0, 1] in f, the speeds scaled by the step's length */
    double h = cycles_to_s(ext_end - ext_start), f2 = f * f, f3 = f2 * f;
    return (2 * f3 - 3 * f2 + 1) * ext_a0[i] + (f3 - 2 * f2 + f) * h * ext_v0[i] +
           (-2 * f3 + 3 * f2) * ext_a1[i] + (f3 - f2) * h * ext_v1[i];
}

static void ext_hold(avr_cycle_count_t now)
{
    if (ext_have_body) { /* the body stays where it is, at rest */
        double yaw, vx, vy;
        ext_body_at(&yaw, &vx, &vy);
        double still[8] = {yaw, yaw, 0, 0, 0, 0, 0, 0};
        memcpy(ext_body, still, sizeof still);
    }
    /* no model any more (its end of the channel closed): the wheels stay where they are */
    for (int i = 0; i < N_WHEELS; i++) {
        ext_a0[i] = ext_a1[i] = ext_angle(i, now);
        ext_v0[i] = ext_v1[i] = 0.0;
    }
    ext_start = now;
    ext_end = now + ext_step_cycles;
    ext_have_step = true;
}

static void ext_request(avr_cycle_count_t now, const double u[N_WHEELS], int en)
{
    if (stop_requested) {
        ext_hold(now);
        return;
    }
    if (ext_have_step && now < ext_end)
        ext_cuts++;
    ext_requests++;
    /* times in us to the cycle (1/16 us: four decimals are exact), so the model's step ends
     * and the next request agree to the bit */
    const double cycles_per_us = F_CPU_HZ / 1e6;
    printf("plant %.4f %.4f %.9g %.9g %.9g %d\n", (double)now / cycles_per_us,
           (double)ext_step_cycles / cycles_per_us, u[0], u[1], u[2], en);
    fflush(stdout);
    char line[512];
    double a[4 * N_WHEELS];
    for (;;) {
        if (!fgets(line, sizeof line, stdin)) {
            stop_requested = 1;
            ext_hold(now);
            return;
        }
        /* Input commands (estop, driver-fault, supply) may come before the answer: the twin's
         * battery voltage, or what its user typed. Done at once, without a reply line. */
        char ignored[160];
        if (any_input_command(line, ignored, sizeof ignored) == 0)
            break;
    }
    int n = sscanf(line, "angles %lf %lf %lf %lf %lf %lf %lf %lf %lf %lf %lf %lf", &a[0], &a[1],
                   &a[2], &a[3], &a[4], &a[5], &a[6], &a[7], &a[8], &a[9], &a[10], &a[11]);
    if (n != 2 * N_WHEELS && n != 4 * N_WHEELS)
        die("external plant: expected \"angles A1 A2 A3 B1 B2 B3 [V1 V2 V3 W1 W2 W3]\", got: %s",
            line);
    for (int k = 0; k < n; k++)
        if (!isfinite(a[k]))
            die("external plant: value %d is not finite: %s", k, line);
    double step_s = cycles_to_s(ext_step_cycles);
    for (int i = 0; i < N_WHEELS; i++) {
        ext_a0[i] = a[i];
        ext_a1[i] = a[N_WHEELS + i];
        double chord = (ext_a1[i] - ext_a0[i]) / step_s;
        ext_v0[i] = n == 4 * N_WHEELS ? a[2 * N_WHEELS + i] : chord;
        ext_v1[i] = n == 4 * N_WHEELS ? a[3 * N_WHEELS + i] : chord;
        ext_u[i] = u[i];
    }
    ext_en = en;
    ext_start = now;
    ext_end = now + ext_step_cycles;
    ext_have_step = true;
    ext_have_body = ext_body_pending;
    if (ext_body_pending)
        memcpy(ext_body, ext_body_next, sizeof ext_body);
    ext_body_pending = false;
}

static bool ext_body_valid(void)
{
    return ext_plant && ext_have_step && ext_have_body;
}

static void ext_body_at(double *yaw_rad, double *vx_m_s, double *vy_m_s)
{
    double f = (double)(avr->cycle - ext_start) / (double)(ext_end - ext_start);
    if (f > 1.0)
        f = 1.0;
    double h = cycles_to_s(ext_end - ext_start), f2 = f * f, f3 = f2 * f;
    *yaw_rad = (2 * f3 - 3 * f2 + 1) * ext_body[0] + (f3 - 2 * f2 + f) * h * ext_body[2] +
               (-2 * f3 + 3 * f2) * ext_body[1] + (f3 - f2) * h * ext_body[3];
    *vx_m_s = ext_body[4] + f * (ext_body[6] - ext_body[4]);
    *vy_m_s = ext_body[5] + f * (ext_body[7] - ext_body[5]);
}

/* Every 100 us (and after a reset, without asking): inputs, maybe a new step, edge timers. */
static void ext_model_tick(avr_cycle_count_t now, bool may_request)
{
    if (may_request) {
        double u[N_WHEELS];
        int en;
        ext_inputs(u, &en);
        bool due = !ext_have_step || now >= ext_end || en != ext_en;
        for (int i = 0; i < N_WHEELS; i++)
            due = due || u[i] != ext_u[i];
        if (due)
            ext_request(now, u, en);
    }
    const double seg_s = MODEL_STEP_CYCLES / F_CPU_HZ;
    for (int i = 0; i < N_WHEELS; i++) {
        wheel_t *wh = &wheels[i];
        wh->seg_start = now;
        wh->theta = ext_angle(i, now);
        /* a straight line to the curve 100 us on: angle_at()/next_exit() with w = w_inf */
        wh->w = wh->w_inf = ext_have_step && now < ext_end
                                ? (ext_angle(i, now + MODEL_STEP_CYCLES) - wh->theta) / seg_s
                                : 0.0;
        int guard = 0;
        while (cell_exit(wh, 0.0) && guard++ < 4)
            apply_edge(wh, 0.0);
        schedule_next_edge(wh, 0.0, MODEL_STEP_CYCLES / F_CPU_HZ);
    }
}


/* ------------------------------------------------------------------------------------------ */
/* running                                                                                     */

static void count_sleep(avr_t *a, avr_cycle_count_t how_long)
{
    (void)a;
    /* simavr's default sleeps the process; we throttle ourselves and only count idle cycles */
    sleep_cycles += how_long + 1;
}

static bool cpu_alive(void)
{
    return avr->state == cpu_Running || avr->state == cpu_Sleeping;
}

/* avr_cycle_timer_status() reads 0 for a timer that is due but not yet run: walk the list. */
static bool timer_scheduled(avr_cycle_timer_t timer, void *param)
{
    for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next)
        if (t->timer == timer && t->param == param)
            return true;
    return false;
}

static void run_until(avr_cycle_count_t target)
{
    static avr_cycle_count_t next_service;
    while (avr->cycle < target && cpu_alive()) {
        if (avr->cycle >= next_service) {
            link_read_host();
            next_service = avr->cycle + SERVICE_CYCLES;
            if (++eeprom_checks % 100 == 0) /* every 10 ms */
                save_eeprom();
            /* a reset from inside (the watchdog) drops every cycle timer: the motors and
             * encoders must not freeze with it */
            if (!timer_scheduled(model_timer, NULL)) {
                link_drop_rx();
                start_model_timers();
            }
        }
        if (profile_cycles && avr->state == cpu_Running) {
            avr_flashaddr_t pc = avr->pc;
            avr_cycle_count_t before = avr->cycle, slept = sleep_cycles;
            avr_run(avr);
            /* what the instruction (and an interrupt entry) took, minus any sleep */
            avr_cycle_count_t spent = avr->cycle - before - (sleep_cycles - slept);
            if (pc / 2 <= (avr_flashaddr_t)(avr->flashend / 2)) {
                profile_cycles[pc / 2] += spent;
                if (!window_cycles[pc / 2] && spent)
                    window_touched[window_touched_n++] = pc / 2;
                window_cycles[pc / 2] += spent;
            }
        } else {
            avr_run(avr);
        }
    }
}

/* End of a load window: its profile becomes the worst window's when it is the worst so far. */
static void window_profile_close(bool worst)
{
    if (!window_cycles)
        return;
    if (worst) {
        memset(worst_cycles, 0, ((size_t)avr->flashend / 2 + 1) * sizeof *worst_cycles);
        for (uint32_t i = 0; i < window_touched_n; i++)
            worst_cycles[window_touched[i]] = window_cycles[window_touched[i]];
    }
    for (uint32_t i = 0; i < window_touched_n; i++)
        window_cycles[window_touched[i]] = 0;
    window_touched_n = 0;
}

static int write_profile_of(const char *path, const uint64_t *cycles)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return -1;
    /* byte address of the instruction, cycles spent there while awake */
    for (uint32_t w = 0; w <= (uint32_t)(avr->flashend / 2); w++)
        if (cycles[w])
            fprintf(f, "%06x %llu\n", w * 2, (unsigned long long)cycles[w]);
    return fclose(f);
}

/* PATH: the whole run's; PATH.worst: the worst 4 ms load window's (since the last load-reset) */
static int write_profile(const char *path)
{
    char worst_path[4096];
    snprintf(worst_path, sizeof worst_path, "%s.worst", path);
    if (write_profile_of(path, profile_cycles) != 0)
        return -1;
    return write_profile_of(worst_path, worst_cycles);
}

/* The EEPROM into its file when it changed since the last save (tmp + rename: a killed harness
 * leaves the old or the new content, never half of it). */
static void save_eeprom(void)
{
    if (!eeprom_path || !eeprom_size)
        return;
    uint8_t now[sizeof eeprom_saved];
    avr_eeprom_desc_t d = {.ee = now, .offset = 0, .size = eeprom_size};
    avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
    if (!memcmp(now, eeprom_saved, eeprom_size))
        return;
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.tmp%d", eeprom_path, (int)getpid());
    FILE *f = fopen(tmp, "wb");
    if (!f || fwrite(now, 1, eeprom_size, f) != eeprom_size || fclose(f) != 0 ||
        rename(tmp, eeprom_path) != 0) {
        fprintf(stderr, "omni_base_sim: cannot write %s: %s\n", eeprom_path, strerror(errno));
        unlink(tmp);
        eeprom_path = NULL; /* say it once */
        return;
    }
    memcpy(eeprom_saved, now, eeprom_size);
}

/* The EEPROM from its file, if there is one of the chip's size; else it stays as the ELF left it
 * (blank: a new board). */
static void load_eeprom(void)
{
    avr_eeprom_desc_t d = {.ee = eeprom_saved, .offset = 0, .size = eeprom_size};
    if (eeprom_size)
        avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
    if (!eeprom_path || !eeprom_size)
        return;
    FILE *f = fopen(eeprom_path, "rb");
    if (!f)
        return;
    uint8_t buf[sizeof eeprom_saved];
    size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    if (n != eeprom_size) {
        fprintf(stderr, "omni_base_sim: %s is %zu bytes, not this chip's %u: ignored\n",
                eeprom_path, n, eeprom_size);
        return;
    }
    memcpy(eeprom_saved, buf, n);
    avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
}

static void snapshot_before_boot(void)
{
    avr_eeprom_desc_t d = {.ee = eeprom_before_boot, .offset = 0, .size = eeprom_size};
    if (eeprom_size)
        avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
    if (!sram_before_boot)
        sram_before_boot = malloc((size_t)avr->ramend + 1);
    memcpy(sram_before_boot, avr->data, (size_t)avr->ramend + 1);
}

static void reset_board(bool same_boot)
{
    if (same_boot) {
        /* EEPROM and RAM as they were before the current boot: the firmware meets exactly the
         * state it booted from last time and derives the same boot id again (a board whose
         * boot-counter write was lost, with no entropy source) */
        avr_eeprom_desc_t d = {.ee = eeprom_before_boot, .offset = 0, .size = eeprom_size};
        if (eeprom_size)
            avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
        size_t io_end = (size_t)avr->ioend + 1;
        memcpy(avr->data + io_end, sram_before_boot + io_end, (size_t)avr->ramend + 1 - io_end);
    } else {
        snapshot_before_boot();
    }
    avr_reset(avr);
    avr->data[R_MCUSR] |= 0x02; /* EXTRF: what the reset button (or DTR auto-reset) leaves */
    link_drop_rx(); /* avr_reset dropped its timer; bytes arriving in reset are lost */
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    start_model_timers();
}

/* A host opened the port of a board with the Mega's auto-reset: DTR falls, the board resets. */
static void host_opened_port(void)
{
    reset_board(false);
}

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

/* Real time with the built-in motors: input commands (estop open|closed, driver-fault 0|1,
 * supply VOLTS) typed on stdin, each answered on stdout. Never waits: a look per slice. */
static void real_time_commands(void)
{
    static bool stdin_closed;
    static char pending[512];
    static size_t used;
    if (stdin_closed)
        return;
    struct pollfd pfd = {.fd = 0, .events = POLLIN};
    if (poll(&pfd, 1, 0) <= 0 || !(pfd.revents & (POLLIN | POLLHUP)))
        return;
    ssize_t n = read(0, pending + used, sizeof pending - 1 - used);
    if (n < 0 && (errno == EIO || errno == EAGAIN || errno == EINTR))
        return; /* a background job reading its terminal (SIGTTIN ignored): later, maybe */
    if (n <= 0) {
        stdin_closed = true; /* /dev/null, or the end of a pipe: no commands */
        return;
    }
    used += (size_t)n;
    pending[used] = 0;
    char *start = pending, *end;
    while ((end = strchr(start, '\n')) != NULL) {
        *end = 0;
        char answer[160];
        if (start[0] && any_input_command(start, answer, sizeof answer) == 0)
            snprintf(answer, sizeof answer, "error unknown command: %s", start);
        if (start[0])
            reply("%s", answer);
        start = end + 1;
    }
    used = strlen(start);
    memmove(pending, start, used + 1);
    if (used == sizeof pending - 1)
        used = 0; /* a line longer than the buffer: dropped */
}

static void run_real_time(void)
{
    double real0 = now_real_s();
    avr_cycle_count_t cycle0 = avr->cycle;
    double last_warning = -1e9, worst_lag = 0.0;
    while (!stop_requested && cpu_alive()) {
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
            real_time_commands(); /* with the twin, its commands come on the plant channel */
        run_until(target);
    }
}

static void reply(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stdout, fmt, ap);
    va_end(ap);
    fputc('\n', stdout);
    fflush(stdout);
}

static int hex_decode(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (s[0] && s[1] && n < cap) {
        unsigned v;
        if (sscanf(s, "%2x", &v) != 1)
            return -1;
        out[n++] = (uint8_t)v;
        s += 2;
    }
    return (int)n;
}

static void reply_state(void)
{
    char buf[2048];
    int n = snprintf(buf, sizeof buf, "state t_us=%.3f cycles=%llu slept=%llu",
             cycles_to_s(avr->cycle) * 1e6, (unsigned long long)avr->cycle,
             (unsigned long long)sleep_cycles);
    const char *keys[] = {"speed", "angle", "edges", "duty", "dir", "enabled"};
    for (int k = 0; k < 6; k++) {
        n += snprintf(buf + n, sizeof buf - n, " %s=", keys[k]);
        for (int i = 0; i < N_WHEELS; i++) {
            wheel_t *wh = &wheels[i];
            double t = cycles_to_s(avr->cycle - wh->seg_start);
            const char *sep = i ? "," : "";
            switch (k) {
            case 0: n += snprintf(buf + n, sizeof buf - n, "%s%.9g", sep, speed_at(wh, t)); break;
            case 1: /* from the power-up angle (the cells start mid-edge) */
                n += snprintf(buf + n, sizeof buf - n, "%s%.12g", sep,
                              angle_at(wh, t) - (ext_plant ? 0.0 : 0.5 * EDGE_RAD));
                break;
            case 2:
                n += snprintf(buf + n, sizeof buf - n, "%s%lld", sep, (long long)wh->pos);
                break;
            case 3: n += snprintf(buf + n, sizeof buf - n, "%s%.6f", sep, wh->duty); break;
            case 4: n += snprintf(buf + n, sizeof buf - n, "%s%d", sep, wh->dir); break;
            case 5: n += snprintf(buf + n, sizeof buf - n, "%s%d", sep, wh->enabled); break;
            }
        }
    }
    snprintf(buf + n, sizeof buf - n,
         " pc=0x%05x cpu=%s load_worst=%.6f load_mean=%.6f tx_bytes=%llu rx_bytes=%llu"
         " tx_dropped=%llu",
         (unsigned)avr->pc,
         avr->state == cpu_Running    ? "running"
         : avr->state == cpu_Sleeping ? "sleeping"
                                      : "stopped",
         load_worst, load_windows ? load_sum / load_windows : 0.0,
         (unsigned long long)sim_link.tx_bytes, (unsigned long long)sim_link.rx_bytes,
         (unsigned long long)sim_link.tx_dropped);
    size_t used_inputs = strlen(buf);
    inputs_state(buf + used_inputs, sizeof buf - used_inputs);
    used_inputs = strlen(buf);
    imu_state(buf + used_inputs, sizeof buf - used_inputs);
    if (ext_plant) {
        size_t used = strlen(buf);
        snprintf(buf + used, sizeof buf - used, " plant_requests=%llu plant_cuts=%llu",
                 (unsigned long long)ext_requests, (unsigned long long)ext_cuts);
    }
    reply("%s", buf);
}

static void run_lockstep(void)
{
    char line[1 << 16];
    while (!stop_requested && fgets(line, sizeof line, stdin)) {
        char cmd[32] = "";
        char arg[sizeof line] = "";
        double x = 0;
        unsigned addr = 0, len = 0;
        int i = 0, on = 0;
        line[strcspn(line, "\r\n")] = 0;
        if (sscanf(line, "%31s", cmd) != 1)
            continue;
        if (!strcmp(cmd, "run") && sscanf(line, "run %lf", &x) == 1) {
            avr_cycle_count_t target = (avr_cycle_count_t)llround(x * F_CPU_HZ / 1e6);
            link_read_host();
            run_until(target);
            if (!cpu_alive())
                reply("error cpu stopped (state %d) at t_us=%.3f", avr->state,
                      cycles_to_s(avr->cycle) * 1e6);
            else
                reply("ok %.3f", cycles_to_s(avr->cycle) * 1e6);
        } else if (!strcmp(cmd, "state")) {
            reply_state();
        } else if (!strcmp(cmd, "peek") && sscanf(line, "peek %x %u", &addr, &len) == 2) {
            if (addr + len > (unsigned)avr->ramend + 1 || len > 1024) {
                reply("error peek out of range");
                continue;
            }
            char out[2100];
            for (unsigned k = 0; k < len; k++)
                sprintf(out + 2 * k, "%02x", avr->data[addr + k]);
            out[2 * len] = 0;
            reply("ok %s", out);
        } else if (!strcmp(cmd, "poke") && sscanf(line, "poke %x %s", &addr, arg) == 2) {
            uint8_t data[1024];
            int n = hex_decode(arg, data, sizeof data);
            if (n < 0 || addr + (unsigned)n > (unsigned)avr->ramend + 1) {
                reply("error poke");
                continue;
            }
            memcpy(avr->data + addr, data, (size_t)n);
            reply("ok");
        } else if (!strcmp(cmd, "inject") && sscanf(line, "inject %s", arg) == 1) {
            uint8_t data[4096];
            int n = hex_decode(arg, data, sizeof data);
            if (n > 0)
                link_write_host(data, (size_t)n);
            reply("ok");
        } else if (!strcmp(cmd, "feed") && sscanf(line, "feed %s", arg) == 1) {
            uint8_t data[4096];
            int n = hex_decode(arg, data, sizeof data);
            if (n > 0)
                link_queue_rx(data, (size_t)n);
            reply("ok");
        } else if (!strcmp(cmd, "unplug")) {
            link_close_pty();
            reply("ok");
        } else if (!strcmp(cmd, "replug")) {
            if (!link_is_open())
                link_open_pty();
            reply("ok %s", sim_link.pty_name);
        } else if (!strcmp(cmd, "reset")) {
            reset_board(strstr(line, "same-boot") != NULL);
            reply("ok");
        } else if (!strcmp(cmd, "stall") && sscanf(line, "stall %d %d", &i, &on) == 2 &&
                   i >= 1 && i <= N_WHEELS) {
            if (ext_plant) {
                reply("error stall: the external plant models the wheels (not with "
                      "--external-plant)");
                continue;
            }
            wheels[i - 1].stalled = on != 0;
            reply("ok");
        } else if (!strcmp(cmd, "faults") &&
                   sscanf(line, "faults %lf %lf %lf %lf", &sim_link.drop_tx, &sim_link.garble_tx,
                          &sim_link.drop_rx, &sim_link.garble_rx) == 4) {
            reply("ok");
        } else if (!strcmp(cmd, "deaf") && sscanf(line, "deaf %d", &on) == 1) {
            sim_link.deaf = on != 0;
            reply("ok");
        } else if (!strcmp(cmd, "load-reset")) {
            load_worst = load_sum = 0.0;
            load_windows = 0;
            window_profile_close(false);
            win_start_cycle = avr->cycle;
            win_start_sleep = sleep_cycles;
            avr_cycle_timer_register(avr, LOAD_WINDOW_CYCLES, load_timer, NULL);
            reply("ok");
        } else if (!strcmp(cmd, "profile") && sscanf(line, "profile %s", arg) == 1) {
            if (!profile_cycles)
                reply("error profile: start the harness with --profile PATH");
            else if (write_profile(arg) != 0)
                reply("error profile: cannot write %s: %s", arg, strerror(errno));
            else
                reply("ok");
        } else if (!strcmp(cmd, "quit")) {
            reply("ok");
            break;
        } else {
            char answer[160];
            if (any_input_command(line, answer, sizeof answer) != 0)
                reply("%s", answer);
            else
                reply("error unknown command: %s", line);
        }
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
        die("wheel must be %d..%d, got '%s'", first, first + N_WHEELS - 1, s);
    return (int)n - first;
}

static avr_cycle_count_t plant_step_arg(const char *s)
{
    char *end;
    long us = strtol(s, &end, 10);
    if (*s == 0 || *end != 0 || us < 100 || us > 100000 || us % 100 != 0)
        die("--plant-step-us must be a multiple of 100 in 100..100000, got '%s'", s);
    return (avr_cycle_count_t)us * (avr_cycle_count_t)(F_CPU_HZ / 1e6);
}

int main(int argc, char **argv)
{
    const char *elf = NULL;
    bool lockstep = false;
    bool eeprom_default = true;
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
                die("--encoder-ppr must be 1..100000, got '%s'", argv[i]);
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
                die("%s must be a length in metres, got '%s'", argv[i], argv[i + 1]);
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
        die("cannot read firmware %s", elf);
    avr = avr_make_mcu_by_name("atmega2560");
    if (!avr)
        die("simavr has no atmega2560 core");
    avr_init(avr);
    avr->frequency = (uint32_t)F_CPU_HZ;
    avr->log = LOG_WARNING;
    avr->sleep = count_sleep;
    avr_load_firmware(avr, &fw);
    avr->frequency = (uint32_t)F_CPU_HZ; /* the board's crystal, whatever the ELF says */
    avr->vcc = avr->avcc = avr->aref = 5000; /* mV: the Mega's 5 V rail (the ADC needs them) */
    eeprom_size = avr->e2end + 1 <= sizeof eeprom_before_boot ? avr->e2end + 1 : 0;
    load_eeprom();

    uint32_t flags = 0; /* no console echo, no sleeping in status polls: we keep time ourselves */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    if (!link_attach(avr, host_opened_port, rand01))
        die("simavr has no USART0 in this core");

    if (profile_path)
    {
        size_t words = (size_t)avr->flashend / 2 + 1;
        profile_cycles = calloc(words, sizeof *profile_cycles);
        window_cycles = calloc(words, sizeof *window_cycles);
        worst_cycles = calloc(words, sizeof *worst_cycles);
        window_touched = calloc(words, sizeof *window_touched);
    }
    wire_wheels();
    inputs_attach(avr);
    imu_attach(avr, imu_part, harness_body);
    for (int i = 0; i < N_WHEELS; i++) {
        wheels[i].reverse_motor = reverse[i];
        wheels[i].swap_encoder = swap[i];
        wheels[i].stalled = stall[i];
        if (ext_plant && stall[i])
            die("--stall-wheel: the external plant models the wheels (not with --external-plant)");
        if (ext_plant)
            wheels[i].theta = 0.0; /* the model's angle: its counts are floor(angle / edge) */
    }
    snapshot_before_boot();
    start_model_timers();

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
        run_lockstep();
    else
        run_real_time();

    int rc = cpu_alive() ? 0 : 1;
    if (!cpu_alive())
        fprintf(stderr, "omni_base_sim: the CPU stopped (state %d) at %.6f s\n", avr->state,
            cycles_to_s(avr->cycle));
    save_eeprom();
    link_close_pty();
    if (profile_path && write_profile(profile_path) != 0)
        fprintf(stderr, "omni_base_sim: cannot write %s: %s\n", profile_path, strerror(errno));
    return rc;
}
