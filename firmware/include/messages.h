/* Protocol v1.0 ... v1.3 messages (docs/serial-protocol.md §5): payload encoders for what the board
 * sends and decoders for what it receives. Little-endian, independent of the host's byte order. */
#ifndef OMNI_MESSAGES_H
#define OMNI_MESSAGES_H

#include <stdbool.h>
#include <stdint.h>

#include "frame.h"

enum {
    MSG_HELLO = 0x01,
    MSG_SET_WHEEL_VELOCITIES = 0x02,
    MSG_STOP = 0x03,
    MSG_HEARTBEAT = 0x04,
    MSG_SET_GAINS = 0x05, /* v1.1 */
    MSG_HELLO_ACK = 0x81,
    MSG_ENCODER_REPORT = 0x82,
    MSG_STATUS = 0x83,
    MSG_GAINS = 0x84, /* v1.1 */
    MSG_IMU_REPORT = 0x85, /* v1.3 */
};

/* IMU_REPORT flags (v1.3): what happened since the previous IMU_REPORT. */
enum {
    IMU_FLAG_READ_ERROR = 0x01,     /* a tick's read failed: it integrated the previous reading */
    IMU_FLAG_GYRO_SATURATED = 0x02, /* a z-rate reading at full scale */
    IMU_FLAG_NO_DATA = 0x04,        /* no reading yet */
};

enum {
    FAULT_WATCHDOG = 0x0001,
    FAULT_NOT_CONFIGURED = 0x0002,
    FAULT_STALL = 0x0004,
    FAULT_DRIVER = 0x0008,
    FAULT_UNDERVOLTAGE = 0x0010,
    FAULT_RX_ERRORS = 0x0020,
    FAULT_SPEED_CLAMPED = 0x0040,
    FAULT_PWM_SATURATED = 0x0080,
    FAULT_ESTOP = 0x0100,      /* the wired e-stop stopped the motors: latched until cleared */
    FAULT_ESTOP_OPEN = 0x0200, /* the e-stop loop is open now */
};

/* Faults that hold the motor drivers off and make the board ignore velocity commands. */
#define FAULTS_STOPPING (FAULT_ESTOP | FAULT_DRIVER | FAULT_UNDERVOLTAGE)

enum { STATE_BOOTED = 0, STATE_IDLE = 1, STATE_RUNNING = 2 };

#define HELLO_V1_0_SIZE 5u
#define HELLO_V1_1_SIZE 6u
#define HELLO_ACK_V1_0_SIZE 16u
#define HELLO_ACK_V1_1_SIZE 24u
#define HELLO_ACK_V1_2_SIZE 28u
#define HELLO_ACK_V1_3_SIZE 42u
#define IMU_REPORT_SIZE 28u
#define SET_WHEEL_VELOCITIES_SIZE 12u
#define HEARTBEAT_SIZE 4u
#define GAINS_SIZE 6u
#define ENCODER_REPORT_SIZE 20u
#define STATUS_SIZE 26u
#define STATUS_V1_2_SIZE 28u

typedef struct {
    uint8_t protocol_version;
    uint16_t watchdog_ms;
    uint16_t report_period_ms;
    bool has_minor; /* the 6-byte v1.1 form */
    uint8_t minor;
} msg_hello_t;

typedef struct {
    uint8_t protocol_version, firmware_major, firmware_minor, n_wheels, counter_bits, accepted;
    uint16_t watchdog_ms, report_period_ms, encoder_ppr;
    uint32_t boot_id;
    bool extended; /* the 24-byte v1.1 form with the fields below */
    uint8_t minor, decoding_factor;
    uint16_t gear_ratio_milli;
    int32_t max_wheel_speed_mrad_s;
    /* the 28-byte v1.2 form (minor in effect >= 2) adds: */
    uint16_t supply_nominal_mv, undervoltage_mv;
    /* the 42-byte v1.3 form (minor in effect >= 3) adds the IMU: part 0 = none */
    uint8_t imu_part;
    uint16_t imu_period_ms;
    uint32_t gyro_lsb_nrad_s, accel_lsb_um_s2;
    uint16_t imu_tick_us;
} msg_hello_ack_t;

typedef struct {
    uint32_t boot_id, board_time_us;
    int32_t yaw_sum; /* z-rate readings summed, one per tick, wrapping */
    uint16_t ticks;  /* ticks summed, wrapping */
    int16_t gyro[3], accel[3];
    uint8_t flags;
} msg_imu_report_t;

typedef struct {
    uint16_t kff_e4, kp_e4, ki_e4;
} msg_gains_t;

typedef struct {
    uint32_t boot_id, board_time_us;
    uint32_t counts[3];
} msg_encoder_report_t;

typedef struct {
    uint32_t boot_id, board_time_us;
    uint16_t fault_flags;
    uint8_t state, last_command_seq;
    uint16_t rx_error_count;
    int32_t speeds_mrad_s[3];
    bool with_supply; /* the 28-byte v1.2 form */
    uint16_t supply_mv; /* 0: not measured (yet) */
} msg_status_t;

/* Little-endian field access. */
uint16_t get_u16(const uint8_t *p);
uint32_t get_u32(const uint8_t *p);
int32_t get_i32(const uint8_t *p);
void put_u16(uint8_t *p, uint16_t v);
void put_u32(uint8_t *p, uint32_t v);
void put_i32(uint8_t *p, int32_t v);

/* Decoders return false when the payload length does not match the type. */
bool msg_decode_hello(const frame_t *f, msg_hello_t *out);
bool msg_decode_set_wheel_velocities(const frame_t *f, int32_t speeds_mrad_s[3]);
bool msg_decode_heartbeat(const frame_t *f, uint32_t *host_time_ms);
bool msg_decode_gains(const frame_t *f, msg_gains_t *out); /* SET_GAINS and GAINS */

/* Encoders write the payload and return its length. */
uint8_t msg_encode_hello_ack(uint8_t *out, const msg_hello_ack_t *m);
uint8_t msg_encode_gains(uint8_t *out, const msg_gains_t *m);
uint8_t msg_encode_encoder_report(uint8_t *out, const msg_encoder_report_t *m);
uint8_t msg_encode_status(uint8_t *out, const msg_status_t *m);
uint8_t msg_encode_imu_report(uint8_t *out, const msg_imu_report_t *m);

#endif
