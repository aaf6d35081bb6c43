/* The 250 Hz control tick (board_control_tick, include/board.h): the wheel speeds from the counters
 * over the speed window, the three velocity loops, and the PWM_SATURATED and STALL faults. The
 * protocol around it (targets, watchdog, faults that stop) is board.c. */
#include "board.h"

#include <math.h>

#define TWO_PI_F 6.28318530717958647692f

static int32_t counter_delta(uint32_t now, uint32_t before)
{
    uint32_t d = now - before;
#if COUNTER_BITS == 16
    d &= 0xFFFFu;
    return (d & 0x8000u) ? (int32_t)d - 0x10000 : (int32_t)d;
#else
    return (d & 0x80000000u) ? -(int32_t)(~d) - 1 : (int32_t)d;
#endif
}

void board_control_tick(board_t *b, const uint32_t counts[3], board_drive_t *out)
{
    /* One constant, folded at compile time: a float division costs the AVR ~30 us. */
    const float counts_to_rad_s =
        TWO_PI_F / (COUNTS_PER_WHEEL_REV * (float)SPEED_WINDOW_TICKS * CONTROL_DT_S);
    uint8_t slot = b->history_index;
    bool any_saturated = false;
    bool any_stalled = false;
    b->diag.control_ticks++;
    for (uint8_t i = 0; i < 3; i++) {
        /* The slot holds the counts of SPEED_WINDOW_TICKS ticks ago (once the window is full). */
        int32_t delta = 0;
        if (b->history_fill >= SPEED_WINDOW_TICKS) {
            delta = counter_delta(counts[i], b->count_history[slot][i]);
            b->measured_rad_s[i] = (float)delta * counts_to_rad_s;
        } else {
            b->measured_rad_s[i] = 0.0f;
        }
        b->count_history[slot][i] = counts[i];

        int32_t target = b->target_mrad_s[i];
        int32_t abs_target = target < 0 ? -target : target;
        if (target != b->tick_target_mrad_s[i]) {
            /* What the tick needs of a target, computed when it changes rather than every
             * tick: its rad/s (the same expression, so the same value) and the stall threshold,
             * 10 % of it, in counts per speed window (an integer compare each tick; for an
             * integer count, below x is below ceil(x)). */
            b->tick_target_mrad_s[i] = target;
            b->tick_target_rad_s[i] = (float)target * 0.001f;
            b->stall_below_counts[i] =
                (int32_t)ceilf(0.1f * (float)abs_target / (1000.0f * counts_to_rad_s));
        }
        float duty = 0.0f;
        bool saturated = false;
        if (b->motors_enabled) {
            duty = vl_step(&b->loop[i], &b->gains, b->tick_target_rad_s[i], b->measured_rad_s[i],
                           CONTROL_DT_S, &saturated);
        } else {
            vl_reset(&b->loop[i]);
        }
        b->saturated[i] = saturated;
        out->duty[i] = duty;
        any_saturated = any_saturated || saturated;

        bool stall_candidate = b->motors_enabled && abs_target > STALL_MIN_TARGET_MRAD_S;
        if (stall_candidate) /* |measured| < 10 % of |target| */
            stall_candidate = (delta < 0 ? -delta : delta) < b->stall_below_counts[i];
        if (stall_candidate) {
            if (b->stall_ticks[i] < STALL_TICKS)
                b->stall_ticks[i]++;
        } else {
            b->stall_ticks[i] = 0;
        }
        any_stalled = any_stalled || b->stall_ticks[i] >= STALL_TICKS;
    }
    b->history_index = (uint8_t)((slot + 1u) % SPEED_WINDOW_TICKS);
    if (b->history_fill < SPEED_WINDOW_TICKS)
        b->history_fill++;

    /* PWM_SATURATED with the same 0.1 s on both edges, so a wheel at the edge does not flood
     * the link with fault-change STATUS frames. */
    if (any_saturated) {
        b->unsaturated_ticks = 0;
        if (b->saturated_ticks < SATURATION_FAULT_TICKS)
            b->saturated_ticks++;
        if (b->saturated_ticks >= SATURATION_FAULT_TICKS)
            board_set_fault(b, FAULT_PWM_SATURATED, true);
    } else {
        b->saturated_ticks = 0;
        if (b->unsaturated_ticks < SATURATION_FAULT_TICKS)
            b->unsaturated_ticks++;
        if (b->unsaturated_ticks >= SATURATION_FAULT_TICKS)
            board_set_fault(b, FAULT_PWM_SATURATED, false);
    }
    board_set_fault(b, FAULT_STALL, any_stalled);
    /* Stopped motors coast (docs/serial-protocol.md §6.5): with all targets zero the driver is
     * disabled, so a driver that brakes at PWM 0 (TB6612) does not brake the base. */
    out->enable = b->motors_enabled && b->any_target && !(b->faults & FAULTS_STOPPING);
    out->duty_scale = b->duty_scale;
}
