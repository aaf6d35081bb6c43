/* The IMU breakout for omni_base_sim (docs/firmware-sim.md, "IMU"): an LSM6DSO's SPI registers on
 * the Mega's SPI pins (CS PB0 = D53), fed from the base's motion. The part samples at the ODR the
 * firmware set (416 Hz): each sample is the mean body yaw rate over its interval with the
 * datasheet's rate noise density, a zero-rate offset and its random walk, a scale error, then
 * quantized to the full scale's LSB and clipped to the 16-bit range; the accelerometer the
 * same from the body's specific force. Without --imu the SPI answers 0xFF (MISO pulled up, no
 * part): the firmware finds none. */
#ifndef OMNI_SIM_IMU_H
#define OMNI_SIM_IMU_H

#include <stdbool.h>
#include <stddef.h>

#include <sim_avr.h>

/* The base's true motion now: yaw (rad, integrated, any origin) and body-frame velocity (m/s). */
typedef void (*imu_body_fn)(double *yaw_rad, double *vx_m_s, double *vy_m_s);

void imu_attach(avr_t *avr, bool present, imu_body_fn body);
/* After power-up or a reset: registers at their reset values, the sampling timer again. */
void imu_reset(void);
/* "imu-errors OFFSET_RAD_S SCALE_ERROR WALK_RAD_S_RT_S NOISE_RAD_S_RT_HZ SEED": 0 when not an
 * imu command, 1 done, -1 malformed; `answer` gets the reply. */
int imu_command(const char *line, char *answer, size_t n);
/* " imu=... imu_samples=... imu_true_yaw=... imu_offset=... imu_reads=..." */
int imu_state(char *buf, size_t n);

#endif
