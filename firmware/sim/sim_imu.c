/* An LSM6DSO on the SPI bus of omni_base_sim (sim_imu.h). Only the part: what the firmware makes
 * of it is read back from its reports. Register numbers are the datasheet's (ST DS12140). */
#include "sim_imu.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <avr_ioport.h>
#include <avr_spi.h>
#include <sim_cycle_timers.h>
#include <sim_irq.h>

#define F_CPU_HZ 16000000.0
#define GRAVITY_M_S2 9.80665
#define DEG (M_PI / 180.0)

enum {
    REG_WHO_AM_I = 0x0F, REG_CTRL1_XL = 0x10, REG_CTRL2_G = 0x11, REG_CTRL3_C = 0x12,
    REG_STATUS = 0x1E, REG_OUTX_L_G = 0x22,
};
#define WHO_AM_I_VALUE 0x6C
#define CTRL3_IF_INC 0x04
#define CTRL3_SW_RESET 0x01
#define CS_BIT 0 /* PB0 (D53) */
/* ATmega2560 data-space addresses of the SPI (avr-libc iomxx0_1.h) */
#define R_SPCR 0x4C
#define R_SPSR 0x4D
#define R_SPDR 0x4E

static avr_t *avr;
static bool present;
static imu_body_fn body;
static avr_irq_t *irq_miso;
static uint8_t regs[128];
static bool selected;
static unsigned byte_index;
static uint8_t address;
static bool reading;
static bool sample_waiting; /* a sample taken while CS was low: latched when it rises (BDU) */
static int16_t pending_out[6];

/* the part's own errors and figures (datasheet typicals; the walk as omni_base.gyro.GyroSpec) */
static double offset_rad_s = 0.5 * DEG;
static double scale_error;
static double walk_rad_s_rt_s = 3e-4 * DEG;
static double noise_rad_s_rt_hz = 3.8e-3 * DEG; /* 3.8 mdps/sqrt(Hz) */
static double accel_noise_m_s2_rt_hz = 70e-6 * GRAVITY_M_S2; /* 70 ug/sqrt(Hz) */
/* zero-g offset, x and y: an assumption within the few tens of mg such parts are trimmed to
 * (as omni_base.sim.imu_model); on while the part's noise is */
static const double accel_offset_m_s2[2] = {15e-3 * GRAVITY_M_S2, -10e-3 * GRAVITY_M_S2};
static uint64_t rng = 0x2545F4914F6CDD1Dull;

static unsigned long samples_taken, reads;
static double true_yaw0, last_yaw, last_vx, last_vy, last_rate;
static bool have_last, have_rate;
static double odr_hz;

static double uniform(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return ((double)(rng >> 11) + 0.5) / 9007199254740992.0;
}

static double normal(void)
{
    return sqrt(-2.0 * log(uniform())) * cos(2.0 * M_PI * uniform());
}

/* ODR code (bits 7:4) -> Hz in high-performance mode; 0 = power-down */
static double odr_of(uint8_t ctrl)
{
    static const double hz[11] = {0, 12.5, 26, 52, 104, 208, 416, 833, 1666, 3332, 6664};
    unsigned code = ctrl >> 4;
    return code < 11 ? hz[code] : 0.0;
}

static double gyro_lsb_rad_s(void)
{
    static const double mdps[4] = {8.75, 17.50, 35.0, 70.0}; /* FS 250, 500, 1000, 2000 */
    if (regs[REG_CTRL2_G] & 0x02)
        return 4.375e-3 * DEG; /* FS_125 */
    return mdps[(regs[REG_CTRL2_G] >> 2) & 3] * 1e-3 * DEG;
}

static double accel_lsb_m_s2(void)
{
    static const double mg[4] = {0.061, 0.488, 0.122, 0.244}; /* FS 2, 16, 4, 8 g */
    return mg[(regs[REG_CTRL1_XL] >> 2) & 3] * 1e-3 * GRAVITY_M_S2;
}

static int16_t quantize(double v, double lsb)
{
    double code = round(v / lsb);
    return (int16_t)(code > 32767.0 ? 32767.0 : (code < -32768.0 ? -32768.0 : code));
}

