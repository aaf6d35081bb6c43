/* Compile-time configuration of the motor board. Every value can be overridden from the command
 * line, e.g. `make DEFINES="-DGEAR_RATIO_MILLI=19200 -DMOTOR_INVERT_MASK=0x5"`; the protocol v1.1
 * HELLO_ACK tells the host what the board was built with. */
#ifndef OMNI_CONFIG_H
#define OMNI_CONFIG_H

/* --- the base ------------------------------------------------------------------------------- */
#ifndef N_WHEELS
#define N_WHEELS 3
#endif
/* Encoder pulses per motor revolution (per channel, before decoding): the paper's 300 ppr. */
#ifndef ENCODER_PPR
#define ENCODER_PPR 300
#endif
/* Decoded counts per encoder pulse: both edges of both channels = x4. Only 4 is implemented
 * (the interrupts fire on any edge of A and B); the value is reported in HELLO_ACK v1.1. */
#ifndef DECODING_FACTOR
#define DECODING_FACTOR 4
#endif
/* Motor revolutions per wheel revolution x 1000 (1000 = encoder on the wheel shaft). */
#ifndef GEAR_RATIO_MILLI
#define GEAR_RATIO_MILLI 1000
#endif
/* The board's own clamp on commanded wheel speeds (SPEED_CLAMPED when applied). */
#ifndef MAX_WHEEL_SPEED_MRAD_S
#define MAX_WHEEL_SPEED_MRAD_S 30000
#endif
/* Bit i set: wheel i's encoder counts down when its motor turns the positive way; the firmware
 * negates it so that counts always go up in the motor's positive direction. */
#ifndef ENCODER_INVERT_MASK
#define ENCODER_INVERT_MASK 0
#endif
/* Bit i set: wheel i's motor turns the negative way when DIR is high; the firmware flips DIR. */
#ifndef MOTOR_INVERT_MASK
#define MOTOR_INVERT_MASK 0
#endif
/* Width of the encoder counters sent in ENCODER_REPORT: 32 or 16. */
#ifndef COUNTER_BITS
#define COUNTER_BITS 32
#endif

/* --- protocol defaults and limits (docs/serial-protocol.md §6) ------------------------------ */
#ifndef DEFAULT_WATCHDOG_MS
#define DEFAULT_WATCHDOG_MS 200
#endif
#ifndef DEFAULT_REPORT_PERIOD_MS
#define DEFAULT_REPORT_PERIOD_MS 10
#endif
#define WATCHDOG_MS_MIN 20
#define WATCHDOG_MS_MAX 2000
/* The USART's baud rate (fixed by pins.h: UBRR0 16 with U2X0). */
#define UART_BAUD 115200L
/* Shortest report period the link carries (§1): ceil(28 B / (0.9 * baud / 10 - 15 * 34 B/s)),
 * never below 2 ms; 3 ms at 115200. */
#define LINK_SPARE_BYTES_PER_S (9L * UART_BAUD / 100L - 15L * 34L)
#define REPORT_PERIOD_MS_LINK ((28000L + LINK_SPARE_BYTES_PER_S - 1L) / LINK_SPARE_BYTES_PER_S)
#define REPORT_PERIOD_MS_MIN (REPORT_PERIOD_MS_LINK > 2L ? REPORT_PERIOD_MS_LINK : 2L)
/* The same with the v1.3 IMU reports beside (36 B every IMU_PERIOD_MS): 5 ms at 115200. */
#define LINK_SPARE_IMU_BYTES_PER_S (LINK_SPARE_BYTES_PER_S - 36L * 1000L / IMU_PERIOD_MS)
#define REPORT_PERIOD_MS_LINK_IMU                                                             \
    ((28000L + LINK_SPARE_IMU_BYTES_PER_S - 1L) / LINK_SPARE_IMU_BYTES_PER_S)
#define REPORT_PERIOD_MS_MIN_IMU (REPORT_PERIOD_MS_LINK_IMU > 2L ? REPORT_PERIOD_MS_LINK_IMU : 2L)
#define REPORT_PERIOD_MS_MAX 100
#define STATUS_PERIOD_MS 100
#define NOT_CONFIGURED_STATUS_INTERVAL_MS 100

/* --- transmit scheduling (docs/firmware.md, "Replies first") ------------------------------- */
/* Replies waiting for room in the transmit queue: those of one request (HELLO_ACK + GAINS) and
 * of the few frames one byte can release when the parser resynchronises. The board takes no
 * received byte while one waits; a reply beyond this is refused and counted as an rx error. */
#define REPLY_QUEUE_LEN 4
/* A report or an unrequested STATUS is queued only while at most this many bytes wait in the
 * transmit queue (about one frame), so a reply never waits behind a backlog of reports: at most
 * this plus one STATUS (34 B) is ahead of it. */
#define TX_BACKLOG_MAX_BYTES 40

/* --- velocity loop (omni_base/velocity_loop.py) ---------------------------------------------- */
#define CONTROL_RATE_HZ 250
/* Speed is measured from the count change over this many control ticks (16 ms at 250 Hz). */
#define SPEED_WINDOW_TICKS 4
#ifndef DEFAULT_KFF_E4
#define DEFAULT_KFF_E4 333
#endif
#ifndef DEFAULT_KP_E4
#define DEFAULT_KP_E4 200
#endif
#ifndef DEFAULT_KI_E4
#define DEFAULT_KI_E4 5000
#endif
/* PWM_SATURATED: set when a wheel has been saturated for this many ticks (0.1 s), cleared when
 * no wheel has been saturated for as long. */
