/* What the harness's parts share (omni_base_sim.c defines them). */
#ifndef OMNI_SIM_HARNESS_H
#define OMNI_SIM_HARNESS_H

#include <sim_avr.h>

/* "omni_base_sim: MESSAGE" on stderr, the --link symlink removed, exit 2. */
void harness_die(const char *fmt, ...) __attribute__((noreturn, format(printf, 1, 2)));

static inline double cycles_to_s(avr_cycle_count_t c)
{
    return (double)c / 16000000.0;
}

#endif
