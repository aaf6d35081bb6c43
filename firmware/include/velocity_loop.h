/* The per-wheel velocity loop: the C mirror of omni_base/velocity_loop.py (the definition), in
 * 32-bit float; test/vectors/velocity_loop.json keeps the two equal within 1e-5. */
#ifndef OMNI_VELOCITY_LOOP_H
#define OMNI_VELOCITY_LOOP_H

#include <stdbool.h>
#include <stdint.h>

#define VL_GAIN_WIRE_SCALE 10000.0f

typedef struct {
    float kff; /* duty per wheel rad/s of target */
    float kp;  /* duty per wheel rad/s of error */
    float ki;  /* duty per wheel rad of integrated error */
} vl_gains_t;

typedef struct {
    float integral; /* duty, kept in [-1, 1] */
} vl_state_t;

/* Gains from their u16 x1e4 wire form (SET_GAINS). */
vl_gains_t vl_gains_from_wire(uint16_t kff_e4, uint16_t kp_e4, uint16_t ki_e4);

void vl_reset(vl_state_t *s);

/* One tick: the duty in [-1, 1]; *saturated is set when the unsaturated output exceeded 1. */
float vl_step(vl_state_t *s, const vl_gains_t *g, float target_rad_s, float measured_rad_s,
              float dt_s, bool *saturated);

#endif
