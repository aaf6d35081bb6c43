#include "messages.h"

uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)((unsigned)p[0] | ((unsigned)p[1] << 8));
}

uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

int32_t get_i32(const uint8_t *p)
{
    uint32_t u = get_u32(p);
    /* Two's complement without relying on an implementation-defined conversion. */
    return (u & 0x80000000u) ? -(int32_t)(~u) - 1 : (int32_t)u;
}

void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

void put_i32(uint8_t *p, int32_t v)
{
    put_u32(p, (uint32_t)v);
}

bool msg_decode_hello(const frame_t *f, msg_hello_t *out)
{
    if (f->length != HELLO_V1_0_SIZE && f->length != HELLO_V1_1_SIZE)
        return false;
    out->protocol_version = f->payload[0];
    out->watchdog_ms = get_u16(f->payload + 1);
    out->report_period_ms = get_u16(f->payload + 3);
    out->has_minor = f->length == HELLO_V1_1_SIZE;
    out->minor = out->has_minor ? f->payload[5] : 0;
    return true;
}

bool msg_decode_set_wheel_velocities(const frame_t *f, int32_t speeds_mrad_s[3])
{
    if (f->length != SET_WHEEL_VELOCITIES_SIZE)
        return false;
    for (uint8_t i = 0; i < 3; i++)
        speeds_mrad_s[i] = get_i32(f->payload + 4u * i);
    return true;
}

bool msg_decode_heartbeat(const frame_t *f, uint32_t *host_time_ms)
{
    if (f->length != HEARTBEAT_SIZE)
        return false;
    *host_time_ms = get_u32(f->payload);
    return true;
}

bool msg_decode_gains(const frame_t *f, msg_gains_t *out)
{
    if (f->length != GAINS_SIZE)
        return false;
    out->kff_e4 = get_u16(f->payload);
    out->kp_e4 = get_u16(f->payload + 2);
    out->ki_e4 = get_u16(f->payload + 4);
    return true;
}

uint8_t msg_encode_hello_ack(uint8_t *out, const msg_hello_ack_t *m)
{
    out[0] = m->protocol_version;
    out[1] = m->firmware_major;
    out[2] = m->firmware_minor;
    out[3] = m->n_wheels;
    out[4] = m->counter_bits;
    out[5] = m->accepted;
    put_u16(out + 6, m->watchdog_ms);
    put_u16(out + 8, m->report_period_ms);
    put_u16(out + 10, m->encoder_ppr);
    put_u32(out + 12, m->boot_id);
    if (!m->extended)
        return HELLO_ACK_V1_0_SIZE;
    out[16] = m->minor;
    out[17] = m->decoding_factor;
    put_u16(out + 18, m->gear_ratio_milli);
    put_i32(out + 20, m->max_wheel_speed_mrad_s);
    if (m->minor < 2)
        return HELLO_ACK_V1_1_SIZE;
    put_u16(out + 24, m->supply_nominal_mv);
    put_u16(out + 26, m->undervoltage_mv);
    if (m->minor < 3)
        return HELLO_ACK_V1_2_SIZE;
    out[28] = m->imu_part;
    out[29] = 0; /* reserved */
    put_u16(out + 30, m->imu_period_ms);
    put_u32(out + 32, m->gyro_lsb_nrad_s);
    put_u32(out + 36, m->accel_lsb_um_s2);
    put_u16(out + 40, m->imu_tick_us);
    return HELLO_ACK_V1_3_SIZE;
}

uint8_t msg_encode_imu_report(uint8_t *out, const msg_imu_report_t *m)
{
    put_u32(out, m->boot_id);
    put_u32(out + 4, m->board_time_us);
    put_i32(out + 8, m->yaw_sum);
    put_u16(out + 12, m->ticks);
    for (uint8_t i = 0; i < 3; i++) {
        put_u16(out + 14 + 2u * i, (uint16_t)m->gyro[i]);
        put_u16(out + 20 + 2u * i, (uint16_t)m->accel[i]);
    }
    out[26] = m->flags;
    out[27] = 0; /* reserved */
    return IMU_REPORT_SIZE;
}

uint8_t msg_encode_gains(uint8_t *out, const msg_gains_t *m)
{
    put_u16(out, m->kff_e4);
    put_u16(out + 2, m->kp_e4);
    put_u16(out + 4, m->ki_e4);
    return GAINS_SIZE;
}

uint8_t msg_encode_encoder_report(uint8_t *out, const msg_encoder_report_t *m)
{
    put_u32(out, m->boot_id);
    put_u32(out + 4, m->board_time_us);
    for (uint8_t i = 0; i < 3; i++)
        put_u32(out + 8 + 4u * i, m->counts[i]);
    return ENCODER_REPORT_SIZE;
}

uint8_t msg_encode_status(uint8_t *out, const msg_status_t *m)
{
    put_u32(out, m->boot_id);
    put_u32(out + 4, m->board_time_us);
    put_u16(out + 8, m->fault_flags);
    out[10] = m->state;
    out[11] = m->last_command_seq;
    put_u16(out + 12, m->rx_error_count);
    for (uint8_t i = 0; i < 3; i++)
        put_i32(out + 14 + 4u * i, m->speeds_mrad_s[i]);
    if (!m->with_supply)
        return STATUS_SIZE;
    put_u16(out + 26, m->supply_mv);
    return STATUS_V1_2_SIZE;
}
