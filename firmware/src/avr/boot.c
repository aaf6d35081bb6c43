/* Reset cause, early watchdog handling and the boot id.
 *
 * The boot id mixes a reset counter kept in EEPROM (incremented at every boot: the part that
 * makes two boots differ even without any entropy) with a hash of RAM left uninitialised by the
 * C start-up (.noinit: its power-up content is random; after a watchdog reset it still holds the
 * previous boot's data, which the counter covers) and the low bits of ADC readings of a floating
 * input. The previous id is stored too, and the new one is never equal to it. */
#include <avr/eeprom.h>
#include <avr/io.h>
#include <avr/wdt.h>

#include "boot_id.h"
#include "hal.h"
#include "pins.h"

#define EE_MAGIC 0xB007C0DEu

typedef struct {
    uint32_t magic;
    uint32_t reset_counter;
    uint32_t previous_id;
} ee_boot_t;

static ee_boot_t EEMEM ee_boot;
static uint8_t noinit_pool[64] __attribute__((section(".noinit")));
static uint8_t reset_flags __attribute__((section(".noinit")));

/* Runs before main (and before .data/.bss are set up): keep the reset cause, and stop a
 * watchdog left running by a watchdog reset, whose period would be the shortest (16 ms). */
void early_init(void) __attribute__((naked, used, section(".init3")));
void early_init(void)
{
    reset_flags = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

uint8_t boot_reset_flags(void)
{
    return reset_flags;
}

static uint16_t adc_sample(void)
{
    ADCSRA |= _BV(ADSC);
    /* Bounded wait: a board without a working ADC still boots. */
    for (uint16_t i = 0; i < 2000u && (ADCSRA & _BV(ADSC)); i++) {
    }
    return ADC;
}

static uint32_t adc_noise(void)
{
    uint8_t prr0 = PRR0;
    PRR0 &= (uint8_t)~_BV(PRADC);
    /* AVcc reference, channel 8 + (channel - 8) with MUX5 for ADC8...15. */
    ADMUX = _BV(REFS0) | (BOOT_NOISE_ADC_CHANNEL & 0x07u);
    ADCSRB = (BOOT_NOISE_ADC_CHANNEL >= 8) ? _BV(MUX5) : 0;
    ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0); /* /128: 125 kHz */
    uint32_t h = 0;
    for (uint8_t i = 0; i < 16; i++)
        h = boot_id_mix(h, adc_sample());
    ADCSRA = 0;
    PRR0 = prr0;
    return h;
}

uint32_t boot_make_id(uint32_t *reset_counter)
{
    uint32_t entropy = 0;
    for (uint8_t i = 0; i < sizeof noinit_pool; i += 4) {
        uint32_t w = (uint32_t)noinit_pool[i] | ((uint32_t)noinit_pool[i + 1] << 8) |
                     ((uint32_t)noinit_pool[i + 2] << 16) | ((uint32_t)noinit_pool[i + 3] << 24);
        entropy = boot_id_mix(entropy, w);
    }
    entropy = boot_id_mix(entropy, adc_noise());

    ee_boot_t ee;
    eeprom_read_block(&ee, &ee_boot, sizeof ee);
    if (ee.magic != EE_MAGIC) { /* blank (0xFF) or foreign EEPROM */
        ee.magic = EE_MAGIC;
        ee.reset_counter = 0;
        ee.previous_id = 0;
    }
    ee.reset_counter++;
    uint32_t id = boot_id_derive(ee.reset_counter, entropy, ee.previous_id);
    ee.previous_id = id;
    /* Stir the pool so that the next watchdog reset (RAM kept) starts from other content. */
    for (uint8_t i = 0; i < sizeof noinit_pool; i++)
        noinit_pool[i] = (uint8_t)(noinit_pool[i] ^ (uint8_t)(id >> (8u * (i & 3u))) ^ i);
    /* About 3.4 ms per changed byte: feed the watchdog between the writes. */
    wdt_reset();
    eeprom_update_dword(&ee_boot.magic, ee.magic);
    wdt_reset();
    eeprom_update_dword(&ee_boot.reset_counter, ee.reset_counter);
    wdt_reset();
    eeprom_update_dword(&ee_boot.previous_id, ee.previous_id);
    wdt_reset();
    *reset_counter = ee.reset_counter;
    return id;
}
