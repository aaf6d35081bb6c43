/* The e-stop loop, the drivers' fault output and the supply voltage for omni_base_sim
 * (sim_inputs.h). Only the world outside the chip: what the firmware makes of them is read back
 * from its pins and registers. */
#include "sim_inputs.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <avr_adc.h>
#include <avr_ioport.h>
#include <sim_cycle_timers.h>
#include <sim_irq.h>

#define F_CPU_HZ 16000000.0

/* ATmega2560 data-space addresses (avr-libc iomxx0_1.h). */
enum {
    R_DDRA = 0x21, R_PORTA = 0x22,
    R_TCCR4A = 0xA0, R_TCCR4B = 0xA1, R_ICR4L = 0xA6, R_OCR4AL = 0xA8,
    R_DDRH = 0x101,
    R_ADCSRB = 0x7B, R_ADMUX = 0x7C,
};
#define EN_BIT 3        /* PA3: driver enable */
#define ESTOP_BIT 4     /* PB4: e-stop loop, high = open */
#define FAULT_BIT 5     /* PB5: drivers' fault output, low = fault */
#define SUPPLY_CHANNEL 0 /* ADC0 on PF0 (A0) */
/* After an opening edge the drive is looked at every microsecond until it is off. */
#define CUT_POLL_CYCLES 16

static avr_t *avr;
static bool estop_open, driver_fault;
static avr_irq_t *irq_estop, *irq_fault, *irq_adc_supply;
static avr_cycle_count_t edge_cycle;
static double cut_us = -1.0; /* the last opening's edge -> drive off; -1: none measured yet */
static double supply_v = SUPPLY_DEFAULT_V;
static unsigned long adc_conversions;

static unsigned rd16(unsigned addr)
{
    return (unsigned)(avr->data[addr] | (avr->data[addr + 1] << 8));
}

/* The drive is on while EN (PA3) is an output driven high and some wheel gets a duty: its OC4x
 * connected (COM4x1, DDRH, Timer4's clock) with a compare value above zero. */
static bool drive_on(void)
{
    if (!((avr->data[R_DDRA] & (1 << EN_BIT)) && (avr->data[R_PORTA] & (1 << EN_BIT))))
        return false;
    static const int com_bit[3] = {7, 5, 3}, pwm_bit[3] = {3, 4, 5};
    if (!(avr->data[R_TCCR4B] & 0x07) || rd16(R_ICR4L) == 0)
        return false;
    for (int i = 0; i < 3; i++)
        if ((avr->data[R_TCCR4A] & (1 << com_bit[i])) && (avr->data[R_DDRH] & (1 << pwm_bit[i])) &&
            rd16(R_OCR4AL + 2u * (unsigned)i) > 0)
            return true;
    return false;
}

static avr_cycle_count_t cut_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    if (!drive_on()) {
        cut_us = (double)(when - edge_cycle) / F_CPU_HZ * 1e6;
        return 0;
    }
    /* still on: look again (for 1 s at most; then it stays unmeasured, -1) */
    return when - edge_cycle < (avr_cycle_count_t)F_CPU_HZ ? when + CUT_POLL_CYCLES : 0;
}

static void drive_pins(bool force)
{
    /* The pins' external levels (so the firmware's pull-ups do not override them in simavr),
     * then the pin changes themselves, which raise the pin-change interrupt. */
    int estop_level = estop_open ? 1 : 0, fault_level = driver_fault ? 0 : 1;
    avr_ioport_external_t ext = {
        .name = 'B',
        .mask = (1 << ESTOP_BIT) | (1 << FAULT_BIT),
        .value = (uint8_t)((estop_level << ESTOP_BIT) | (fault_level << FAULT_BIT)),
    };
    avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('B'), &ext);
    if (force || irq_estop->value != (uint32_t)estop_level)
        avr_raise_irq(irq_estop, (uint32_t)estop_level);
    if (force || irq_fault->value != (uint32_t)fault_level)
        avr_raise_irq(irq_fault, (uint32_t)fault_level);
}

static void set_estop(bool open)
{
    bool opening = open && !estop_open;
    estop_open = open;
    if (opening) {
        edge_cycle = avr->cycle;
        if (drive_on()) {
            cut_us = -1.0;
            avr_cycle_timer_register(avr, CUT_POLL_CYCLES, cut_timer, NULL);
        } else {
            cut_us = 0.0; /* already off at the edge */
        }
    }
    drive_pins(false);
}

