/* The motor board's pin map (Arduino Mega 2560). FIRMWARE-DESIGN.md fixes it; the simavr
 * harness (firmware/sim) wires its motor and encoder models to exactly these pins.
 *
 * | function                 | AVR pin                          | Mega pin   |
 * |--------------------------|----------------------------------|------------|
 * | USB serial               | USART0 PE0 RXD0 / PE1 TXD0       | D0 / D1    |
 * | encoder 1 A / B          | PE4 (INT4) / PE5 (INT5)          | D2 / D3    |
 * | encoder 2 A / B          | PD0 (INT0) / PD1 (INT1)          | D21 / D20  |
 * | encoder 3 A / B          | PD2 (INT2) / PD3 (INT3)          | D19 / D18  |
 * | motor 1 / 2 / 3 PWM      | OC4A PH3 / OC4B PH4 / OC4C PH5   | D6 / D7 / D8 |
 * | motor 1 / 2 / 3 DIR      | PA0 / PA1 / PA2 (high = positive) | D22 / D23 / D24 |
 * | driver enable (STBY/EN)  | PA3, high = enabled               | D25        |
 * | status LED               | PB7                               | D13        |
 * | e-stop loop (NC to GND)  | PB4 (PCINT4), high = loop open    | D10        |
 * | driver fault (wired-OR)  | PB5, low = a driver reports fault | D11        |
 * | supply through divider   | ADC0 PF0                          | A0         |
 */
#ifndef OMNI_PINS_H
#define OMNI_PINS_H

#include <avr/io.h>

/* USART0 at 115200 8N1 with U2X0 (UBRR0 = 16: 117.6 kbaud, +2.1 %, what the Arduino core uses). */
#define UART_UBRR 16

/* Encoders: the port input register and the bit of each channel. */
#define ENC1_PIN PINE
#define ENC1_A_BIT PE4
#define ENC1_B_BIT PE5
#define ENC2_PIN PIND
#define ENC2_A_BIT PD0
#define ENC2_B_BIT PD1
#define ENC3_PIN PIND
#define ENC3_A_BIT PD2
#define ENC3_B_BIT PD3

/* PWM: Timer4 mode 10 (phase correct, TOP = ICR4 = 400) at 16 MHz / 1 -> 20 kHz. */
#define PWM_TOP 400u
#define PWM1_OCR OCR4A
#define PWM2_OCR OCR4B
#define PWM3_OCR OCR4C
#define PWM_DDR DDRH
#define PWM1_BIT PH3
#define PWM2_BIT PH4
#define PWM3_BIT PH5

/* Direction and driver enable on port A. EN is an input (external pull-down) from reset until
 * the first velocity command after HELLO. */
#define MOTOR_PORT PORTA
#define MOTOR_DDR DDRA
#define DIR1_BIT PA0
#define DIR2_BIT PA1
#define DIR3_BIT PA2
#define EN_BIT PA3

#define LED_PORT PORTB
#define LED_DDR DDRB
#define LED_BIT PB7

/* Wired e-stop: a normally-closed loop from PB4 to GND, the internal pull-up (and an external
 * 4.7 kOhm to 5 V) pulls the pin high when it opens; pin-change interrupt PCINT4 (PCINT0_vect).
 * The drivers' open-drain fault outputs, wired together, on PB5 (low = fault), pull-up on. */
#define ESTOP_PIN PINB
#define ESTOP_PORT PORTB
#define ESTOP_DDR DDRB
#define ESTOP_BIT PB4
#define ESTOP_PCINT_MASK _BV(PCINT4)
#define DRIVER_FAULT_PIN PINB
#define DRIVER_FAULT_PORT PORTB
#define DRIVER_FAULT_DDR DDRB
#define DRIVER_FAULT_BIT PB5

/* The supply's divider (config.h) on ADC0. */
#define SUPPLY_ADC_CHANNEL 0

/* ADC channel sampled for boot-id noise: A15 (PK7), left floating on the base. */
#define BOOT_NOISE_ADC_CHANNEL 15

#endif
