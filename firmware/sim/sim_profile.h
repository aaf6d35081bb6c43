/* Where the firmware's CPU time goes, for omni_base_sim: its load in each window of one control
 * tick (4 ms: the awake fraction, worst and mean), and with --profile the awake cycles per
 * instruction address, for the whole run and for the worst window since the last load-reset.
 */
#ifndef OMNI_SIM_PROFILE_H
#define OMNI_SIM_PROFILE_H

#include <stdbool.h>

#include <sim_avr.h>

/* For avr->sleep: simavr's default sleeps the process; the harness keeps time itself and only
 * counts the idle cycles. */
void load_count_sleep(avr_t *avr, avr_cycle_count_t how_long);
/* per_address (--profile): also count the cycles per instruction address. */
void profile_attach(avr_t *avr, bool per_address);
bool profile_on(void);
/* One avr_run with its cycles (an instruction, an interrupt entry; no sleep) counted at its
 * address; with profile_on() and the CPU running. */
void profile_step(void);
/* PATH: the whole run's "address cycles" lines; PATH.worst: the worst window's. 0, or -1 with
 * errno. */
int profile_write(const char *path);

/* After power-up or a reset (the timers are gone) and at load-reset: a window from now. */
void load_window_start(void);
/* load-reset: the figures and the worst window's profile start over. */
void load_reset(void);
avr_cycle_count_t load_slept_cycles(void);
double load_worst(void);
double load_mean(void);

#endif
