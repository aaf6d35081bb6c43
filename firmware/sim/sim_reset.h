/* The simulated board's power-up and resets, for omni_base_sim: what survives them (the EEPROM,
 * kept in a file across runs with --eeprom; for a same-boot reset the EEPROM and SRAM as they were
 * before the current boot) and what starts again (the pins at the model's levels, the model's and
 * the load's timers, which avr_reset drops).
 */
#ifndef OMNI_SIM_RESET_H
#define OMNI_SIM_RESET_H

#include <stdbool.h>

#include <sim_avr.h>

/* eeprom_path: the file the EEPROM is kept in, or NULL. The EEPROM from it, if it holds one of
 * the chip's size; else as the ELF left it (blank: a new board). */
void reset_attach(avr_t *avr, const char *eeprom_path);
/* Power-up: the state the firmware boots from, the model's timers. */
void reset_power_up(void);
/* The reset button (or DTR): same_boot restores EEPROM and RAM as they were before the current
 * boot, so the firmware derives the same boot id again. */
void reset_board(bool same_boot);
/* A host opened the port of a board with the Mega's auto-reset: DTR falls, the board resets. */
void reset_host_opened_port(void);
/* Every 100 us of simulated time: the EEPROM into its file every 10 ms when it changed, and the
 * model's timers again after a reset from inside (the watchdog). */
void reset_service(void);
/* The EEPROM into its file now, when it changed (at exit). */
void reset_save_eeprom(void);

#endif
