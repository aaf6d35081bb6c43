#include "velocity_loop.h"

#include <string.h>

/* The loop's comparisons on the float's bits: the AVR has no FPU, and a soft-float compare costs
 * ~50 cycles where an integer one on the magnitude bits costs a few. Each gives exactly the
 * result of the float comparison it replaces, NaN and -0 included. */
#define ABS_MASK 0x7FFFFFFFuL
#define SIGN_BIT 0x80000000uL
#define ONE_BITS 0x3F800000uL /* 1.0f */
#define INF_BITS 0x7F800000uL /* above: NaN */

static uint32_t bits_of(float v)
{
    uint32_t u;
    memcpy(&u, &v, sizeof u);
    return u;
}

/* v == 0.0f (either sign). */
static bool is_zero(float v)
{
    return (bits_of(v) & ABS_MASK) == 0;
}

/* v <= 1.0f && v >= -1.0f (false for NaN). */
static bool within_one(float v)
{
    return (bits_of(v) & ABS_MASK) <= ONE_BITS;
}

/* v > 1 ? 1 : (v < -1 ? -1 : v), a NaN passed through. */
static float clamp_one(float v)
{
    uint32_t u = bits_of(v);
    uint32_t a = u & ABS_MASK;
    if (a > ONE_BITS && a <= INF_BITS)
        return (u & SIGN_BIT) ? -1.0f : 1.0f;
    return v;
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
    if (is_zero(target_rad_s)) { /* a zero command is no output, always */
        s->integral = 0.0f;
        *saturated = false;
        return 0.0f;
    }
    float error = target_rad_s - measured_rad_s;
    float integral_step = g->ki * error * dt_s;
    /* Same operation order as the Python definition. */
    float u = g->kff * target_rad_s + g->kp * error + s->integral + integral_step;
    if (within_one(u)) {
        s->integral = clamp_one(s->integral + integral_step);
        *saturated = false;
        return u;
    }
    /* Conditional integration: the integral is frozen while the output is at its limit. */
    s->integral = clamp_one(s->integral);
    *saturated = true;
    return clamp_one(u);
}
