/* Motor drivers: Timer4 phase-correct PWM (20 kHz) on OC4A/B/C, DIR on PA0-2, enable on PA3. */
#include <avr/io.h>
#include <stdbool.h>

#include "hal.h"
#include "pins.h"

void motors_init(void)
{
    PWM1_OCR = 0;
    PWM2_OCR = 0;
    PWM3_OCR = 0;
    ICR4 = PWM_TOP;
    /* Mode 10: WGM43 + WGM41, TOP = ICR4; non-inverting on all three, prescaler 1. */
    TCCR4A = _BV(COM4A1) | _BV(COM4B1) | _BV(COM4C1) | _BV(WGM41);
    TCCR4B = _BV(WGM43) | _BV(CS40);
    PWM_DDR |= _BV(PWM1_BIT) | _BV(PWM2_BIT) | _BV(PWM3_BIT);
    /* DIR outputs low; EN stays an input without pull-up (the external pull-down holds the
     * drivers off) until the first velocity command after HELLO. */
    MOTOR_PORT &= (uint8_t) ~(_BV(DIR1_BIT) | _BV(DIR2_BIT) | _BV(DIR3_BIT) | _BV(EN_BIT));
    MOTOR_DDR |= _BV(DIR1_BIT) | _BV(DIR2_BIT) | _BV(DIR3_BIT);
    MOTOR_DDR &= (uint8_t)~_BV(EN_BIT);
}

/* |duty| x ocr_per_duty (PWM_TOP x the supply compensation), rounded, at most PWM_TOP. */
static uint16_t duty_to_ocr(float duty, float ocr_per_duty)
{
    if (duty < 0.0f)
        duty = -duty;
    float ocr = duty * ocr_per_duty;
    if (ocr >= (float)PWM_TOP)
        return PWM_TOP;
    return (uint16_t)(ocr + 0.5f);
}

void motors_apply(const board_drive_t *drive)
{
    static const uint8_t dir_bits[3] = {_BV(DIR1_BIT), _BV(DIR2_BIT), _BV(DIR3_BIT)};
    uint16_t ocr[3];
    uint8_t dir = 0;
    /* The supply compensation folded into the duty-to-OCR factor, again only when it changes. */
    static float scale = 1.0f, ocr_per_duty = (float)PWM_TOP;
    if (drive->duty_scale != scale) {
        scale = drive->duty_scale;
        ocr_per_duty = (float)PWM_TOP * scale;
    }
    for (uint8_t i = 0; i < 3; i++) {
        float duty = drive->enable ? drive->duty[i] : 0.0f;
        ocr[i] = duty_to_ocr(duty, ocr_per_duty);
        bool positive = duty >= 0.0f;
        if (MOTOR_INVERT_MASK & (1u << i))
            positive = !positive;
        if (positive)
            dir |= dir_bits[i];
    }
    /* 16-bit OCR writes go through the shared TEMP register, and PORTA is written back whole:
     * keep ISRs out. With the e-stop latch set (its ISR cut the drive after this tick was
     * computed, before the main loop took the trip) nothing is switched back on. */
    uint8_t sreg = SREG;
    __asm__ __volatile__("cli" ::: "memory");
    bool enable = drive->enable && !estop_tripped;
    if (!enable)
        ocr[0] = ocr[1] = ocr[2] = 0;
    PWM1_OCR = ocr[0];
    PWM2_OCR = ocr[1];
    PWM3_OCR = ocr[2];
    uint8_t port = MOTOR_PORT & (uint8_t) ~(_BV(DIR1_BIT) | _BV(DIR2_BIT) | _BV(DIR3_BIT));
    MOTOR_PORT = port | dir;
    if (enable) {
        MOTOR_DDR |= _BV(EN_BIT); /* drive low first, then high: never the pull-up */
        MOTOR_PORT |= _BV(EN_BIT);
    } else {
        MOTOR_PORT &= (uint8_t)~_BV(EN_BIT);
    }
    SREG = sreg;
}
