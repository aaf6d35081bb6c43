/* A tiny assertion framework for the host unit tests: CHECK macros count and report failures
 * (file:line, the expression and the values) and the run goes on; main() runs every test listed
 * in TEST_LIST and exits non-zero if any check failed. */
#ifndef OMNI_CHECK_H
#define OMNI_CHECK_H

#include <math.h>
#include <stdio.h>

extern unsigned long check_count;
extern unsigned long check_failures;
extern const char *check_context; /* printed with a failure: which vector, which step */

void check_fail(const char *file, int line, const char *what);

#define CHECK(cond)                                    \
    do {                                               \
        check_count++;                                 \
        if (!(cond))                                   \
            check_fail(__FILE__, __LINE__, #cond);     \
    } while (0)

#define CHECK_EQ(a, b)                                                                       \
    do {                                                                                     \
        long long check_a_ = (long long)(a), check_b_ = (long long)(b);                      \
        check_count++;                                                                       \
        if (check_a_ != check_b_) {                                                          \
            char check_msg_[256];                                                            \
            snprintf(check_msg_, sizeof check_msg_, "%s == %s (%lld != %lld)", #a, #b,       \
                     check_a_, check_b_);                                                    \
            check_fail(__FILE__, __LINE__, check_msg_);                                      \
        }                                                                                    \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                                \
    do {                                                                                     \
        double check_a_ = (double)(a), check_b_ = (double)(b);                               \
        check_count++;                                                                       \
        if (!(fabs(check_a_ - check_b_) <= (tol))) {                                         \
            char check_msg_[256];                                                            \
            snprintf(check_msg_, sizeof check_msg_, "%s ~ %s (%.9g vs %.9g, tol %g)", #a, #b, \
                     check_a_, check_b_, (double)(tol));                                     \
            check_fail(__FILE__, __LINE__, check_msg_);                                      \
        }                                                                                    \
    } while (0)

/* Every test function, in run order. */
#define TEST_LIST(X)                          \
    X(test_crc_check_value)                   \
    X(test_example_frames_crc_and_encode)     \
    X(test_example_frames_parse)              \
    X(test_host_to_board_frames_decode)       \
    X(test_board_to_host_frames_encode)       \
    X(test_resync_streams)                    \
    X(test_board_rx_error_streams)            \
    X(test_parser_split_at_every_byte)        \
    X(test_parser_resync_cases)               \
    X(test_parser_timeout_boundary_and_wrap)  \
    X(test_parser_fast_path_is_feed)          \
    X(test_quadrature_all_transitions)        \
    X(test_quadrature_cycles)                 \
    X(test_velocity_loop_vectors)             \
    X(test_velocity_loop_bit_compares_exact)  \
    X(test_velocity_loop_gains_from_wire)     \
    X(test_boot_id)                           \
    X(test_board_power_up)                    \
    X(test_board_not_configured)              \
    X(test_board_hello_v1_0)                  \
    X(test_board_hello_v1_1_and_gains)        \
    X(test_board_hello_refused)               \
    X(test_board_hello_clamps)                \
    X(test_board_velocity_and_clamp)          \
    X(test_board_watchdog)                    \
    X(test_board_stop_and_heartbeat)          \
    X(test_board_rx_errors_flag)              \
    X(test_board_rx_error_count_saturates)    \
    X(test_board_set_gains)                   \
    X(test_board_reports)                     \
    X(test_board_control_loop)                \
    X(test_board_saturation_and_stall)        \
    X(test_board_tx_back_pressure)            \
    X(test_board_replies_first_none_dropped)  \
    X(test_board_reply_queue_overflow_is_an_rx_error) \
    X(test_board_lost_bytes_are_rx_errors)    \
    X(test_board_late_bytes_keep_board_time_monotonic) \
    X(test_board_time_wrap)                   \
    X(test_board_estop)                       \
    X(test_board_driver_fault)                \
    X(test_board_supply)                      \
    X(test_lsm6dso_driver)                    \
    X(test_board_imu)

#define DECLARE_TEST(name) void name(void);
TEST_LIST(DECLARE_TEST)

#endif
