#include "boot_id.h"

static uint32_t finalize(uint32_t h)
{
    /* Integer finalizer with full avalanche, so one counter step changes about half the bits. */
    h ^= h >> 16;
    h *= 0x7FEB352Du;
    h ^= h >> 15;
    h *= 0x846CA68Bu;
    h ^= h >> 16;
    return h;
}

uint32_t boot_id_mix(uint32_t h, uint32_t v)
{
    return finalize(h ^ (v + 0x9E3779B9u + (h << 6) + (h >> 2)));
}

uint32_t boot_id_derive(uint32_t reset_counter, uint32_t entropy, uint32_t previous_id)
{
    uint32_t id = boot_id_mix(finalize(reset_counter), entropy);
    /* The counter makes equal ids unlikely; this makes them impossible. */
    while (id == 0u || id == previous_id)
        id = boot_id_mix(id, reset_counter);
    return id;
}