static void latch(const int16_t out[6])
{
    for (int i = 0; i < 6; i++) {
        regs[REG_OUTX_L_G + 2 * i] = (uint8_t)((uint16_t)out[i] & 0xFF);
        regs[REG_OUTX_L_G + 2 * i + 1] = (uint8_t)((uint16_t)out[i] >> 8);
    }
    regs[REG_STATUS] |= 0x03; /* GDA, XLDA */
}

/* One output sample at the ODR: the mean rate over the interval since the last. */
static avr_cycle_count_t sample_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    double g_odr = odr_of(regs[REG_CTRL2_G]), xl_odr = odr_of(regs[REG_CTRL1_XL]);
    double hz = g_odr > xl_odr ? g_odr : xl_odr;
    if (hz <= 0.0) { /* powered down: look again in 1 ms */
        have_last = have_rate = false;
        return when + (avr_cycle_count_t)(F_CPU_HZ / 1000.0);
    }
    odr_hz = hz;
    double dt = 1.0 / hz;
    double yaw, vx, vy;
    body(&yaw, &vx, &vy);
    if (!have_last) {
        last_yaw = yaw, last_vx = vx, last_vy = vy;
        have_last = true;
        return when + (avr_cycle_count_t)llround(F_CPU_HZ * dt);
    }
    double rate_true = (yaw - last_yaw) / dt;
    /* body frame: dv/dt + w x v, v the interval's mean (the part averages over it) */
    double ax = (vx - last_vx) / dt - rate_true * 0.5 * (vy + last_vy);
    double ay = (vy - last_vy) / dt + rate_true * 0.5 * (vx + last_vx);
    last_yaw = yaw, last_vx = vx, last_vy = vy;
    have_rate = true;
    last_rate = rate_true;
    offset_rad_s += walk_rad_s_rt_s * sqrt(dt) * normal();
    double bw = sqrt(0.5 * hz); /* white noise over the Nyquist band, as omni_base.sim.imu_model */
    double rate = (1.0 + scale_error) * rate_true + offset_rad_s + noise_rad_s_rt_hz * bw * normal();
    double an = accel_noise_m_s2_rt_hz * bw;
    double glsb = gyro_lsb_rad_s(), alsb = accel_lsb_m_s2();
    int16_t out[6] = {
        quantize(noise_rad_s_rt_hz * bw * normal(), glsb), /* x, y: the base does not roll */
        quantize(noise_rad_s_rt_hz * bw * normal(), glsb),
        quantize(rate, glsb),
        quantize(ax + (an > 0.0 ? accel_offset_m_s2[0] : 0.0) + an * normal(), alsb),
        quantize(ay + (an > 0.0 ? accel_offset_m_s2[1] : 0.0) + an * normal(), alsb),
        quantize(GRAVITY_M_S2 + an * normal(), alsb),
    };
    samples_taken++;
    if (selected) { /* BDU: the outputs do not change under a read in progress */
        memcpy(pending_out, out, sizeof out);
        sample_waiting = true;
    } else {
        latch(out);
    }
    return when + (avr_cycle_count_t)llround(F_CPU_HZ * dt);
}

static void reset_registers(void)
{
    memset(regs, 0, sizeof regs);
    regs[REG_WHO_AM_I] = WHO_AM_I_VALUE;
    regs[REG_CTRL3_C] = CTRL3_IF_INC;
    sample_waiting = false;
    have_last = have_rate = false;
}

static void cs_changed(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    bool low = value == 0;
    if (low && !selected) {
        byte_index = 0;
    } else if (!low && selected && sample_waiting) {
        latch(pending_out);
        sample_waiting = false;
    }
    selected = low;
}

static bool writable(uint8_t reg)
{
    return reg >= 0x01 && reg <= 0x1D && reg != REG_WHO_AM_I;
}

/* The byte the part shifts back while the master clocks `value` out. What it shifts out is fixed
 * before the byte arrives, as on the wire: nothing during the address byte, then the addressed
 * register. */
