/* The board's inputs besides the encoders and the UART, modelled at their pins and registers for
 * omni_base_sim (docs/firmware-sim.md, "E-stop, driver fault and supply"):
 *   - the wired e-stop loop on PB4 (closed: the pin at GND; open: the pull-up's high), with the
 *     time from the opening edge to the drive going off measured to the microsecond;
 *   - the drivers' wired-OR fault output on PB5 (low = fault);
 *   - the supply voltage through its divider into ADC0 (PF0), converted by simavr's ADC at the
 *     silicon's transfer function (the harness corrects simavr's, see sim_inputs.c).
 */
#ifndef OMNI_SIM_INPUTS_H
#define OMNI_SIM_INPUTS_H

#include <stdbool.h>
#include <stddef.h>

#include <sim_avr.h>

/* The divider of docs/firmware.md: supply -> R1 -> ADC0 -> R2 -> GND. */
#define SUPPLY_DIVIDER_R1_OHM 68000.0
#define SUPPLY_DIVIDER_R2_OHM 10000.0
#define SUPPLY_DEFAULT_V 12.0

void inputs_attach(avr_t *avr);
/* After power-up or a reset: the pins at the modelled levels again. */
void inputs_reset(void);
/* A command line (estop open|closed, driver-fault 0|1, supply VOLTS). Returns 0 when it is not
 * one of these, 1 when done, -1 when malformed; `answer` gets the reply text either way. */
int inputs_command(const char *line, char *answer, size_t n);
/* " estop_open=... driver_fault=... estop_cut_us=... supply_v=... adc_conversions=..." */
int inputs_state(char *buf, size_t n);

#endif
