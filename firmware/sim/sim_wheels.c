/* The motors and encoders at the firmware's pins (sim_wheels.h). */
#include "sim_wheels.h"

#include <math.h>

#include <avr_ioport.h>
#include <sim_cycle_timers.h>
#include <sim_io.h>

#include "sim_harness.h"

/* ATmega2560 data-space addresses (avr-libc iomxx0_1.h). */
enum {
    R_DDRA = 0x21, R_PORTA = 0x22,
    R_TCCR4A = 0xA0, R_TCCR4B = 0xA1, R_ICR4L = 0xA6, R_OCR4AL = 0xA8,
    R_DDRH = 0x101,
};

wheel_t wheels[N_WHEELS];
double edge_rad = 2.0 * M_PI / (4.0 * ENCODER_PPR_DEFAULT);

static avr_t *avr;

double wheel_angle_at(const wheel_t *wh, double t)
{
    /* closed form of the first-order motor over a segment with constant input */
    double dw = wh->w - wh->w_inf;
    double tau = MOTOR_TIME_CONSTANT_S;
    return wh->theta + wh->w_inf * t + dw * tau * (1.0 - exp(-t / tau));
}

double wheel_speed_at(const wheel_t *wh, double t)
{
    return wh->w_inf + (wh->w - wh->w_inf) * exp(-t / MOTOR_TIME_CONSTANT_S);
}

/* Is the angle at t (from seg start) outside the current edge cell [pos, pos+1) * edge_rad? */
int wheel_cell_exit(const wheel_t *wh, double t)
{
    double a = wheel_angle_at(wh, t);
    if (a >= (double)(wh->pos + 1) * edge_rad)
        return 1;
    if (a < (double)wh->pos * edge_rad)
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
        if (!wheel_cell_exit(wh, hi))
            continue;
        for (int it = 0; it < 40 && hi - lo > 1e-10; it++) {
            double mid = 0.5 * (lo + hi);
            if (wheel_cell_exit(wh, mid))
                hi = mid;
            else
                lo = mid;
        }
        return hi;
    }
    return -1.0;
}

/* The encoder's A and B levels at its edge count: pos & 3 = 0,1,2,3 -> (A,B) = 00,10,11,01
 * (counting up = A leads B), swapped for an encoder wired the wrong way round. */
static void quadrature_levels(const wheel_t *wh, int *a, int *b)
{
    int st = (int)(wh->pos & 3);
    *a = (st == 1 || st == 2);
    *b = (st >= 2);
    if (wh->swap_encoder) {
        int t = *a;
        *a = *b;
        *b = t;
    }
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
        int a, b;
        quadrature_levels(o, &a, &b);
        mask |= (1 << o->pin_a) | (1 << o->pin_b);
        value |= (a << o->pin_a) | (b << o->pin_b);
    }
    avr_ioport_external_t ext = {.name = wh->enc_port, .mask = mask, .value = value};
    avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(wh->enc_port), &ext);
}

void wheel_drive_pins(wheel_t *wh, bool force)
{
    int a, b;
    quadrature_levels(wh, &a, &b);
    update_ext_pull(wh);
    if (force || wh->irq_a->value != (uint32_t)a)
        avr_raise_irq(wh->irq_a, a);
    if (force || wh->irq_b->value != (uint32_t)b)
        avr_raise_irq(wh->irq_b, b);
}

static avr_cycle_count_t edge_timer(avr_t *a, avr_cycle_count_t when, void *param);

void wheel_schedule_next_edge(wheel_t *wh, double from_t, double seg_len)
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

void wheel_apply_edge(wheel_t *wh, double t)
{
    wh->pos += wheel_cell_exit(wh, t);
    wheel_drive_pins(wh, false);
}

static avr_cycle_count_t edge_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)when;
    wheel_t *wh = param;
    if (wh->t_next < 0.0)
        return 0;
    double t = wh->t_next;
    wheel_apply_edge(wh, t);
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

void wheel_sample_inputs(wheel_t *wh)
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

void wheel_advance_segment(wheel_t *wh, avr_cycle_count_t now)
{
    double t = cycles_to_s(now - wh->seg_start);
    wh->theta = wheel_angle_at(wh, t);
    wh->w = wheel_speed_at(wh, t);
    wh->seg_start = now;
}

void wheel_start_segment(wheel_t *wh)
{
    wheel_sample_inputs(wh);
    double sign = wh->reverse_motor ? -1.0 : 1.0;
    wh->w_inf = wh->enabled ? MOTOR_MAX_SPEED_RAD_S * wh->duty * wh->dir * sign : 0.0;
    if (wh->stalled) {
        wh->w = 0.0;
        wh->w_inf = 0.0;
    }
    /* an edge due at (or numerically just before) the boundary is signalled now */
    int guard = 0;
    while (wheel_cell_exit(wh, 0.0) && guard++ < 4)
        wheel_apply_edge(wh, 0.0);
    wheel_schedule_next_edge(wh, 0.0, MODEL_STEP_CYCLES / F_CPU_HZ);
}

void wheels_wire(avr_t *a)
{
    avr = a;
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
        wh->theta = 0.5 * edge_rad; /* mid-cell: not sitting on an edge at power-up */
        wh->pos = 0;
        wh->t_next = -1.0;
        wh->irq_a = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(wh->enc_port), wh->pin_a);
        wh->irq_b = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(wh->enc_port), wh->pin_b);
        if (!wh->irq_a || !wh->irq_b)
            harness_die("no IO port %c in this core", wh->enc_port);
    }
}
