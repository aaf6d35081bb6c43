/* The harness's three motors and quadrature encoders at the firmware's pins (firmware/include/
 * pins.h), for omni_base_sim: duty from Timer4's OCR4A/B/C over ICR4 (when COM4x1 connects the pin
 * and it is an output), direction from PA0..PA2, driver enable from PA3; each motor first order,
 * dw/dt = (30 rad/s * duty * dir - w) / 0.05 s, and its encoder toggles the A/B pins at the exact
 * cycle the angle crosses an edge (a cycle timer per wheel). With the external plant the angles
 * come from the model instead (sim_plant.c) and only the edges are made here.
 */
#ifndef OMNI_SIM_WHEELS_H
#define OMNI_SIM_WHEELS_H

#include <stdbool.h>
#include <stdint.h>

#include <sim_avr.h>
#include <sim_irq.h>

#define F_CPU_HZ 16000000.0
#define N_WHEELS 3

/* Reference motor and encoder (FIRMWARE-DESIGN.md). */
#define MOTOR_MAX_SPEED_RAD_S 30.0
#define MOTOR_TIME_CONSTANT_S 0.05
#define ENCODER_PPR_DEFAULT 300 /* x4 decoding, gear 1: 1200 edges per revolution */

/* The model samples its inputs every 100 us: 5 PWM periods, 1/500 of the motor's time constant. */
#define MODEL_STEP_CYCLES 1600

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
    int64_t pos;              /* edges: floor(theta / edge_rad) as last signalled on the pins */
    double t_next;            /* time of the next scheduled edge, s; < 0: none */
    /* latest sampled inputs */
    double duty;
    int dir;
    int enabled;
    avr_irq_t *irq_a, *irq_b;
} wheel_t;

extern wheel_t wheels[N_WHEELS];
extern double edge_rad; /* one encoder edge, rad (--encoder-ppr) */

/* The wiring of the three wheels; exits with a message if the core lacks a port. */
void wheels_wire(avr_t *avr);
/* Angle and speed t seconds after the segment's start (the motor's closed form). */
double wheel_angle_at(const wheel_t *wh, double t);
double wheel_speed_at(const wheel_t *wh, double t);
/* +1 / -1 when the angle at t has left the current edge cell upwards / downwards, else 0. */
int wheel_cell_exit(const wheel_t *wh, double t);
void wheel_drive_pins(wheel_t *wh, bool force);
void wheel_apply_edge(wheel_t *wh, double t);
void wheel_schedule_next_edge(wheel_t *wh, double from_t, double seg_len);
void wheel_sample_inputs(wheel_t *wh);
void wheel_advance_segment(wheel_t *wh, avr_cycle_count_t now);
void wheel_start_segment(wheel_t *wh);

#endif
