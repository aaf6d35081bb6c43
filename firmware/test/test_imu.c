/* The IMU on the board, on the host: the LSM6DSO driver against a register fake of the part
 * (the harness's model, firmware/sim/sim_imu.c, is the one it meets in simavr), and the
 * board's sum of the z rate, its IMU_REPORT and its HELLO_ACK v1.3. */
#include <string.h>

#include "board.h"
#include "check.h"
#include "lsm6dso.h"
#include "messages.h"

/* --- a register fake: address byte, then auto-increment (IF_INC) -------------------------- */
static uint8_t regs[128];
static bool part_on;
static unsigned bursts;

static void fake_xfer(uint8_t *buf, uint8_t n)
{
    if (!part_on) {
        memset(buf, 0xFF, n); /* MISO pulled up */
        return;
    }
    uint8_t addr = (uint8_t)(buf[0] & 0x7Fu);
    bool read = (buf[0] & 0x80u) != 0;
    buf[0] = 0;
    for (uint8_t i = 1; i < n; i++, addr = (uint8_t)((addr + 1u) & 0x7Fu)) {
        if (read)
            buf[i] = regs[addr];
        else
            regs[addr] = buf[i];
    }
    if (read && n > 2)
        bursts++;
}

static void put16(uint8_t reg, int16_t v)
{
    regs[reg] = (uint8_t)((uint16_t)v & 0xFFu);
    regs[reg + 1] = (uint8_t)((uint16_t)v >> 8);
}

void test_lsm6dso_driver(void)
{
    lsm6dso_t imu;
    memset(regs, 0, sizeof regs);
    part_on = false;
    CHECK(!lsm6dso_probe(&imu, fake_xfer)); /* nothing answers: no part */
    int16_t g[3] = {0}, a[3] = {0};
    CHECK(!lsm6dso_read(&imu, g, a));
    part_on = true;
    regs[LSM6DSO_WHO_AM_I] = 0x69; /* another ST part (LSM6DS3): not this one */
    CHECK(!lsm6dso_probe(&imu, fake_xfer));
    regs[LSM6DSO_WHO_AM_I] = LSM6DSO_WHO_AM_I_VALUE;
    CHECK(lsm6dso_probe(&imu, fake_xfer));
    CHECK_EQ(regs[LSM6DSO_CTRL1_XL], 0x68); /* 416 Hz, +-4 g */
    CHECK_EQ(regs[LSM6DSO_CTRL2_G], 0x64);  /* 416 Hz, +-500 dps */
    CHECK_EQ(regs[LSM6DSO_CTRL3_C], 0x44);  /* BDU, IF_INC */
    const int16_t want[6] = {-3, 7, -32768, 1000, -2000, 8196};
    for (int i = 0; i < 6; i++)
        put16((uint8_t)(LSM6DSO_OUTX_L_G + 2u * (unsigned)i), want[i]);
    regs[LSM6DSO_STATUS_REG] = 0x03;
    CHECK(lsm6dso_read(&imu, g, a));
    for (int i = 0; i < 3; i++) {
        CHECK_EQ(g[i], want[i]);
        CHECK_EQ(a[i], want[3 + i]);
    }
    part_on = false; /* unplugged: the read fails, the outputs stay */
    CHECK(!lsm6dso_read(&imu, g, a));
    CHECK_EQ(g[2], -32768);
}

/* --- the board's side ----------------------------------------------------------------------- */
static uint8_t last_type, last_payload[FRAME_MAX_PAYLOAD], last_len;
static unsigned imu_reports;
static uint8_t ack_len, ack_part, imu_payload[IMU_REPORT_SIZE];
static bool tx(void *ctx, const uint8_t *frame, uint8_t length)
{
    (void)ctx;
    (void)length;
    last_type = frame[4];
    last_len = frame[3];
    memcpy(last_payload, frame + 6, frame[3]);
    if (last_type == MSG_IMU_REPORT) {
        imu_reports++;
        memcpy(imu_payload, frame + 6, IMU_REPORT_SIZE);
    }
    if (last_type == MSG_HELLO_ACK) {
        ack_len = last_len;
        ack_part = last_len >= HELLO_ACK_V1_3_SIZE ? last_payload[28] : 0u;
    }
    return true;
}

static int16_t accel_of(uint8_t offset)
{
    return (int16_t)(uint16_t)(imu_payload[offset] | (uint16_t)(imu_payload[offset + 1u] << 8));
}

