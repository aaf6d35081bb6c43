/* The board's USART0 bridged to a pseudo-terminal, for omni_base_sim (docs/firmware-sim.md, "Where
 * simavr differs from silicon"):
 *   - host bytes reach the UART one per byte time of the line, only while its receiver is on, as
 *     on a wire; the firmware's bytes go to the pty as it sends them (a host that does not read,
 *     or no host, loses them, as a USB bridge does);
 *   - simavr's byte time corrected to silicon's (start + data + parity + stop bits);
 *   - byte faults (drop, garble) in both directions, from the harness's deterministic generator;
 *   - the pty and its symlink, unplug/replug, and an Arduino Mega's auto-reset when a host opens
 *     the port.
 */
#ifndef OMNI_SIM_LINK_H
#define OMNI_SIM_LINK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <sim_avr.h>

typedef struct {
    const char *path;  /* --link PATH: a symlink to the pty, or NULL */
    bool deaf;         /* the board stops reading its input (the host's queue fills) */
    bool reset_on_open; /* an Arduino Mega's auto-reset: opening the port pulses DTR */
    double drop_tx, garble_tx, drop_rx, garble_rx; /* byte fault probabilities */
    uint64_t tx_bytes, rx_bytes, tx_dropped;
    char pty_name[256];
} sim_link_t;

extern sim_link_t sim_link;

/* USART0's interrupts and register hooks. on_host_open: a host opened the port (with
 * reset_on_open); rand01: uniform in [0, 1), for the byte faults. False: the core has no USART0. */
bool link_attach(avr_t *avr, void (*on_host_open)(void), double (*rand01)(void));
void link_open_pty(void); /* exits with a message if it cannot */
void link_close_pty(void);
bool link_is_open(void);
/* Every 100 us of simulated time: take what the host wrote (and see it open the port). */
void link_read_host(void);
/* Bytes on the line to the host (inject) or from it (feed, as if the host had written them). */
void link_write_host(const uint8_t *data, size_t n);
void link_queue_rx(const uint8_t *data, size_t n);
/* A reset of the chip: the bytes on their way in are lost, the line timer gone. */
void link_drop_rx(void);

#endif