/* --- ADC ---------------------------------------------------------------------------------- */
/* simavr 1.6 converts at the moment ADCL is read, as value_mV * 1023 / Vref_mV; silicon samples
 * the pin 1.5 ADC clocks into the conversion and returns floor(Vin * 1024 / Vref), at most 1023
 * (datasheet, "ADC Conversion Result"). So at each conversion start (simavr's trigger output)
 * the harness works out the silicon's code for the pin voltage of now and hands simavr the one
 * whole millivolt value its own formula turns into exactly that code. */
static double reference_v(uint8_t admux)
{
    switch (admux >> 6) { /* REFS1:0 */
    case 0: return avr->aref / 1000.0;
    case 1: return avr->avcc / 1000.0;
    case 2: return 1.1;
    default: return 2.56;
    }
}

static unsigned reference_mv(uint8_t admux)
{
    switch (admux >> 6) {
    case 0: return avr->aref;
    case 1: return avr->avcc;
    case 2: return ADC_VREF_V110;
    default: return ADC_VREF_V256;
    }
}

static void adc_started(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    uint8_t admux = avr->data[R_ADMUX];
    unsigned channel = (admux & 0x07u) | ((avr->data[R_ADCSRB] & 0x08u) ? 8u : 0u);
    if (channel != SUPPLY_CHANNEL || (admux & 0x18u))
        return; /* another input (or a differential one): left to simavr */
    adc_conversions++;
    double pin_v = supply_v * SUPPLY_DIVIDER_R2_OHM / (SUPPLY_DIVIDER_R1_OHM + SUPPLY_DIVIDER_R2_OHM);
    double code_f = floor(pin_v * 1024.0 / reference_v(admux));
    unsigned code = code_f < 0.0 ? 0u : (code_f > 1023.0 ? 1023u : (unsigned)code_f);
    unsigned vref = reference_mv(admux);
    unsigned mv = (code * vref + 1022u) / 1023u; /* ceil(code * vref / 1023) */
    avr_raise_irq(irq_adc_supply, mv);
}

/* --- interface ---------------------------------------------------------------------------- */
void inputs_attach(avr_t *a)
{
    avr = a;
    irq_estop = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), ESTOP_BIT);
    irq_fault = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), FAULT_BIT);
    irq_adc_supply = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + SUPPLY_CHANNEL);
    avr_irq_t *trigger = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER);
    if (trigger)
        avr_irq_register_notify(trigger, adc_started, NULL);
}

void inputs_reset(void)
{
    /* A reset cleared PINB, but simavr passes a pin change on only when the level differs from
     * the IRQ's last one: toggle each pin once (no pin-change interrupt is enabled yet). */
    avr_raise_irq(irq_estop, estop_open ? 0u : 1u);
    avr_raise_irq(irq_fault, driver_fault ? 1u : 0u);
    drive_pins(true);
}

int inputs_command(const char *line, char *answer, size_t n)
{
    char word[32] = "";
    int on = 0;
    double v = 0.0;
    if (sscanf(line, "estop %31s", word) == 1) {
        if (strcmp(word, "open") && strcmp(word, "closed")) {
            snprintf(answer, n, "error estop: open or closed, got '%s'", word);
            return -1;
        }
        set_estop(!strcmp(word, "open"));
        snprintf(answer, n, "ok");
        return 1;
    }
    if (!strncmp(line, "driver-fault", 12)) {
        if (sscanf(line, "driver-fault %d", &on) != 1) {
            snprintf(answer, n, "error driver-fault: 0 or 1");
            return -1;
        }
        driver_fault = on != 0;
        drive_pins(false);
        snprintf(answer, n, "ok");
        return 1;
    }
    if (!strncmp(line, "supply", 6)) {
        if (sscanf(line, "supply %lf", &v) != 1 || !isfinite(v) || v < 0.0 || v > 60.0) {
            snprintf(answer, n, "error supply: volts in 0..60");
            return -1;
        }
        supply_v = v;
        snprintf(answer, n, "ok");
        return 1;
    }
    return 0;
}

int inputs_state(char *buf, size_t n)
{
    return snprintf(buf, n,
                    " estop_open=%d driver_fault=%d estop_cut_us=%.4f supply_v=%.6f"
                    " adc_conversions=%lu",
                    estop_open, driver_fault, cut_us, supply_v, adc_conversions);
}