static uint16_t room(void *ctx)
{
    (void)ctx;
    return 1000;
}

static void hello(board_t *b, uint32_t now_us, uint8_t minor)
{
    uint8_t payload[6] = {1, 200, 0, 10, 0, minor}, frame[FRAME_MAX_SIZE];
    uint8_t n = frame_encode(frame, MSG_HELLO, 0, payload, 6);
    for (uint8_t i = 0; i < n; i++)
        board_rx_byte(b, frame[i], now_us);
}

void test_board_imu(void)
{
    static board_t b;
    uint32_t counts[3] = {0, 0, 0}, t = 0;
    board_init(&b, 0x12345678u, 0, tx, room, NULL);
    board_imu_present(&b, IMU_PART_LSM6DSO);
    hello(&b, t, 3);
    CHECK_EQ(b.minor, 3);
    CHECK_EQ(b.report_period_ms, 10); /* above the IMU floor (5 ms at 115200) */
    CHECK_EQ(ack_len, HELLO_ACK_V1_3_SIZE); /* with the part: */
    CHECK_EQ(ack_part, IMU_PART_LSM6DSO);
    board_poll(&b, t, counts);
    /* 1 s of ticks at -1000 LSB, a failed read in the middle (summed again), 1 ms polls */
    int16_t g[3] = {0, 0, -1000}, a[3] = {0, 0, 8196};
    imu_reports = 0;
    for (unsigned ms = 1; ms <= 1000; ms++) {
        t += 1000u;
        if (ms % 4u == 0u)
            board_imu_input(&b, ms != 500u, g, a, t);
        board_poll(&b, t, counts);
    }
    CHECK_EQ(b.yaw_sum, -250 * 1000);
    CHECK_EQ(b.imu_ticks, 250);
    CHECK(imu_reports >= 99 && imu_reports <= 101);
    /* the sum wraps as a u32: a host takes the signed step */
    b.yaw_sum = INT32_MAX;
    board_imu_input(&b, true, g, a, t);
    CHECK_EQ(b.yaw_sum, INT32_MAX - 1000);
    g[2] = 1000;
    b.yaw_sum = INT32_MAX - 10;
    board_imu_input(&b, true, g, a, t);
    CHECK_EQ((uint32_t)b.yaw_sum, (uint32_t)INT32_MAX + 990u);
    /* the acceleration: the mean of the readings since the previous report, to the nearest */
    board_poll(&b, t += 20000u, counts); /* a report: the sums start again */
    int16_t a1[3] = {100, -100, 8196}, a2[3] = {301, -301, 8195};
    board_imu_input(&b, true, g, a1, t += 4000u);
    board_imu_input(&b, true, g, a2, t += 4000u);
    imu_reports = 0;
    board_poll(&b, t += 20000u, counts);
    CHECK_EQ(imu_reports, 1);
    CHECK_EQ(accel_of(20), 201); /* 200.5 */
    CHECK_EQ(accel_of(22), -201);
    CHECK_EQ(accel_of(24), 8196); /* 8195.5 */
    board_poll(&b, t += 20000u, counts); /* no reading since: the latest */
    CHECK_EQ(imu_reports, 2);
    CHECK_EQ(accel_of(20), 301);
    for (unsigned k = 0; k < 300u; k++) /* no report for 300 ticks: the sums do not overflow */
        board_imu_input(&b, true, g, a2, t);
    board_poll(&b, t += 20000u, counts);
    CHECK_EQ(accel_of(22), -301);
    /* a v1.2 host: no IMU_REPORT, and the 28-byte HELLO_ACK */
    hello(&b, t, 2);
    CHECK_EQ(ack_len, HELLO_ACK_V1_2_SIZE);
    imu_reports = 0;
    for (unsigned ms = 1; ms <= 100; ms++)
        board_poll(&b, t += 1000u, counts);
    CHECK_EQ(imu_reports, 0);
    /* with the part and v1.3 the report floor is the IMU one */
    uint8_t fast[6] = {1, 200, 0, 2, 0, 3}, frame[FRAME_MAX_SIZE];
    uint8_t n = frame_encode(frame, MSG_HELLO, 1, fast, 6);
    for (uint8_t i = 0; i < n; i++)
        board_rx_byte(&b, frame[i], t);
    CHECK_EQ(b.report_period_ms, (uint16_t)REPORT_PERIOD_MS_MIN_IMU);
    CHECK_EQ(REPORT_PERIOD_MS_MIN_IMU, 5);
}
