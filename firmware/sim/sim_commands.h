/* The harness's commands for omni_base_sim: lines on stdin, each answered by one line on stdout
 * ("ok ...", "state ...", "error ..."). In lock-step they are all there is (time moves only on
 * "run"); in real time only the input commands are read, between slices.
 */
#ifndef OMNI_SIM_COMMANDS_H
#define OMNI_SIM_COMMANDS_H

#include <signal.h>
#include <stddef.h>

#include <sim_avr.h>

/* The input commands of every mode (estop, driver-fault, supply; imu-body, imu-errors): 0 when
 * the line is none of them, 1 done, -1 malformed; `answer` gets the reply. */
int commands_input(const char *line, char *answer, size_t n);
/* Real time with the built-in motors: the input commands typed so far, each answered. Never
 * waits. */
void commands_real_time(void);
/* --lockstep: the commands until "quit", the end of stdin or *stop_requested. */
void commands_lockstep(avr_t *avr, volatile sig_atomic_t *stop_requested);

#endif
