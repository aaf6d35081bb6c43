"""The accelerometer bridge of the gyro-aided odometry: it keeps the wheels' translation while
both agree, takes the accelerometer's prediction through a translation the wheels make up, ends
on time, and changes nothing where it cannot work (no accelerometer, no still period, off)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.accel_bridge import AccelBridge, AccelBridgeConfig
from omni_base.gyro import GRAVITY_M_S2, GyroReading, ImuMounting, ImuSample
from omni_base.gyro_odometry import GYRO, GyroOdometry, GyroOdometryConfig
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.odometry import WheelOdometry
from omni_base.sim.imu_model import SimulatedImu, SimulatedImuConfig

GEOMETRY = BaseGeometry()
DT = 0.02
STAND_S = 1.0


def odometry(bridge: AccelBridgeConfig | None = None) -> GyroOdometry:
    config = GyroOdometryConfig(heading_source=GYRO)
    if bridge is not None:
        config = GyroOdometryConfig(heading_source=GYRO, accel_bridge=bridge)
    return GyroOdometry(GEOMETRY, config=config)


def run(body_velocity, wheel_velocity, seconds: float, bridge=None, accel=True, noise=True):
    """The base stands STAND_S, then moves at ``body_velocity(t)`` (world x, y in m/s, no turn,
    linear within each step) while its wheels report ``wheel_velocity(t)``; the part of the
    simulators measures the body.
    Returns (log of AidedEstimate, true positions)."""
    aided = odometry(bridge)
    wheels = WheelOdometry(GEOMETRY)
    part = SimulatedImu(SimulatedImuConfig(seed=3, noise=noise))
    x = y = 0.0
    angles = [0.0, 0.0, 0.0]
    part.sample(0.0, Pose2D(0.0, 0.0, 0.0))
    log, truth = [], []

    def after_stand(f, t: float) -> tuple[float, float]:
        return f(t) if t >= STAND_S else (0.0, 0.0)

    for k in range(round((STAND_S + seconds) / DT) + 1):
        t = k * DT
        if k:
            # The velocities are lines over each step: the trapezoid is the exact travel.
            (v0x, v0y), (v1x, v1y) = (
                after_stand(body_velocity, t - DT),
                after_stand(body_velocity, t),
            )
            (w0x, w0y), (w1x, w1y) = (
                after_stand(wheel_velocity, t - DT),
                after_stand(wheel_velocity, t),
            )
            x, y = x + 0.5 * (v0x + v1x) * DT, y + 0.5 * (v0y + v1y) * DT
            speeds = GEOMETRY.wheel_speeds_from_body(0.5 * (w0x + w1x), 0.5 * (w0y + w1y), 0.0)
            angles = [a + w * DT for a, w in zip(angles, speeds)]
            sample = part.sample(t, Pose2D(x, y, 0.0), Velocity2D(v1x, v1y, 0.0))
            aided.add_imu(sample if accel else sample._replace(linear_acceleration_m_s2=None))
        moving = t - DT >= STAND_S and k > 0
        log.append(aided.update(wheels.update_wheel_angles(t, angles), commanded=moving))
        truth.append((x, y))
    return log, truth


def ramp(t: float) -> tuple[float, float]:
    """0 → 0.4 m/s along x in 1 s, then held: a hard but clean start."""
    return (min(0.4 * (t - STAND_S), 0.4), 0.0)


def test_while_the_wheels_tell_the_truth_the_translation_is_theirs():
    log, truth = run(ramp, ramp, 3.0)
    bridged = sum(out.bridged for out in log)
    assert bridged <= 0.01 * len(log)  # false alarms of the 4σ gate: rare and harmless
    end = log[-1].odometry.pose
    assert math.hypot(end.x - truth[-1][0], end.y - truth[-1][1]) < 2e-3
    # A perfect part never disagrees: the translation is the wheels', to the last bit.
    exact, _ = run(ramp, ramp, 3.0, noise=False)
    plain, _ = run(ramp, ramp, 3.0, bridge=AccelBridgeConfig(max_bridge_s=0.0), noise=False)
    assert not any(out.bridged for out in exact)
    assert [o.odometry.pose for o in exact] == [o.odometry.pose for o in plain]


@settings(max_examples=25, deadline=None)
@given(
    accel=st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0)),
    turn_at_s=st.floats(0.2, 1.2),
)
def test_a_perfect_part_on_wheels_that_do_not_slip_never_opens_a_bridge(accel, turn_at_s):
    """Any hard start along any direction, reversed at any moment (up to 2 m/s² per axis, the
    wheels' counts quantized as the encoders count them): the gate never rejects the wheels."""

    def velocity(t: float) -> tuple[float, float]:
        s = t - STAND_S
        ramp = s if s < turn_at_s else 2.0 * turn_at_s - s  # up, then back down through zero
        return (accel[0] * ramp, accel[1] * ramp)

    log, truth = run(velocity, velocity, 1.5, noise=False)
    assert not any(out.bridged for out in log)
    end = log[-1].odometry.pose
    assert math.hypot(end.x - truth[-1][0], end.y - truth[-1][1]) < 2e-3


def test_a_translation_the_wheels_make_up_is_bridged_by_the_accelerometer():
    """All three rims spin as if the base went 0.3 m/s along y for 0.5 s, while it stands:
    no yaw residual, so the gyro's slip detector cannot see it; the accelerometer can."""

    def skid(t: float) -> tuple[float, float]:
        return (0.0, 0.3) if STAND_S + 0.5 <= t < STAND_S + 1.0 else (0.0, 0.0)

    log, _ = run(lambda t: (0.0, 0.0), skid, 2.0)
    assert all(out.slip is None for out in log)  # invisible to the gyro
    end = log[-1].odometry.pose
    # 400 µg/√Hz integrated twice over the bridge's 0.6 s, the offset learnt in 0.75 s: ~1 mm.
    assert math.hypot(end.x, end.y) < 5e-3
    assert sum(out.bridged for out in log) == pytest.approx(30, abs=3)  # 0.5 s + rejoin_s
    blind, _ = run(lambda t: (0.0, 0.0), skid, 2.0, accel=False)
    assert blind[-1].odometry.pose.y == pytest.approx(0.15, abs=1e-3)  # 0.3 m/s × 0.5 s
    off, _ = run(lambda t: (0.0, 0.0), skid, 2.0, bridge=AccelBridgeConfig(max_bridge_s=0.0))
    assert off[-1].odometry.pose.y == pytest.approx(0.15, abs=1e-3)
    assert not any(out.bridged for out in blind + off)


def test_a_bridge_ends_after_max_bridge_s_and_the_same_disagreement_opens_no_other():
    def forever(t: float) -> tuple[float, float]:
        return (0.0, 0.3) if t >= STAND_S + 0.5 else (0.0, 0.0)

    config = AccelBridgeConfig(max_bridge_s=0.5)
    aided_log, _ = run(lambda t: (0.0, 0.0), forever, 3.0, bridge=config)
    flags = [out.bridged for out in aided_log]
    assert sum(flags) == pytest.approx(25, abs=2)  # 0.5 s, once
    first = flags.index(True)
    assert not any(flags[first + 30 :])
    # After it the wheels are taken again: 0.3 m/s over what is left of the 2.5 s.
    assert aided_log[-1].odometry.pose.y == pytest.approx(0.3 * 2.0, abs=0.02)


def test_without_a_still_period_the_offset_is_unknown_and_nothing_is_bridged():
    aided = odometry()
    wheels = WheelOdometry(GEOMETRY)
    angles = [0.0, 0.0, 0.0]
    for k in range(200):
        t = k * DT
        if k:
            aided.add_imu(ImuSample(t, 0.0, linear_acceleration_m_s2=(3.0, 0.0, GRAVITY_M_S2)))
            angles = [a + w * DT for a, w in zip(angles, (1.0, -1.0, 0.0))]
        out = aided.update(wheels.update_wheel_angles(t, angles), commanded=True)
        assert not out.bridged
    assert not aided.bridge.ready


@settings(max_examples=60, deadline=None)
@given(
    xy=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)),
    yaw=st.floats(-math.pi, math.pi),
    rate=st.floats(-6.0, 6.0),
    alpha=st.floats(-20.0, 20.0),
)
def test_the_lever_arm_of_an_off_centre_imu_is_no_translation(xy, yaw, rate, alpha):
    """A base turning in place, its IMU anywhere on the plate, yawed any way: the
    accelerometer reads α×r + ω×(ω×r), which the bridge removes (noise-free, to 1e-9)."""
    mounting = ImuMounting((xy[0], xy[1], 0.03), yaw)
    bridge = AccelBridge(AccelBridgeConfig(mounting=mounting), 1e-8)
    c, s = math.cos(yaw), math.sin(yaw)
    rx, ry = xy
    w0 = rate
    for k in range(3):
        t, w = k * DT, w0 + alpha * k * DT
        bx, by = -alpha * ry - w * w * rx, alpha * rx - w * w * ry  # base_link
        reading = GyroReading(
            t, w, 0.0, 0.0, 0.0, (c * bx + s * by, -s * bx + c * by, GRAVITY_M_S2), False, False
        )
        bridge.add(reading, base_still=False)
    assert len(bridge._samples) == 2
    for sample in bridge._samples:
        assert (sample.ax, sample.ay) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match="max_bridge_s"):
        AccelBridgeConfig(max_bridge_s=-1.0)
    with pytest.raises(ValueError, match="gate_sigmas"):
        AccelBridgeConfig(gate_sigmas=0.0)
    with pytest.raises(ValueError, match="min_still_samples"):
        AccelBridgeConfig(min_still_samples=0)
    with pytest.raises(TypeError, match="mounting"):
        AccelBridgeConfig(mounting=(0.0, 0.0, 0.0))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="accel_bridge"):
        GyroOdometryConfig(accel_bridge=2.0)  # type: ignore[arg-type]
