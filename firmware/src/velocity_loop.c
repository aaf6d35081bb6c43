#include "velocity_loop.h"

static float clampf(float v, float limit)
{
    return v > limit ? limit : (v < -limit ? -limit : v);
}

vl_gains_t vl_gains_from_wire(uint16_t kff_e4, uint16_t kp_e4, uint16_t ki_e4)
{
    vl_gains_t g = {(float)kff_e4 / VL_GAIN_WIRE_SCALE, (float)kp_e4 / VL_GAIN_WIRE_SCALE,
                    (float)ki_e4 / VL_GAIN_WIRE_SCALE};
    return g;
}

void vl_reset(vl_state_t *s)
{
    s->integral = 0.0f;
}

float vl_step(vl_state_t *s, const vl_gains_t *g, float target_rad_s, float measured_rad_s,
              float dt_s, bool *saturated)
{
    if (target_rad_s == 0.0f) { /* a zero command is no output, always */
        s->integral = 0.0f;
        *saturated = false;
        return 0.0f;
    }
    float error = target_rad_s - measured_rad_s;
    float integral_step = g->ki * error * dt_s;
    /* Same operation order as the Python definition. */
    float u = g->kff * target_rad_s + g->kp * error + s->integral + integral_step;
    if (u <= 1.0f && u >= -1.0f) {
        s->integral = clampf(s->integral + integral_step, 1.0f);
        *saturated = false;
        return u;
    }
    /* Conditional integration: the integral is frozen while the output is at its limit. */
    s->integral = clampf(s->integral, 1.0f);
    *saturated = true;
    return clampf(u, 1.0f);
}
