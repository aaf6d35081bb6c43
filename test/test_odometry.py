"""Tests for omni_base.odometry: encoder config, counter unwrapping, dead reckoning, velocity."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.angles import angle_difference
from omni_base.kinematics import BaseGeometry, Pose2D, integrate_body_twist
from omni_base.odometry import (
    CounterUnwrapper,
    EncoderConfig,
    OdometryEstimate,
    WheelOdometry,
)

GEOMETRY = BaseGeometry(wheel_radius_m=0.05, base_radius_m=0.23)
DETERMINISTIC = settings(derandomize=True, max_examples=60, deadline=None)

speeds_m_s = st.floats(-1.5, 1.5, allow_nan=False)
rates_rad_s = st.floats(-3.0, 3.0, allow_nan=False)
headings = st.floats(-10.0, 10.0, allow_nan=False)


# --- EncoderConfig ------------------------------------------------------------------------------
def test_encoder_defaults_are_the_paper_encoder_with_quadrature() -> None:
    enc = EncoderConfig()
    assert (enc.ppr, enc.decoding_factor, enc.gear_ratio, enc.counter_bits) == (300, 4, 1.0, 32)
    assert enc.counts_per_wheel_rev == 1200
    assert EncoderConfig(gear_ratio=14.0).counts_per_wheel_rev == 300 * 4 * 14


@pytest.mark.parametrize(
    "kwargs",
    [
        {"ppr": 0},
        {"ppr": -5},
        {"ppr": 300.5},
        {"ppr": True},
        {"decoding_factor": 3},
        {"decoding_factor": 0},
        {"gear_ratio": 0.0},
        {"gear_ratio": -2.0},
        {"gear_ratio": math.inf},
        {"gear_ratio": math.nan},
        {"counter_bits": 8},
        {"counter_bits": 31},
    ],
)
def test_encoder_config_rejects_invalid(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        EncoderConfig(**kwargs)


def test_encoder_counts_are_floor_and_wrap_unsigned() -> None:
    enc = EncoderConfig(counter_bits=16)
    step = 2 * math.pi / 1200
    assert enc.counts_from_wheel_angle(10.4 * step) == 10
    assert enc.counts_from_wheel_angle(-0.4 * step) == -1  # edges at fixed positions: floor
    assert enc.wrap_count(-1) == 65535
    assert enc.wrap_count(65536 + 7) == 7
    assert enc.wheel_angle_from_counts(1200) == pytest.approx(2 * math.pi, abs=1e-15)


# --- CounterUnwrapper ---------------------------------------------------------------------------
def test_unwrapper_first_reading_is_origin_and_reset_keeps_count() -> None:
    u = CounterUnwrapper(16)
    assert not u.has_origin
    assert u.update(40000) == 0
    assert u.update(40010) == 10
    u.reset()  # board reboot: counter restarts at 0
    assert u.update(0) == 10  # no jump across the reboot
    assert u.update(65535) == 9  # 0 → 65535 on 16 bits is one count backwards


def test_unwrapper_rejects_out_of_range_and_non_integers() -> None:
    u = CounterUnwrapper(16)
    with pytest.raises(ValueError):
        u.update(65536)
    with pytest.raises(ValueError):
        u.update(-32769)
    with pytest.raises(TypeError):
        u.update(1.5)
    assert u.update(12.0) == 0  # a whole float is accepted
    with pytest.raises(ValueError):
        CounterUnwrapper(12)


@pytest.mark.parametrize("bits", [16, 32])
@DETERMINISTIC
@given(data=st.data())
def test_counter_wrap_leaves_no_jump(bits: int, data: st.DataObject) -> None:
    modulus, half = 1 << bits, 1 << (bits - 1)
    start = data.draw(st.integers(modulus - 5000, modulus - 1), label="start")
    increments = data.draw(
        st.lists(st.integers(-(half - 1), half - 1), min_size=1, max_size=40), label="increments"
    )
    signed = data.draw(st.booleans(), label="signed raw")
    unsigned_u, u = CounterUnwrapper(bits), CounterUnwrapper(bits)
    to_raw = (lambda c: c - modulus if c >= half else c) if signed else (lambda c: c)
    assert u.update(to_raw(start % modulus)) == 0
    assert unsigned_u.update(start % modulus) == 0
    total = 0
    for inc in increments:
        total += inc
        raw = (start + total) % modulus
        # Exact integer arithmetic: the cumulative count equals the sum of increments.
        assert u.update(to_raw(raw)) == total
        assert unsigned_u.update(raw) == total
    assert u.count == total


# --- WheelOdometry: dead reckoning --------------------------------------------------------------
@DETERMINISTIC
@given(
    vx=speeds_m_s,
    vy=speeds_m_s,
    wz=rates_rad_s,
    theta0=headings,
    dt_s=st.floats(0.005, 0.1),
    steps=st.integers(1, 200),
)
def test_held_twist_odometry_equals_exact_arc(
    vx: float, vy: float, wz: float, theta0: float, dt_s: float, steps: int
) -> None:
    start = Pose2D(1.0, -2.0, theta0)
    odom = WheelOdometry(GEOMETRY, EncoderConfig(), pose=start)
    speeds = GEOMETRY.wheel_speeds_from_body(vx, vy, wz)
    for k in range(steps + 1):
        t = k * dt_s
        estimate = odom.update_wheel_angles(t, [w * t for w in speeds])
    expected = integrate_body_twist(start, vx, vy, wz, steps * dt_s)
    tol = 1e-9  # metres / radians; the arithmetic error is ~1e-13 here
    assert abs(estimate.pose.x - expected.x) < tol, (estimate.pose, expected)
    assert abs(estimate.pose.y - expected.y) < tol, (estimate.pose, expected)
    assert abs(angle_difference(estimate.pose.theta, expected.theta)) < tol
    assert abs(odom.pose_unwrapped.theta - expected.theta) < tol
    assert -math.pi < estimate.pose.theta <= math.pi


def test_counts_with_gear_and_reversed_motor_give_back_the_motion() -> None:
    geometry = BaseGeometry(wheel_signs=(1, -1, 1))
    enc = EncoderConfig(gear_ratio=19.0, counter_bits=16)
    odom = WheelOdometry(geometry, enc, velocity_window_s=0.1)
    vx, vy, wz = 0.2, -0.1, 0.5
    speeds = geometry.wheel_speeds_from_body(vx, vy, wz)
    t_end, dt = 4.0, 0.02
    for k in range(round(t_end / dt) + 1):
        t = k * dt
        # Counter zeroed at 0, wrapped to 16 bits (19:1 gear: the fastest wheel wraps).
        raw = [enc.wrap_count(enc.counts_from_wheel_angle(w * t)) for w in speeds]
        estimate = odom.update(t, raw)
    expected = integrate_body_twist(Pose2D(0, 0, 0), vx, vy, wz, t_end)
    # 22800 counts/rev: one count of each wheel is ~14 µm of rim, well inside 1e-4 m.
    assert math.dist(estimate.pose[:2], expected[:2]) < 1e-4, (estimate.pose, expected)
    assert abs(angle_difference(estimate.pose.theta, expected.theta)) < 1e-3
    assert estimate.body_twist == pytest.approx((vx, vy, wz), abs=2e-3)


def test_reset_sets_pose_and_keeps_counter_origin() -> None:
    odom = WheelOdometry(GEOMETRY)
    odom.update(0.0, [1000, 2000, 3000])
    odom.update(0.02, [1100, 2100, 3100])
    odom.reset(Pose2D(5.0, 6.0, 7.0))
    assert odom.pose == Pose2D(5.0, 6.0, angle_difference(7.0, 0.0))
    estimate = odom.update(0.04, [1100, 2100, 3100])  # no motion since the reset
    assert estimate.pose[:2] == (5.0, 6.0)
    assert estimate.pose.theta == pytest.approx(7.0 - 2 * math.pi, abs=1e-12)
    # The wheel angles still count from the first reading, not from the reset.
    assert estimate.wheel_angles_rad[0] == pytest.approx(100 * 2 * math.pi / 1200, abs=1e-12)


def test_rebase_counters_after_board_reboot_has_no_jump() -> None:
    odom = WheelOdometry(GEOMETRY)
    odom.update(0.0, [500, 500, 500])
    before = odom.update(0.02, [620, 620, 620])  # pure rotation
    odom.rebase_counters()
    after = odom.update(0.04, [0, 0, 0])  # the board restarted at 0
    assert after.pose == before.pose
    assert after.wheel_angles_rad == before.wheel_angles_rad
    later = odom.update(0.06, [120, 120, 120])
    assert later.pose.theta == pytest.approx(2 * before.pose.theta, abs=1e-12)


def test_non_increasing_time_raises_and_leaves_state_intact() -> None:
    odom = WheelOdometry(GEOMETRY)
    odom.update(1.0, [0, 0, 0])
    good = odom.update(1.02, [10, 20, 30])
    for bad_t in (1.02, 1.0, math.nan):
        with pytest.raises(ValueError, match="t_s"):
            odom.update(bad_t, [99999, 99999, 99999])
    assert odom.estimate == good
    with pytest.raises(ValueError):
        odom.update(1.04, [10, 20])  # wrong wheel count
    with pytest.raises(ValueError):
        odom.update(1.04, [10, 20, 1 << 32])  # out of a 32-bit counter's range
    # Nothing was half-applied: the next good reading continues smoothly.
    assert odom.update(1.04, [10, 20, 30]).pose == good.pose


def test_first_update_is_reference_only() -> None:
    odom = WheelOdometry(GEOMETRY, pose=Pose2D(1.0, 2.0, 0.5))
    estimate = odom.update(3.0, [123456, 7, 4294967295])
    assert isinstance(estimate, OdometryEstimate)
    assert estimate.pose == Pose2D(1.0, 2.0, 0.5)
    assert estimate.wheel_speeds_rad_s == (0.0, 0.0, 0.0)
    assert estimate.body_twist == (0.0, 0.0, 0.0)
    assert estimate.wheel_angles_rad == (0.0, 0.0, 0.0)


# --- WheelOdometry: windowed velocity -----------------------------------------------------------
@DETERMINISTIC
@given(
    speed=st.floats(-30.0, 30.0, allow_nan=False),
    window_s=st.sampled_from([0.0, 0.05, 0.1, 0.3]),
    gaps=st.lists(st.floats(0.001, 0.05), min_size=2, max_size=60),
)
def test_windowed_velocity_of_constant_speed_is_that_speed(
    speed: float, window_s: float, gaps: list[float]
) -> None:
    odom = WheelOdometry(GEOMETRY, velocity_window_s=window_s)
    speeds = (speed, -0.5 * speed, 0.25 * speed)
    t = 100.0
    odom.update_wheel_angles(t, [0.0, 0.0, 0.0])
    for gap in gaps:
        t += gap
        estimate = odom.update_wheel_angles(t, [w * (t - 100.0) for w in speeds])
    # Irregular sample times; relative error of a difference quotient ~1e-12 at t ≈ 100 s.
    assert estimate.wheel_speeds_rad_s == pytest.approx(speeds, rel=1e-9, abs=1e-9)
    assert estimate.body_twist == pytest.approx(
        GEOMETRY.body_twist_from_wheels(speeds), rel=1e-9, abs=1e-9
    )


@DETERMINISTIC
@given(speed=st.floats(0.5, 30.0), phase=st.floats(0.0, 1.0))
def test_windowed_velocity_from_counts_is_within_one_count_per_window(
    speed: float, phase: float
) -> None:
    enc = EncoderConfig()  # 300 ppr × 4 = 1200 counts/rev
    window_s, rate_hz = 0.1, 50.0
    odom = WheelOdometry(GEOMETRY, enc, velocity_window_s=window_s)
    offset = phase * enc.radians_per_count
    for k in range(26):
        t = k / rate_hz
        angle = offset + speed * t
        estimate = odom.update(t, [enc.wrap_count(enc.counts_from_wheel_angle(angle))] * 3)
    # Two floors differ from the true angles by < 1 count in total over the 0.1 s window:
    # |error| < 2π/1200/0.1 ≈ 0.052 rad/s. A single 20 ms interval would be 5× coarser.
    bound = enc.radians_per_count / window_s
    for measured in estimate.wheel_speeds_rad_s:
        assert abs(measured - speed) < bound, (measured, speed, bound)


def test_window_spans_five_intervals_at_50_hz() -> None:
    odom = WheelOdometry(GEOMETRY, velocity_window_s=0.1)
    angles = [0.0, 0.0, 0.0]
    for k in range(10):
        t = 1.7e9 + k * 0.02  # wall-clock magnitude stamps: float jitter at the window edge
        angles[0] = 1.0 if k >= 8 else 0.0  # one jump between samples 7 and 8
        estimate = odom.update_wheel_angles(t, angles)
    # Window (0.1 s) back from sample 9 reaches sample 4: the jump is spread over 5 intervals.
    assert estimate.wheel_speeds_rad_s[0] == pytest.approx(1.0 / 0.1, rel=1e-5)


def test_invalid_construction() -> None:
    with pytest.raises(ValueError):
        WheelOdometry(GEOMETRY, velocity_window_s=-0.1)
    with pytest.raises(TypeError):
        WheelOdometry(GEOMETRY, encoder="300ppr")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        WheelOdometry(GEOMETRY, pose=Pose2D(math.nan, 0.0, 0.0))
    with pytest.raises(ValueError):
        WheelOdometry(GEOMETRY).update_wheel_angles(0.0, [0.0, math.inf, 0.0])


# --- WheelOdometry: speeds timed by the hardware's latch clock ----------------------------------
@DETERMINISTIC
@given(
    speed=st.floats(0.5, 30.0),
    phase=st.floats(0.0, 1.0),
    delays_s=st.lists(st.floats(0.0, 0.03), min_size=40, max_size=40),
)
def test_speeds_timed_by_latch_times_ignore_how_late_the_host_dated_each_sample(
    speed: float, phase: float, delays_s: list[float]
) -> None:
    """Host stamps jittered by a transport delay that comes and goes change no speed: the window
    and its duration are taken on the latch clock, where a constant speed is within one count of
    the truth over the window."""
    enc = EncoderConfig()
    period_us = 10_000
    timed = WheelOdometry(GEOMETRY, enc, velocity_window_s=0.1)
    exact = WheelOdometry(GEOMETRY, enc, velocity_window_s=0.1)
    offset = phase * enc.radians_per_count
    t_host = 0.0
    for k, delay in enumerate(delays_s):
        latch_us = 3_000_000_000 + k * period_us  # any origin, beyond the u32 range
        t_latch = k * period_us * 1e-6
        count = enc.wrap_count(enc.counts_from_wheel_angle(offset + speed * t_latch))
        t_host = max(t_latch + delay, t_host + 1e-6)  # dated on receipt; never backwards
        jittered = timed.update(t_host, [count, 0, count], latch_us)
        reference = exact.update(100.0 + t_latch, [count, 0, count], latch_us)
    assert jittered.wheel_speeds_rad_s == reference.wheel_speeds_rad_s
    assert jittered.pose == reference.pose
    assert jittered.t_s == t_host  # the stamp is still the host's
    assert abs(jittered.wheel_speeds_rad_s[0] - speed) < enc.radians_per_count / 0.1


def test_latch_times_must_increase_and_be_integers_and_a_bad_one_changes_nothing() -> None:
    odom = WheelOdometry(GEOMETRY)
    odom.update(1.0, [0, 0, 0], 5_000)
    good = odom.update(1.01, [12, 12, 12], 15_000)
    for bad in (15_000, 14_999):
        with pytest.raises(ValueError, match="latch"):
            odom.update(1.02, [99, 99, 99], bad)
    for bad in (25_000.0, True, "25000"):
        with pytest.raises(TypeError, match="latch_us"):
            odom.update(1.02, [99, 99, 99], bad)  # type: ignore[arg-type]
    assert odom.estimate == good
    later = odom.update(1.03, [24, 24, 24], 25_000)
    assert later.wheel_speeds_rad_s == pytest.approx(
        [24 * odom.encoder.radians_per_count / 0.02] * 3
    )


def test_a_reboot_restarts_the_latch_clock_without_a_bad_speed() -> None:
    """After ``rebase_counters`` the board's clock starts again near 0: the old latch times are
    forgotten (timed by t_s meanwhile), never differenced against the new ones."""
    enc = EncoderConfig()
    k = enc.radians_per_count
    odom = WheelOdometry(GEOMETRY, enc, velocity_window_s=0.05)
    for i in range(10):  # 100 counts/s for 0.09 s
        odom.update(0.01 * i, [i, i, i], 9_000_000 + 10_000 * i)
    odom.rebase_counters()
    for i in range(10):  # the counters restart at 0 too: the count of the reboot is lost
        estimate = odom.update(0.1 + 0.01 * i, [i, i, i], 2_000 + 10_000 * i)
        speed = estimate.wheel_speeds_rad_s[0]
        if i >= 6:  # the window holds only samples of the new clock
            assert speed == pytest.approx(100 * k, rel=1e-12)
        else:  # across the reboot, timed by t_s: the lost count shows, nothing worse
            assert 80 * k - 1e-12 <= speed <= 100 * k + 1e-12