#define SATURATION_FAULT_TICKS 25
/* STALL (§6.8, §8): commanded above 0.5 rad/s, turning slower than 10 % of it for 0.3 s. */
#define STALL_MIN_TARGET_MRAD_S 500
#define STALL_TICKS 75

/* --- wired e-stop and driver fault inputs (docs/firmware.md, "E-stop and driver faults") ----- */
/* 1: a normally-closed e-stop loop from the ESTOP pin (pins.h) to GND; opening it cuts the drive
 * in the pin-change interrupt and latches ESTOP until the loop is closed and a HELLO clears it.
 * A board without the loop needs a jumper from that pin to GND, or a build with 0. */
#ifndef ESTOP_INPUT
#define ESTOP_INPUT 1
#endif
/* 1: the motor drivers' fault outputs (open drain, active low, wired-OR) on the DRIVER_FAULT pin;
 * left unconnected the internal pull-up reads "no fault". */
#ifndef DRIVER_FAULT_INPUT
#define DRIVER_FAULT_INPUT 1
#endif
/* DRIVER is cleared after the fault output has read "no fault" for this many ticks (0.1 s). */
#define DRIVER_RECOVER_TICKS 25

/* --- supply sensing and compensation (docs/firmware.md, "Supply") --------------------------- */
/* 1: the supply through a divider R1 (to the supply) over R2 (to GND) into ADC0 (A0), measured
 * against the internal 2.56 V reference every control tick. */
#ifndef SUPPLY_SENSE
#define SUPPLY_SENSE 1
#endif
#ifndef SUPPLY_DIVIDER_R1_OHM
#define SUPPLY_DIVIDER_R1_OHM 68000L
#endif
#ifndef SUPPLY_DIVIDER_R2_OHM
#define SUPPLY_DIVIDER_R2_OHM 10000L
#endif
/* One-point calibration: the true supply over what the board reads, x 10^6 (1000000: none).
 * Takes out the reference's spread (2.4 ... 2.8 V) and the resistors' tolerance. */
#ifndef SUPPLY_CAL_PPM
#define SUPPLY_CAL_PPM 1000000L
#endif
/* The supply the loop gains were tuned at: PWM duty is scaled by nominal / measured. */
#ifndef SUPPLY_NOMINAL_MV
#define SUPPLY_NOMINAL_MV 12000
#endif
/* UNDERVOLTAGE below this (filtered, for 0.1 s), cleared above it + the hysteresis (for 0.1 s).
 * 9.9 V: a 3S lithium pack at 3.3 V a cell; a 4S pack wants 13200. */
#ifndef UNDERVOLTAGE_MV
#define UNDERVOLTAGE_MV 9900
#endif
#ifndef UNDERVOLTAGE_HYSTERESIS_MV
#define UNDERVOLTAGE_HYSTERESIS_MV 500
#endif
#define UNDERVOLTAGE_TICKS 25
/* Readings before the filtered supply counts (the reference settles after a switch). */
#define SUPPLY_SETTLE_TICKS 8
/* The duty scale is kept in [1/2, 2]: a reading far off (a loose divider) cannot make it wild. */
#define SUPPLY_SCALE_MIN 0.5f
#define SUPPLY_SCALE_MAX 2.0f
/* The ADC: internal 2.56 V reference, 10 bits; microvolts of supply per count. */
#define SUPPLY_ADC_REF_MV 2560L
#define SUPPLY_UV_PER_COUNT                                                                   \
    ((SUPPLY_ADC_REF_MV * (SUPPLY_DIVIDER_R1_OHM + SUPPLY_DIVIDER_R2_OHM) /                  \
      SUPPLY_DIVIDER_R2_OHM * 1000L / 1024L) * (SUPPLY_CAL_PPM / 1000L) / 1000L)

/* --- IMU (docs/firmware.md "IMU"): an LSM6DSO/LSM6DSOX on the SPI pins, CS on D53 ---------
 * IMU_SPI 0 builds without the driver (the board then reports no part, as it does when the probe
 * at power-up finds none). The part runs at 416 Hz, gyro +-500 dps (17.50 mdps/LSB), accel
 * +-4 g (0.122 mg/LSB); the board reads it at every control tick and sums the z rate. */
#ifndef IMU_SPI
#define IMU_SPI 1
#endif
#define IMU_PERIOD_MS 10 /* one IMU_REPORT per 10 ms (v1.3) */
#define IMU_PART_LSM6DSO 1
/* 17.50 mdps = 305.433 urad/s; 0.122 mg = 1196.4 um/s^2 (datasheet sensitivities, typical) */
#define GYRO_LSB_NRAD_S 305433uL
#define ACCEL_LSB_UM_S2 1196uL

/* --- test builds ----------------------------------------------------------------------------
 * DEBUG_HANG_TYPE (undefined in a normal build): a received frame of this type (e.g. 0x7E) makes
 * the main loop hang, so a harness can check that the hardware watchdog resets the board. */

/* --- firmware identity ------------------------------------------------------------------------ */
#define FIRMWARE_MAJOR 1
#define FIRMWARE_MINOR 3
#define PROTOCOL_VERSION 1
#define PROTOCOL_MINOR 3 /* highest minor version spoken */

#if N_WHEELS != 3
#error "protocol v1 carries exactly three wheels"
#endif
#if DECODING_FACTOR != 4
#error "only x4 decoding is implemented (any-edge interrupts on A and B)"
#endif
#if COUNTER_BITS != 32 && COUNTER_BITS != 16
#error "COUNTER_BITS must be 16 or 32"
#endif
#if GEAR_RATIO_MILLI < 1 || GEAR_RATIO_MILLI > 65535
#error "GEAR_RATIO_MILLI must fit the u16 of HELLO_ACK v1.1"
#endif

#endif
