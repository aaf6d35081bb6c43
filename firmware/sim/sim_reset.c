/* The board's power-up and resets, and the EEPROM kept across them (sim_reset.h). */
#define _GNU_SOURCE
#include "sim_reset.h"

#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <avr_eeprom.h>
#include <avr_extint.h>
#include <avr_uart.h>
#include <sim_cycle_timers.h>

#include "sim_imu.h"
#include "sim_inputs.h"
#include "sim_link.h"
#include "sim_plant.h"
#include "sim_profile.h"
#include "sim_wheels.h"

/* ATmega2560 data-space address (avr-libc iomxx0_1.h). */
enum { R_MCUSR = 0x54 };

static avr_t *avr;

/* EEPROM and SRAM before the current boot (for a reboot that keeps the boot id) */
static uint8_t eeprom_before_boot[4096];
static uint32_t eeprom_size;
static uint8_t *sram_before_boot;

/* --eeprom FILE: the chip's EEPROM kept across runs, so a restart of the harness is a power cycle
 * of the same board (its reset counter goes on) */
static const char *eeprom_path;
static uint8_t eeprom_saved[4096];
static unsigned eeprom_checks;

static avr_cycle_count_t model_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    if (ext_plant) {
        ext_model_tick(when, true);
        return when + MODEL_STEP_CYCLES;
    }
    for (int i = 0; i < N_WHEELS; i++) {
        wheel_advance_segment(&wheels[i], when);
        wheel_start_segment(&wheels[i]);
    }
    return when + MODEL_STEP_CYCLES;
}

/* After power-up or reset: pins at the model's levels, timers (avr_reset drops them) again. */
static void start_model_timers(void)
{
    /* simavr polls a low pin every cycle in level mode (the reset default) and keeps raising the
     * interrupt even after the firmware selected "any edge": the encoders are edge sources */
    for (int n = 0; n < 8; n++)
        avr_extint_set_strict_lvl_trig(avr, (uint8_t)n, 0);
    for (int i = 0; i < N_WHEELS; i++) {
        wheel_t *wh = &wheels[i];
        wheel_advance_segment(wh, avr->cycle);
        wheel_drive_pins(wh, true);
    }
    inputs_reset(); /* the e-stop loop, the drivers' fault output */
    imu_reset();    /* the IMU's registers and its sampling */
    if (ext_plant)
        ext_model_tick(avr->cycle, false); /* no request here: it may precede the pty line */
    else
        for (int i = 0; i < N_WHEELS; i++)
            wheel_start_segment(&wheels[i]);
    /* The external plant's samples (and so its requests) stay on the 100 us grid of simulated
     * time even after a reset at any cycle: every T_US is then a whole microsecond, which the
     * model's integer-nanosecond clock takes exactly (docs/firmware-sim.md). */
    avr_cycle_count_t first = MODEL_STEP_CYCLES;
    if (ext_plant)
        first -= avr->cycle % MODEL_STEP_CYCLES;
    avr_cycle_timer_register(avr, first, model_timer, NULL);
    load_window_start();
}

/* avr_cycle_timer_status() reads 0 for a timer that is due but not yet run: walk the list. */
static bool timer_scheduled(avr_cycle_timer_t timer, void *param)
{
    for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next)
        if (t->timer == timer && t->param == param)
            return true;
    return false;
}

/* The EEPROM into its file when it changed since the last save (tmp + rename: a killed harness
 * leaves the old or the new content, never half of it). */
void reset_save_eeprom(void)
{
    if (!eeprom_path || !eeprom_size)
        return;
    uint8_t now[sizeof eeprom_saved];
    avr_eeprom_desc_t d = {.ee = now, .offset = 0, .size = eeprom_size};
    avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
    if (!memcmp(now, eeprom_saved, eeprom_size))
        return;
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.tmp%d", eeprom_path, (int)getpid());
    FILE *f = fopen(tmp, "wb");
    if (!f || fwrite(now, 1, eeprom_size, f) != eeprom_size || fclose(f) != 0 ||
        rename(tmp, eeprom_path) != 0) {
        fprintf(stderr, "omni_base_sim: cannot write %s: %s\n", eeprom_path, strerror(errno));
        unlink(tmp);
        eeprom_path = NULL; /* say it once */
        return;
    }
    memcpy(eeprom_saved, now, eeprom_size);
}

/* The EEPROM from its file, if there is one of the chip's size; else it stays as the ELF left it
 * (blank: a new board). */
static void load_eeprom(void)
{
    avr_eeprom_desc_t d = {.ee = eeprom_saved, .offset = 0, .size = eeprom_size};
    if (eeprom_size)
        avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
    if (!eeprom_path || !eeprom_size)
        return;
    FILE *f = fopen(eeprom_path, "rb");
    if (!f)
        return;
    uint8_t buf[sizeof eeprom_saved];
    size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    if (n != eeprom_size) {
        fprintf(stderr, "omni_base_sim: %s is %zu bytes, not this chip's %u: ignored\n",
                eeprom_path, n, eeprom_size);
        return;
    }
    memcpy(eeprom_saved, buf, n);
    avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
}

void reset_attach(avr_t *a, const char *path)
{
    avr = a;
    eeprom_path = path;
    eeprom_size = avr->e2end + 1 <= sizeof eeprom_before_boot ? avr->e2end + 1 : 0;
    load_eeprom();
}

static void snapshot_before_boot(void)
{
    avr_eeprom_desc_t d = {.ee = eeprom_before_boot, .offset = 0, .size = eeprom_size};
    if (eeprom_size)
        avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
    if (!sram_before_boot)
        sram_before_boot = malloc((size_t)avr->ramend + 1);
    memcpy(sram_before_boot, avr->data, (size_t)avr->ramend + 1);
}

void reset_power_up(void)
{
    snapshot_before_boot();
    start_model_timers();
}

void reset_board(bool same_boot)
{
    if (same_boot) {
        /* EEPROM and RAM as they were before the current boot: the firmware meets exactly the
         * state it booted from last time and derives the same boot id again (a board whose
         * boot-counter write was lost, with no entropy source) */
        avr_eeprom_desc_t d = {.ee = eeprom_before_boot, .offset = 0, .size = eeprom_size};
        if (eeprom_size)
            avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
        size_t io_end = (size_t)avr->ioend + 1;
        memcpy(avr->data + io_end, sram_before_boot + io_end, (size_t)avr->ramend + 1 - io_end);
    } else {
        snapshot_before_boot();
    }
    avr_reset(avr);
    avr->data[R_MCUSR] |= 0x02; /* EXTRF: what the reset button (or DTR auto-reset) leaves */
    link_drop_rx(); /* avr_reset dropped its timer; bytes arriving in reset are lost */
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    start_model_timers();
}

void reset_host_opened_port(void)
{
    reset_board(false);
}

void reset_service(void)
{
    if (++eeprom_checks % 100 == 0) /* every 10 ms */
        reset_save_eeprom();
    /* a reset from inside (the watchdog) drops every cycle timer: the motors and encoders must
     * not freeze with it */
    if (!timer_scheduled(model_timer, NULL)) {
        link_drop_rx();
        start_model_timers();
    }
}
