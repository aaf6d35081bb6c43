/* The external plant's channel (sim_plant.h). */
#include "sim_plant.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sim_harness.h"
#include "sim_wheels.h"

bool ext_plant;
static avr_t *avr;
static int (*input_command)(const char *line, char *answer, size_t n);
static volatile sig_atomic_t *stop_requested;

/* With the external plant the model may send the body's own motion over its step (the line
 * "imu-body Y0 Y1 W0 W1 VX0 VY0 VX1 VY1" before its answer: yaw and yaw rate, body-frame
 * velocity at both ends), slip included: the IMU then follows that (yaw as the cubic through
 * both ends, the velocity a straight line). */
static bool ext_have_body;
static double ext_body[8], ext_body_next[8];
static bool ext_body_pending;

void ext_attach(avr_t *a, int (*command)(const char *line, char *answer, size_t n),
                volatile sig_atomic_t *stop)
{
    avr = a;
    input_command = command;
    stop_requested = stop;
}

int ext_body_command(const char *line, char *answer, size_t n)
{
    double v[8];
    if (strncmp(line, "imu-body", 8))
        return 0;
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
avr_cycle_count_t ext_step_cycles = 64000; /* --plant-step-us, default 4 ms */
static avr_cycle_count_t ext_start, ext_end;      /* the current step */
static bool ext_have_step;
static double ext_a0[N_WHEELS], ext_a1[N_WHEELS]; /* wheel angles at its start and end */
static double ext_v0[N_WHEELS], ext_v1[N_WHEELS]; /* and speeds (= the chord without them) */
static double ext_u[N_WHEELS];                    /* the inputs it was computed with */
static int ext_en;
uint64_t ext_requests, ext_cuts;

static void ext_inputs(double u[N_WHEELS], int *en)
{
    *en = 0;
    for (int i = 0; i < N_WHEELS; i++) {
        wheel_t *wh = &wheels[i];
        wheel_sample_inputs(wh);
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
    if (*stop_requested) {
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
            *stop_requested = 1;
            ext_hold(now);
            return;
        }
        /* Input commands (estop, driver-fault, supply) may come before the answer: the twin's
         * battery voltage, or what its user typed. Done at once, without a reply line. */
        char ignored[160];
        if (input_command(line, ignored, sizeof ignored) == 0)
            break;
    }
    int n = sscanf(line, "angles %lf %lf %lf %lf %lf %lf %lf %lf %lf %lf %lf %lf", &a[0], &a[1],
                   &a[2], &a[3], &a[4], &a[5], &a[6], &a[7], &a[8], &a[9], &a[10], &a[11]);
    if (n != 2 * N_WHEELS && n != 4 * N_WHEELS)
        harness_die("external plant: expected \"angles A1 A2 A3 B1 B2 B3 [V1 V2 V3 W1 W2 W3]\", got: %s",
            line);
    for (int k = 0; k < n; k++)
        if (!isfinite(a[k]))
            harness_die("external plant: value %d is not finite: %s", k, line);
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

bool ext_body_valid(void)
{
    return ext_plant && ext_have_step && ext_have_body;
}

void ext_body_at(double *yaw_rad, double *vx_m_s, double *vy_m_s)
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

void ext_model_tick(avr_cycle_count_t now, bool may_request)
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
        /* a straight line to the curve 100 us on: wheel_angle_at()/next_exit() with w = w_inf */
        wh->w = wh->w_inf = ext_have_step && now < ext_end
                                ? (ext_angle(i, now + MODEL_STEP_CYCLES) - wh->theta) / seg_s
                                : 0.0;
        int guard = 0;
        while (wheel_cell_exit(wh, 0.0) && guard++ < 4)
            wheel_apply_edge(wh, 0.0);
        wheel_schedule_next_edge(wh, 0.0, MODEL_STEP_CYCLES / F_CPU_HZ);
    }
}

