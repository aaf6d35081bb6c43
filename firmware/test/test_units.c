/* Quadrature table, velocity loop (against test/vectors/velocity_loop.json) and boot id. */
#include <string.h>

#include "boot_id.h"
#include "check.h"
#include "quadrature.h"
#include "velocity_loop.h"
#include "vectors.h"

/* Forward (counting up) order of AB = (A << 1) | B when A leads B. */
static const uint8_t forward[4] = {0u, 2u, 3u, 1u};

static unsigned position(uint8_t ab)
{
    for (unsigned i = 0; i < 4; i++)
        if (forward[i] == ab)
            return i;
    return 99;
}

void test_quadrature_all_transitions(void)
{
    for (uint8_t old_ab = 0; old_ab < 4; old_ab++) {
        for (uint8_t new_ab = 0; new_ab < 4; new_ab++) {
            unsigned po = position(old_ab), pn = position(new_ab);
            int expected;
            if (po == pn)
                expected = 0;
            else if (pn == (po + 1u) % 4u)
                expected = +1;
            else if (po == (pn + 1u) % 4u)
                expected = -1;
            else
                expected = QUAD_ERROR; /* both channels changed */
            uint8_t state = old_ab;
            int8_t d = quad_step(&state, new_ab);
            CHECK_EQ(d, expected);
            CHECK_EQ(state, new_ab);
            CHECK_EQ(quad_table[(old_ab << 2) | new_ab], expected);
        }
    }
    /* Exactly 4 transitions each way and 4 errors. */
    int up = 0, down = 0, err = 0;
    for (unsigned i = 0; i < 16; i++) {
        up += quad_table[i] == 1;
        down += quad_table[i] == -1;
        err += quad_table[i] == QUAD_ERROR;
    }
    CHECK_EQ(up, 4);
    CHECK_EQ(down, 4);
    CHECK_EQ(err, 4);
}

void test_quadrature_cycles(void)
{
    /* 300 pulses of A leading B = 1200 counts up; the reverse brings the count back to 0. */
    uint8_t state = 0;
    long count = 0;
    for (unsigned i = 1; i <= 1200; i++)
        count += quad_step(&state, forward[i % 4u]);
    CHECK_EQ(count, 1200);
    for (unsigned i = 1199; i != (unsigned)-1; i--)
        count += quad_step(&state, forward[i % 4u]);
    CHECK_EQ(count, 0);
}

void test_velocity_loop_vectors(void)
{
    unsigned steps = 0;
    for (unsigned c = 0; c < VEC_VL_N_CASES; c++) {
        const vec_vl_case_t *vc = &vec_vl_cases[c];
        check_context = vc->name;
        vl_gains_t g = vl_gains_from_wire(vc->gains_e4[0], vc->gains_e4[1], vc->gains_e4[2]);
        vl_state_t s;
        vl_reset(&s);
        for (unsigned k = 0; k < vc->n_steps; k++) {
            const vec_vl_step_t *st = &vc->steps[k];
            if (st->has_gains)
                g = vl_gains_from_wire(st->gains_e4[0], st->gains_e4[1], st->gains_e4[2]);
            bool saturated = false;
            float duty = vl_step(&s, &g, (float)st->target_rad_s, (float)st->measured_rad_s,
                                 (float)VEC_VL_DT_S, &saturated);
            CHECK_NEAR(duty, st->duty, VEC_VL_TOLERANCE);
            CHECK_NEAR(s.integral, st->integral, VEC_VL_TOLERANCE);
            CHECK_EQ(saturated, st->saturated);
            steps++;
        }
    }
    CHECK(steps > 1000);
}

/* vl_step as written with float comparisons (before they were done on the bits). */
static float ref_clampf(float v, float limit)
{
    return v > limit ? limit : (v < -limit ? -limit : v);
}

