/* The diagnostics global `omni_diag` (layout in hal.h). A unit of its own at the bottom of the AVR
 * layer: the ISRs of clock.c, uart.c and encoders.c count into it and main.c fills the rest, so
 * none of them depends on another through it. */
#include "hal.h"

volatile omni_diag_t omni_diag;
