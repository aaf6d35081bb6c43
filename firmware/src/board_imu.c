/* The board's IMU (docs/serial-protocol.md, IMU_REPORT): the z rate summed at every control tick,
 * the acceleration averaged over each report's ticks (a host integrates it: a single reading
 * per report would alias vibration into it), and the IMU_REPORT every IMU_PERIOD_MS while v1.3
 * is in effect. The part's driver is
 * lsm6dso.c; the AVR layer reads it and hands the reading to board_imu_input. */
#include "board.h"

#define US_PER_MS ((uint32_t)1000u)
#define CONTROL_TICK_US (1000000uL / CONTROL_RATE_HZ)

/* sum / count to the nearest, halves away from zero (C division truncates toward zero) */
static int16_t mean_rounded(int32_t sum, uint8_t count)
{
    int32_t half = (int32_t)(count / 2u);
    return (int16_t)((sum >= 0 ? sum + half : sum - half) / (int32_t)count);
}

void board_imu_present(board_t *b, uint8_t part)
{
    b->imu_part = part;
}

void board_imu_input(board_t *b, bool ok, const int16_t gyro[3], const int16_t accel[3],
                     uint32_t tick_us)
{
    if (!b->imu_part)
        return;
    if (ok) {
        if (b->accel_count == UINT8_MAX) { /* no report for a long while: start over */
            b->accel_count = 0u;
            for (uint8_t i = 0; i < 3; i++)
                b->accel_sum[i] = 0;
        }
        for (uint8_t i = 0; i < 3; i++) {
            b->gyro[i] = gyro[i];
            b->accel[i] = accel[i];
            b->accel_sum[i] += accel[i];
        }
        b->accel_count++;
        b->imu_has_data = true;
    } else {
        b->imu_flags |= IMU_FLAG_READ_ERROR;
    }
    if (!b->imu_has_data)
        return; /* nothing to sum yet */
    /* Wrapping two's-complement sum, done unsigned (signed overflow is undefined in C). */
    b->yaw_sum = (int32_t)((uint32_t)b->yaw_sum + (uint32_t)(int32_t)b->gyro[2]);
    b->imu_ticks++;
    b->imu_time_us = tick_us;
    if (b->gyro[2] >= 32767 || b->gyro[2] <= -32767)
        b->imu_flags |= IMU_FLAG_GYRO_SATURATED;
}

void board_imu_ack(const board_t *b, msg_hello_ack_t *a)
{
    a->imu_part = b->imu_part;
    a->imu_period_ms = b->imu_part ? IMU_PERIOD_MS : 0u;
    a->gyro_lsb_nrad_s = b->imu_part ? GYRO_LSB_NRAD_S : 0u;
    a->accel_lsb_um_s2 = b->imu_part ? ACCEL_LSB_UM_S2 : 0u;
    a->imu_tick_us = b->imu_part ? (uint16_t)CONTROL_TICK_US : 0u;
}

uint8_t board_imu_report_due(board_t *b, uint8_t *payload)
{
    if (!(b->configured && b->minor >= 3 && b->imu_part))
        return 0u;
    if ((int32_t)(b->now_us - b->next_imu_us) < 0)
        return 0u;
    msg_imu_report_t m;
    m.boot_id = b->boot_id;
    m.board_time_us = b->imu_has_data ? b->imu_time_us : b->now_us;
    m.yaw_sum = b->yaw_sum;
    m.ticks = b->imu_ticks;
    for (uint8_t i = 0; i < 3; i++) {
        m.gyro[i] = b->gyro[i];
        m.accel[i] = b->accel_count ? mean_rounded(b->accel_sum[i], b->accel_count) : b->accel[i];
        b->accel_sum[i] = 0;
    }
    b->accel_count = 0u;
    m.flags = (uint8_t)(b->imu_flags | (b->imu_has_data ? 0u : IMU_FLAG_NO_DATA));
    b->next_imu_us += (uint32_t)IMU_PERIOD_MS * US_PER_MS;
    if ((int32_t)(b->now_us - b->next_imu_us) >= 0) /* more than a period late */
        b->next_imu_us = b->now_us + (uint32_t)IMU_PERIOD_MS * US_PER_MS;
    return msg_encode_imu_report(payload, &m);
}