static float ref_vl_step(vl_state_t *s, const vl_gains_t *g, float target_rad_s,
                         float measured_rad_s, float dt_s, bool *saturated)
{
    if (target_rad_s == 0.0f) {
        s->integral = 0.0f;
        *saturated = false;
        return 0.0f;
    }
    float error = target_rad_s - measured_rad_s;
    float integral_step = g->ki * error * dt_s;
    float u = g->kff * target_rad_s + g->kp * error + s->integral + integral_step;
    if (u <= 1.0f && u >= -1.0f) {
        s->integral = ref_clampf(s->integral + integral_step, 1.0f);
        *saturated = false;
        return u;
    }
    s->integral = ref_clampf(s->integral, 1.0f);
    *saturated = true;
    return ref_clampf(u, 1.0f);
}

static float float_of_bits(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

void test_velocity_loop_bit_compares_exact(void)
{
    /* The bit-level comparisons give the float comparisons' results exactly: bit-equal duty and
     * integral over random states and inputs, with the edge values (0, -0, +-1 and their
     * neighbours, inf, NaN) mixed in. */
    static const uint32_t edges[] = {0x00000000u, 0x80000000u, 0x3F800000u, 0xBF800000u,
                                     0x3F7FFFFFu, 0x3F800001u, 0xBF7FFFFFu, 0xBF800001u,
                                     0x7F800000u, 0xFF800000u, 0x7FC00000u, 0x00000001u};
    uint32_t x = 2463534242u;
    unsigned mismatches = 0;
    for (unsigned k = 0; k < 200000u; k++) {
        float v[4];
        for (unsigned j = 0; j < 4; j++) {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            if ((x & 7u) == 0)
                v[j] = float_of_bits(edges[(x >> 3) % (sizeof edges / sizeof edges[0])]);
            else
                v[j] = (float)((int32_t)(x >> 8) - 0x800000) / (float)(1u << (x & 31u) % 24u);
        }
        vl_gains_t g = {0.0333f, 0.02f, 0.5f};
        if (k & 1u)
            g.kp = 40.0f; /* drives u past the limits often */
        vl_state_t a = {v[2]}, b = {v[2]};
        bool sat_a = false, sat_b = false;
        float da = vl_step(&a, &g, v[0], v[1], 0.004f, &sat_a);
        float db = ref_vl_step(&b, &g, v[0], v[1], 0.004f, &sat_b);
        if (memcmp(&da, &db, sizeof da) != 0 || memcmp(&a, &b, sizeof a) != 0 || sat_a != sat_b)
            mismatches++;
    }
    CHECK_EQ(mismatches, 0);
}

void test_velocity_loop_gains_from_wire(void)
{
    vl_gains_t g = vl_gains_from_wire(333, 200, 5000);
    /* float32: within one part in 1e7 */
    CHECK_NEAR(g.kff, 0.0333, 1e-8);
    CHECK_NEAR(g.kp, 0.02, 1e-8);
    CHECK_NEAR(g.ki, 0.5, 1e-8);
    g = vl_gains_from_wire(65535, 0, 1);
    CHECK_NEAR(g.kff, 6.5535, 1e-6);
    CHECK_NEAR(g.kp, 0.0, 0.0);
    CHECK_NEAR(g.ki, 1e-4, 1e-10);
}

void test_boot_id(void)
{
    /* Same entropy every boot (a board without any): the reset counter alone must do. */
    uint32_t previous = 0;
    unsigned distinct_from_previous = 0;
    for (uint32_t counter = 1; counter <= 5000; counter++) {
        uint32_t id = boot_id_derive(counter, 0x0u, previous);
        CHECK(id != 0u);
        distinct_from_previous += id != previous;
        previous = id;
    }
    CHECK_EQ(distinct_from_previous, 5000);
    /* Forced collisions are resolved. */
    uint32_t id = boot_id_derive(7, 99, 0);
    CHECK(boot_id_derive(7, 99, id) != id);
    CHECK(boot_id_derive(7, 99, id) != 0u);
    /* Entropy changes the id. */
    CHECK(boot_id_derive(7, 1, 0) != boot_id_derive(7, 2, 0));
    CHECK(boot_id_mix(0, 0) != boot_id_mix(0, 1));
}