static uint8_t exchange(uint8_t value)
{
    uint8_t miso = 0xFF; /* no part, or not selected: the pull-up */
    if (present && selected) {
        if (byte_index == 0) {
            address = (uint8_t)(value & 0x7F);
            reading = (value & 0x80) != 0;
            miso = 0x00;
        } else if (reading) {
            miso = regs[address & 0x7F];
            if (address == REG_STATUS)
                regs[REG_STATUS] &= (uint8_t)~0x03; /* the flags clear once read */
            if (address == REG_OUTX_L_G)
                reads++;
            if (regs[REG_CTRL3_C] & CTRL3_IF_INC)
                address = (uint8_t)((address + 1) & 0x7F);
        } else {
            if (address == REG_CTRL3_C && (value & CTRL3_SW_RESET)) {
                reset_registers();
            } else if (writable(address)) {
                regs[address] = (uint8_t)value;
            }
            if (regs[REG_CTRL3_C] & CTRL3_IF_INC)
                address = (uint8_t)((address + 1) & 0x7F);
        }
        byte_index++;
    }
    return miso;
}

/* simavr 1.6 ends every SPI byte 100 us after SPDR is written, whatever the clock (silicon: 8
 * SCK periods, 2 us at fosc/4), and its SPDR reads 0 unless a slave answered. So the harness
 * times the byte itself: at the write it works out the part's answer, and 8 SCK periods later
 * hands it to simavr's SPI input, which sets SPDR and SPIF, as silicon would then. simavr's own
 * late completion of the last byte of a burst only sets SPIF again once chip select is high;
 * the next write clears it (docs/firmware-sim.md). */
static uint8_t answer;
static avr_cycle_count_t byte_done(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)when;
    (void)param;
    avr_raise_irq(irq_miso, answer);
    return 0;
}

static void spdr_write(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)addr;
    (void)param;
    uint8_t spcr = a->data[R_SPCR];
    if (!(spcr & 0x40) || !(spcr & 0x10)) /* SPE, MSTR: only the master's bytes */
        return;
    static const unsigned div[4] = {4, 16, 64, 128};
    unsigned cycles = 8u * div[spcr & 3u];
    if (a->data[R_SPSR] & 0x01) /* SPI2X */
        cycles /= 2u;
    answer = exchange(v);
    avr_cycle_timer_register(a, cycles, byte_done, NULL);
}

void imu_attach(avr_t *a, bool part, imu_body_fn fn)
{
    avr = a;
    present = part;
    body = fn;
    irq_miso = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
    avr_register_io_write(avr, R_SPDR, spdr_write, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), CS_BIT), cs_changed,
                            NULL);
    reset_registers();
}

void imu_reset(void)
{
    reset_registers();
    selected = false;
    double yaw, vx, vy;
    body(&yaw, &vx, &vy);
    true_yaw0 = yaw;
    if (present)
        avr_cycle_timer_register(avr, (avr_cycle_count_t)(F_CPU_HZ / 1000.0), sample_timer, NULL);
}

int imu_command(const char *line, char *answer, size_t n)
{
    if (strncmp(line, "imu-errors", 10) != 0)
        return 0;
    double off, scale, walk, noise;
    unsigned long long seed;
    if (sscanf(line, "imu-errors %lf %lf %lf %lf %llu", &off, &scale, &walk, &noise, &seed) != 5 ||
        !isfinite(off) || !isfinite(scale) || scale <= -1.0 || !(walk >= 0.0) || !(noise >= 0.0)) {
        snprintf(answer, n,
                 "error imu-errors OFFSET_RAD_S SCALE_ERROR WALK_RAD_S_RT_S NOISE_RAD_S_RT_HZ SEED");
        return -1;
    }
    offset_rad_s = off, scale_error = scale, walk_rad_s_rt_s = walk, noise_rad_s_rt_hz = noise;
    accel_noise_m_s2_rt_hz = noise > 0.0 ? accel_noise_m_s2_rt_hz : 0.0;
    rng = seed ? seed : 0x2545F4914F6CDD1Dull;
    snprintf(answer, n, "ok");
    return 1;
}

int imu_state(char *buf, size_t n)
{
    double yaw = 0.0, vx, vy;
    if (body)
        body(&yaw, &vx, &vy);
    return snprintf(buf, n,
                    " imu=%d imu_samples=%lu imu_reads=%lu imu_odr_hz=%.1f imu_true_yaw=%.9f"
                    " imu_offset=%.9g imu_rate=%.9g",
                    present, samples_taken, reads, odr_hz, yaw - true_yaw0, offset_rad_s,
                    have_rate ? last_rate : 0.0);
}
