/* The firmware's CPU load and cycle profile (sim_profile.h). */
#include "sim_profile.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <sim_cycle_timers.h>

/* Load is measured per window of one control tick (250 Hz). */
#define LOAD_WINDOW_CYCLES 64000

static avr_t *avr;

/* accounting */
static avr_cycle_count_t sleep_cycles;
static avr_cycle_count_t win_start_cycle, win_start_sleep;
static double worst_load, load_sum;
static uint64_t load_windows;

/* --profile: cycles spent at each flash word address while awake */
static uint64_t *profile_cycles;
/* the same for the current 4 ms load window and for the worst one so far (PATH.worst) */
static uint64_t *window_cycles, *worst_cycles;
static uint32_t *window_touched; /* word addresses with cycles in the current window */
static uint32_t window_touched_n;

void load_count_sleep(avr_t *a, avr_cycle_count_t how_long)
{
    (void)a;
    /* simavr's default sleeps the process; we throttle ourselves and only count idle cycles */
    sleep_cycles += how_long + 1;
}

void profile_attach(avr_t *a, bool per_address)
{
    avr = a;
    if (per_address) {
        size_t words = (size_t)avr->flashend / 2 + 1;
        profile_cycles = calloc(words, sizeof *profile_cycles);
        window_cycles = calloc(words, sizeof *window_cycles);
        worst_cycles = calloc(words, sizeof *worst_cycles);
        window_touched = calloc(words, sizeof *window_touched);
    }
}

bool profile_on(void)
{
    return profile_cycles != NULL;
}

void profile_step(void)
{
    avr_flashaddr_t pc = avr->pc;
    avr_cycle_count_t before = avr->cycle, slept = sleep_cycles;
    avr_run(avr);
    /* what the instruction (and an interrupt entry) took, minus any sleep */
    avr_cycle_count_t spent = avr->cycle - before - (sleep_cycles - slept);
    if (pc / 2 <= (avr_flashaddr_t)(avr->flashend / 2)) {
        profile_cycles[pc / 2] += spent;
        if (!window_cycles[pc / 2] && spent)
            window_touched[window_touched_n++] = pc / 2;
        window_cycles[pc / 2] += spent;
    }
}

/* End of a load window: its profile becomes the worst window's when it is the worst so far. */
static void window_profile_close(bool worst)
{
    if (!window_cycles)
        return;
    if (worst) {
        memset(worst_cycles, 0, ((size_t)avr->flashend / 2 + 1) * sizeof *worst_cycles);
        for (uint32_t i = 0; i < window_touched_n; i++)
            worst_cycles[window_touched[i]] = window_cycles[window_touched[i]];
    }
    for (uint32_t i = 0; i < window_touched_n; i++)
        window_cycles[window_touched[i]] = 0;
    window_touched_n = 0;
}

static int write_profile_of(const char *path, const uint64_t *cycles)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return -1;
    /* byte address of the instruction, cycles spent there while awake */
    for (uint32_t w = 0; w <= (uint32_t)(avr->flashend / 2); w++)
        if (cycles[w])
            fprintf(f, "%06x %llu\n", w * 2, (unsigned long long)cycles[w]);
    return fclose(f);
}

/* PATH: the whole run's; PATH.worst: the worst 4 ms load window's (since the last load-reset) */
int profile_write(const char *path)
{
    char worst_path[4096];
    snprintf(worst_path, sizeof worst_path, "%s.worst", path);
    if (write_profile_of(path, profile_cycles) != 0)
        return -1;
    return write_profile_of(worst_path, worst_cycles);
}

static avr_cycle_count_t load_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    avr_cycle_count_t total = when - win_start_cycle;
    avr_cycle_count_t slept = sleep_cycles - win_start_sleep;
    if (total > 0) {
        double load = 1.0 - (double)slept / (double)total;
        if (load < 0.0)
            load = 0.0;
        bool worst = load > worst_load;
        if (worst)
            worst_load = load;
        window_profile_close(worst);
        load_sum += load;
        load_windows++;
    }
    win_start_cycle = when;
    win_start_sleep = sleep_cycles;
    return when + LOAD_WINDOW_CYCLES;
}

void load_window_start(void)
{
    win_start_cycle = avr->cycle;
    win_start_sleep = sleep_cycles;
    avr_cycle_timer_register(avr, LOAD_WINDOW_CYCLES, load_timer, NULL);
}

void load_reset(void)
{
    worst_load = load_sum = 0.0;
    load_windows = 0;
    window_profile_close(false);
    load_window_start();
}

avr_cycle_count_t load_slept_cycles(void)
{
    return sleep_cycles;
}

double load_worst(void)
{
    return worst_load;
}

double load_mean(void)
{
    return load_windows ? load_sum / load_windows : 0.0;
}
