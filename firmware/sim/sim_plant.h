/* The external plant (--external-plant) for omni_base_sim: the coupled twin's channel to the model
 * outside (omni_base/sim/dynamics.py, docs/firmware-sim.md "The channel"). The harness turns the
 * firmware's pins into the model's inputs and the model's wheel angles into encoder edges (the
 * wheels of sim_wheels.h), and the body motion the model may send into the IMU's.
 */
#ifndef OMNI_SIM_PLANT_H
#define OMNI_SIM_PLANT_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <sim_avr.h>

extern bool ext_plant;                     /* --external-plant */
extern avr_cycle_count_t ext_step_cycles;  /* --plant-step-us */
extern uint64_t ext_requests, ext_cuts;    /* steps asked, and those cut short by new inputs */

/* input_command: the harness's input commands (estop, supply, ...) that may come before an
 * answer; stop_requested: set when the model's end closes. */
void ext_attach(avr_t *avr, int (*input_command)(const char *line, char *answer, size_t n),
                volatile sig_atomic_t *stop_requested);
/* Every 100 us (and after a reset, without asking): inputs, maybe a new step, edge timers. */
void ext_model_tick(avr_cycle_count_t now, bool may_request);
/* "imu-body Y0 Y1 W0 W1 VX0 VY0 VX1 VY1": 1 taken, -1 malformed, 0 not this command. */
int ext_body_command(const char *line, char *answer, size_t n);
/* The body's motion the model sent for the current step, if it did. */
bool ext_body_valid(void);
void ext_body_at(double *yaw_rad, double *vx_m_s, double *vy_m_s);

#endif
