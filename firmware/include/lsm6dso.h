/* The LSM6DSO / LSM6DSOX 6-axis IMU on SPI (docs/firmware.md "IMU"): portable, over one
 * transfer callback that frames the bytes with chip select. Register numbers and bit fields
 * are the datasheet's (ST DS12140); only what the board uses. */
#ifndef OMNI_LSM6DSO_H
#define OMNI_LSM6DSO_H

#include <stdbool.h>
#include <stdint.h>

#define LSM6DSO_WHO_AM_I 0x0Fu
#define LSM6DSO_WHO_AM_I_VALUE 0x6Cu
#define LSM6DSO_CTRL1_XL 0x10u
#define LSM6DSO_CTRL2_G 0x11u
#define LSM6DSO_CTRL3_C 0x12u
#define LSM6DSO_STATUS_REG 0x1Eu
#define LSM6DSO_OUTX_L_G 0x22u /* gyro x, y, z then accel x, y, z: 12 bytes, little-endian */
#define LSM6DSO_SPI_READ 0x80u /* the address byte's bit 7: read */

/* ODR 416 Hz (0110) in bits 7:4; accel FS +-4 g (10) and gyro FS +-500 dps (01) in bits 3:2 */
#define LSM6DSO_CTRL1_XL_VALUE 0x68u
#define LSM6DSO_CTRL2_G_VALUE 0x64u
/* BDU (6): output registers not updated between reading the low and high byte; IF_INC (2):
 * the address increments in a burst (the reset value); SW_RESET (0). */
#define LSM6DSO_CTRL3_C_VALUE 0x44u
#define LSM6DSO_CTRL3_SW_RESET 0x01u
#define LSM6DSO_STATUS_GDA 0x02u

/* Exchange n bytes full duplex with chip select held low for all of them: buf is sent and
 * replaced by what the part answered. */
typedef void (*lsm6dso_xfer_t)(uint8_t *buf, uint8_t n);

typedef struct {
    lsm6dso_xfer_t xfer;
    bool present;
} lsm6dso_t;

/* At power-up: WHO_AM_I, then the configuration, read back. False (present = false) when no
 * part answers as an LSM6DSO: the board then has no IMU. */
bool lsm6dso_probe(lsm6dso_t *imu, lsm6dso_xfer_t xfer);
/* The latest gyro and accel outputs (raw LSB, part frame), one 13-byte burst from OUTX_L_G;
 * false when every byte read 0xFF (MISO pulled up: the part is gone) and the outputs are left
 * alone. */
bool lsm6dso_read(lsm6dso_t *imu, int16_t gyro[3], int16_t accel[3]);

#endif
