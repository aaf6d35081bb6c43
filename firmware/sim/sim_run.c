/* The chip runs to a cycle (sim_run.h). */
#include "sim_run.h"

#include "sim_link.h"
#include "sim_profile.h"
#include "sim_reset.h"

/* Host bytes are taken from the pty every 100 us of simulated time. */
#define SERVICE_CYCLES 1600

static avr_t *avr;

void run_attach(avr_t *a)
{
    avr = a;
}

bool run_cpu_alive(void)
{
    return avr->state == cpu_Running || avr->state == cpu_Sleeping;
}

void run_until(avr_cycle_count_t target)
{
    static avr_cycle_count_t next_service;
    bool profiling = profile_on();
    while (avr->cycle < target && run_cpu_alive()) {
        if (avr->cycle >= next_service) {
            link_read_host();
            next_service = avr->cycle + SERVICE_CYCLES;
            reset_service();
        }
        if (profiling && avr->state == cpu_Running)
            profile_step();
        else
            avr_run(avr);
    }
}
