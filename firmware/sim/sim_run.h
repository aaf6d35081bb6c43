/* Simulated time for omni_base_sim: the chip runs to a cycle, the host's bytes taken every
 * 100 us on the way (both modes, real time and lock-step, move time with it).
 */
#ifndef OMNI_SIM_RUN_H
#define OMNI_SIM_RUN_H

#include <stdbool.h>

#include <sim_avr.h>

void run_attach(avr_t *avr);
/* Running or asleep (not stopped or crashed). */
bool run_cpu_alive(void);
/* Until avr->cycle reaches target, or the CPU stops. */
void run_until(avr_cycle_count_t target);

#endif
