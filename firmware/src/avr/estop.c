/* The wired e-stop and the motor drivers' fault output (docs/firmware.md, "E-stop and driver
 * faults").
 *
 * The e-stop is a normally-closed loop from ESTOP_BIT (pins.h) to GND: the pull-up pulls the pin
 * high when the loop opens (a pressed button, a cut wire, a pulled connector). Its pin-change
 * interrupt cuts the drive there and then: enable low and the three compare registers to zero
 * (Timer4 takes them at its next TOP, within 25 us), before the main loop hears of it. The latch
 * `estop_tripped` tells the main loop (board_estop_input) and keeps motors_apply from enabling
 * the drivers again in between. Closing the loop does nothing here: the board clears ESTOP only
 * when a HELLO arrives with the loop closed. */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal.h"
#include "pins.h"

volatile uint8_t estop_tripped;

#if ESTOP_INPUT
static void cut_drive(void)
{
    MOTOR_PORT &= (uint8_t)~_BV(EN_BIT); /* EN is an output once driven: it goes low now */
    PWM1_OCR = 0; /* interrupts are off in here: the 16-bit writes are safe */
    PWM2_OCR = 0;
    PWM3_OCR = 0;
    estop_tripped = 1;
    GPIOR0 |= EV_ESTOP;
}

ISR(PCINT0_vect)
{
    /* Any change of a masked port-B pin lands here; only an open loop acts. A contact that
     * bounces open and closed again within the ISR's latency still leaves the flag set by the
     * hardware, and the level it reads then decides: a bounce too short to be read is no trip. */
    if (ESTOP_PIN & _BV(ESTOP_BIT))
        cut_drive();
}
#endif

void estop_init(void)
{
#if ESTOP_INPUT
    ESTOP_DDR &= (uint8_t)~_BV(ESTOP_BIT);
    ESTOP_PORT |= _BV(ESTOP_BIT); /* pull-up: an open loop reads high */
    PCMSK0 |= ESTOP_PCINT_MASK;
    PCIFR = _BV(PCIF0);
    PCICR |= _BV(PCIE0);
    if (ESTOP_PIN & _BV(ESTOP_BIT)) /* open at power-up: tripped from the start */
        cut_drive();
#endif
#if DRIVER_FAULT_INPUT
    DRIVER_FAULT_DDR &= (uint8_t)~_BV(DRIVER_FAULT_BIT);
    DRIVER_FAULT_PORT |= _BV(DRIVER_FAULT_BIT); /* unconnected: "no fault" */
#endif
}

bool estop_take_trip(void)
{
    uint8_t sreg = SREG;
    cli();
    bool tripped = estop_tripped != 0;
    estop_tripped = 0;
    GPIOR0 &= (uint8_t)~EV_ESTOP;
    SREG = sreg;
    return tripped;
}

bool estop_loop_open(void)
{
#if ESTOP_INPUT
    return (ESTOP_PIN & _BV(ESTOP_BIT)) != 0;
#else
    return false;
#endif
}

bool driver_fault_active(void)
{
#if DRIVER_FAULT_INPUT
    return !(DRIVER_FAULT_PIN & _BV(DRIVER_FAULT_BIT));
#else
    return false;
#endif
}
