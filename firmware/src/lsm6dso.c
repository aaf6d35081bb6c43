#include "lsm6dso.h"

static uint8_t read_reg(lsm6dso_t *imu, uint8_t reg)
{
    uint8_t buf[2] = {(uint8_t)(LSM6DSO_SPI_READ | reg), 0u};
    imu->xfer(buf, 2);
    return buf[1];
}

static void write_reg(lsm6dso_t *imu, uint8_t reg, uint8_t value)
{
    uint8_t buf[2] = {reg, value};
    imu->xfer(buf, 2);
}

bool lsm6dso_probe(lsm6dso_t *imu, lsm6dso_xfer_t xfer)
{
    imu->xfer = xfer;
    imu->present = false;
    /* Twice: the first transfer after power-up may meet a part still in its boot (it answers
     * WHO_AM_I after ~10 ms; the board's start-up takes longer). */
    if (read_reg(imu, LSM6DSO_WHO_AM_I) != LSM6DSO_WHO_AM_I_VALUE &&
        read_reg(imu, LSM6DSO_WHO_AM_I) != LSM6DSO_WHO_AM_I_VALUE)
        return false;
    write_reg(imu, LSM6DSO_CTRL3_C, LSM6DSO_CTRL3_C_VALUE);
    write_reg(imu, LSM6DSO_CTRL1_XL, LSM6DSO_CTRL1_XL_VALUE);
    write_reg(imu, LSM6DSO_CTRL2_G, LSM6DSO_CTRL2_G_VALUE);
    imu->present = read_reg(imu, LSM6DSO_CTRL2_G) == LSM6DSO_CTRL2_G_VALUE &&
                   read_reg(imu, LSM6DSO_CTRL1_XL) == LSM6DSO_CTRL1_XL_VALUE;
    return imu->present;
}

bool lsm6dso_read(lsm6dso_t *imu, int16_t gyro[3], int16_t accel[3])
{
    if (!imu->present)
        return false;
    /* OUTX_L_G (22h) through OUTZ_H_A (2Dh) in one burst: 1 address + 12 bytes. */
    uint8_t buf[13];
    buf[0] = (uint8_t)(LSM6DSO_SPI_READ | LSM6DSO_OUTX_L_G);
    for (uint8_t i = 1; i < sizeof buf; i++)
        buf[i] = 0u;
    imu->xfer(buf, sizeof buf);
    /* MISO high throughout (the part is gone): every output would read -1 */
    uint8_t all = 0xFFu;
    for (uint8_t i = 1; i < sizeof buf; i++)
        all &= buf[i];
    if (all == 0xFFu)
        return false;
    const uint8_t *out = buf + 1;
    for (uint8_t i = 0; i < 3; i++) {
        gyro[i] = (int16_t)(uint16_t)(out[2u * i] | ((uint16_t)out[2u * i + 1u] << 8));
        accel[i] = (int16_t)(uint16_t)(out[6u + 2u * i] | ((uint16_t)out[7u + 2u * i] << 8));
    }
    return true;
}
