"""Gyro-aided odometry: identities with the wheels' odometry, the offset estimate, slip episodes,
the covariance model, and what happens when the gyro is missing, saturated or restarts."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omni_base.angles import wrap_angle
from omni_base.gyro import GyroIntegrator, GyroSpec, ImuSample, OffsetFilter
from omni_base.gyro_odometry import GYRO, WHEELS, GyroOdometry, GyroOdometryConfig
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.odometry import OdometryEstimate, WheelOdometry
from omni_base.sim.imu_model import SimulatedImu, SimulatedImuConfig
from omni_base.sim.simulation import IdealPlant
from omni_base.slip import SKID, SPIN

GEOMETRY = BaseGeometry()
DT = 0.02
SPEC = GyroSpec()
# The wheel heading row of eq. 12: the perfect gyro of these tests turns exactly as the wheels.
YAW_ROW = [
    GEOMETRY.body_twist_from_wheels([1.0 if i == j else 0.0 for i in range(3)])[2] for j in range(3)
]


def wheel_yaw(angles_from, angles_to) -> float:
    return sum(c * (a - p) for c, a, p in zip(YAW_ROW, angles_to, angles_from))


def angle_error(a: float, b: float) -> float:
    return abs(wrap_angle(a - b))


# A run: per step either every wheel stands (0) or the wheels turn at speeds of which at least
# one is well above the stillness threshold (a kiwi base is never "almost still" here).
moving = st.tuples(
    st.floats(0.5, 8.0) | st.floats(-8.0, -0.5),
    st.floats(-8.0, 8.0),
    st.floats(-8.0, 8.0),
)
steps = st.lists(st.one_of(st.just((0.0, 0.0, 0.0)), moving), min_size=2, max_size=120)
headings = st.floats(-math.pi, math.pi)


def drive(speeds_per_step, source, start, gyro="perfect", config=None):
    """WheelOdometry and GyroOdometry side by side on wheel angles; the gyro sample at each
    instant comes first. gyro: "perfect" (the wheels' own heading as the board's yaw), None."""
    odometry = WheelOdometry(GEOMETRY, pose=start)
    aided = GyroOdometry(
        GEOMETRY, config=config or GyroOdometryConfig(heading_source=source), pose=start
    )
    angles = (0.0, 0.0, 0.0)
    yaw = start.theta
    out = []
    for k, speeds in enumerate([(0.0, 0.0, 0.0), *speeds_per_step]):
        t = k * DT
        new = tuple(a + s * DT for a, s in zip(angles, speeds))
        yaw += wheel_yaw(angles, new)
        angles = new
        if gyro == "perfect":
            aided.add_imu(ImuSample(t, yaw_rad=wrap_angle(yaw), board_time_us=round(t * 1e6)))
        wheels = odometry.update_wheel_angles(t, angles)
        out.append((wheels, aided.update(wheels)))
    return out


@settings(max_examples=60, deadline=None)
@given(steps, headings)
def test_wheels_mode_is_the_wheel_odometry_bit_for_bit_with_or_without_a_gyro(speeds, theta):
    for gyro in ("perfect", None):
        for wheels, aided in drive(speeds, WHEELS, Pose2D(0.3, -0.2, theta), gyro):
            assert aided.odometry.pose == wheels.pose
            assert aided.odometry.body_twist == wheels.body_twist
            assert aided.heading_source == WHEELS


@settings(max_examples=40, deadline=None)
@given(steps, headings)
def test_gyro_mode_without_imu_samples_is_the_wheel_odometry_bit_for_bit(speeds, theta):
    for wheels, aided in drive(speeds, GYRO, Pose2D(0.0, 0.0, theta), gyro=None):
        assert aided.odometry.pose == wheels.pose
        assert aided.heading_source == WHEELS


@settings(max_examples=60, deadline=None)
@given(steps, headings)
def test_a_perfect_gyro_gives_the_wheels_pose_to_1e_12(speeds, theta):
    """With a gyro that turns exactly as the wheels say, gyro-aided == wheels-only."""
    for wheels, aided in drive(speeds, GYRO, Pose2D(0.3, -0.2, theta)):
        p, q = aided.odometry.pose, wheels.pose
        assert abs(p.x - q.x) <= 1e-12 and abs(p.y - q.y) <= 1e-12
        assert angle_error(p.theta, q.theta) <= 1e-12
        assert -math.pi < p.theta <= math.pi
    assert aided.heading_source == GYRO
    assert aided.ended == () and aided.slip is None


@settings(max_examples=40, deadline=None)
@given(headings, st.floats(0.05, 6.0) | st.floats(-6.0, -0.05), st.integers(50, 400))
def test_heading_is_wrapped_and_follows_many_turns(theta0, rate, n):
    """A gyro turning at a constant rate for up to 8 s (7 turns): the published heading is
    wrap(θ0 + ω·t) to 1e-9, whatever the ±π crossings of the board's yaw."""
    aided = GyroOdometry(
        GEOMETRY, config=GyroOdometryConfig(heading_source=GYRO), pose=Pose2D(0, 0, theta0)
    )
    odometry = WheelOdometry(GEOMETRY)
    speeds = GEOMETRY.wheel_speeds_from_body(0.0, 0.0, rate)
    for k in range(n + 1):
        t = k * DT
        aided.add_imu(ImuSample(t, yaw_rate_rad_s=rate, yaw_rad=wrap_angle(rate * t + 2.0)))
        out = aided.update(odometry.update_wheel_angles(t, [s * t for s in speeds]))
        theta = out.odometry.pose.theta
        assert -math.pi < theta <= math.pi
    assert angle_error(theta, theta0 + rate * n * DT) <= 1e-9
    assert aided.pose_unwrapped.theta == pytest.approx(theta0 + rate * n * DT, abs=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(-5.0, 5.0))
def test_a_constant_offset_is_learnt_exactly_by_a_noise_free_gyro_standing_still(offset_deg_s):
    offset = math.radians(offset_deg_s)
    aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=GYRO))
    for k in range(101):  # 2 s still
        t = k * DT
        aided.add_imu(ImuSample(t, yaw_rate_rad_s=offset))
        out = aided.update(
            OdometryEstimate(t, Pose2D(0, 0, 0), Velocity2D(0, 0, 0), (0.0,) * 3, (0.0,) * 3)
        )
    assert out.still
    # A Kalman mean from a 2 °/s prior: after n still samples the estimate lacks
    # R/(n·P0 + R) of the offset, 1.8e-6 for the 88 samples after the 0.25 s still window.
    assert out.gyro_offset_rad_s == pytest.approx(offset, rel=1e-5, abs=1e-15)
    assert out.odometry.pose.theta == 0.0  # held from the moment the wheels were known still


def standing(seconds: float, config: GyroOdometryConfig, imu: SimulatedImuConfig):
    """The base standing still for ``seconds``, sampled at 50 Hz by the simulated part."""
    plant = IdealPlant(GEOMETRY)
    part = SimulatedImu(imu)
    aided = GyroOdometry(GEOMETRY, config=config)
    odometry = WheelOdometry(GEOMETRY)
    part.sample(0.0, plant.pose)
    out = aided.update(odometry.update(0.0, plant.encoder_counts))
    for k in range(1, round(seconds / DT) + 1):
        t = k * DT
        plant.step((0.0, 0.0, 0.0), DT)
        aided.add_imu(part.sample(t, plant.pose))
        out = aided.update(odometry.update(t, plant.encoder_counts))
    return out, part


def test_the_offset_converges_within_5_sigma_after_10_s_still_and_the_heading_stays():
    """Noise, quantization and walk on, 0.5 °/s offset: after 10 s still the estimate is within
    5σ of the part's offset (σ of a 10 s mean: (N/√2)/√10 = 0.0011 °/s, plus the walk's
    0.0009 °/s over that time), the heading did not move, and the filter's σ says as much."""
    out, part = standing(10.0, GyroOdometryConfig(heading_source=GYRO), SimulatedImuConfig(seed=3))
    sigma = math.hypot(
        math.sqrt(SPEC.angle_random_walk_rad2_per_s / 10.0),
        SPEC.bias_random_walk_rad_s_rt_s * math.sqrt(10.0),
    )
    assert abs(out.gyro_offset_rad_s - part.offset_rad_s) < 5.0 * sigma
    assert out.gyro_offset_std_rad_s < 2.0 * sigma
    assert out.odometry.pose.theta == pytest.approx(0.0, abs=1e-15)
    assert out.pose_variance[2] == 0.0


def test_without_offset_estimation_a_standing_base_turns_by_offset_times_time():
    config = GyroOdometryConfig(
        heading_source=GYRO, estimate_offset=False, hold_heading_when_still=False
    )
    out, _ = standing(10.0, config, SimulatedImuConfig(seed=3))
    # 0.5 °/s for 10 s (the first sample is the reference): 4.99°, ± the noise's 0.01°.
    assert math.degrees(out.odometry.pose.theta) == pytest.approx(0.5 * (10.0 - DT), abs=0.05)


def test_the_offset_filter_is_a_running_mean_then_a_first_order_lag():
    """Prior far larger than R: the k-th still sample has gain ≈ 1/k; in steady state the gain
    is dt/τ with τ = (N/√2)/K."""
    spec = GyroSpec()
    flt = OffsetFilter(spec)
    r = spec.rate_variance(DT)
    values = [0.01, 0.03, 0.02, 0.04]
    for z in values:
        flt.predict(DT, integrating=False)
        flt.measure_still(z, DT)
    assert flt.offset_rad_s == pytest.approx(sum(values) / len(values), rel=1e-3)
    for _ in range(20000):  # 400 s: steady state
        flt.predict(DT, integrating=False)
        flt.measure_still(0.0, DT)
    gain = flt.offset_variance / (
        flt.offset_variance + spec.bias_random_walk_rad_s_rt_s**2 * DT + r
    )
    assert gain == pytest.approx(DT / spec.offset_time_constant_s, rel=0.05)
    assert spec.offset_time_constant_s == pytest.approx(11.8, abs=0.1)


def spinning_wheel_run(source: str, seconds_spinning: float = 0.5, accel: bool = True):
    """The base stands; from 1 s on wheel 1's encoder reads 6 rad/s for ``seconds_spinning``
    (a wheel spinning in place: the ground does not move, the gyro reads nothing but noise;
    ``accel``: the samples have the accelerometer's, which reads gravity and its offset)."""
    aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=source))
    part = SimulatedImu(SimulatedImuConfig(seed=5))
    odometry = WheelOdometry(GEOMETRY)
    pose = Pose2D(0.0, 0.0, 0.0)
    part.sample(0.0, pose)
    angle = 0.0
    log = []
    for k in range(round(3.0 / DT) + 1):
        t = k * DT
        if 1.0 <= t < 1.0 + seconds_spinning:
            angle += 6.0 * DT
        if k:
            sample = part.sample(t, pose)
            aided.add_imu(sample if accel else sample._replace(linear_acceleration_m_s2=None))
        log.append(aided.update(odometry.update_wheel_angles(t, (angle, 0.0, 0.0))))
    return log


def test_a_wheel_spinning_in_place_is_a_spin_episode_and_the_gyro_keeps_the_heading():
    log = spinning_wheel_run(GYRO)
    ended = [e for out in log for e in out.ended]
    assert len(ended) == 1
    episode = ended[0]
    assert episode.kind == SPIN
    # Detected once the 0.1 s window's rate exceeds the threshold, reported after 0.1 s more;
    # it ends when the window no longer sees the spinning: about the 0.5 s it lasted.
    assert 1.0 <= episode.start_t_s <= 1.06
    assert episode.duration_s == pytest.approx(0.5, abs=0.1)
    # What the wheels alone would have turned: 6 rad/s × 0.5 s × R/(3L) = 0.217 rad.
    assert episode.heading_error_rad == pytest.approx(6.0 * 0.5 * YAW_ROW[0], rel=0.15)
    assert abs(log[-1].odometry.pose.theta) < 1e-3  # the gyro's heading: no turn
    during = [out for out in log if out.slip is not None]
    assert during and all(out.slip_twist_variance[0] > 0.0 for out in during)
    # (L·Δω)² at the peak, Δω = 6 rad/s × R/(3L) = 0.43 rad/s: (0.23 m × 0.43 rad/s)² = 0.01.
    assert max(out.slip_twist_variance[0] for out in during) > 5e-3
    # The accelerometer says the base did not move: the translation is bridged, within its
    # noise (400 µg/√Hz integrated twice over 0.5 s: 0.8 mm; the offset learnt from 0.75 s
    # standing: 0.4 mm; 1σ) ...
    assert math.hypot(log[-1].odometry.pose.x, log[-1].odometry.pose.y) < 5e-3
    assert sum(out.bridged for out in log) == pytest.approx(30, abs=3)  # 0.5 s + rejoin_s
    # ... and without one it is the wheels': 3 rad of wheel 1 is 0.1 m along y (eq. 12).
    blind = spinning_wheel_run(GYRO, accel=False)
    assert blind[-1].odometry.pose.y == pytest.approx(0.1, rel=1e-3)
    assert not any(out.bridged for out in blind)
    assert all(out.slip_twist_variance == (0.0, 0.0, 0.0) for out in log[-20:])
    wheels_only = spinning_wheel_run(WHEELS)
    assert wheels_only[-1].odometry.pose.theta == pytest.approx(6.0 * 0.5 * YAW_ROW[0], rel=1e-9)
    assert [e.kind for out in wheels_only for e in out.ended] == [SPIN]  # detected either way
    assert all(out.slip_twist_variance[2] > 0.0 for out in wheels_only if out.slip is not None)


def test_a_base_turned_by_hand_with_still_wheels_is_a_skid_and_the_gyro_turns_the_heading():
    aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=GYRO))
    odometry = WheelOdometry(GEOMETRY)
    log = []
    yaw = 0.0
    for k in range(151):
        t = k * DT
        rate = 1.0 if 1.0 <= t < 2.0 else 0.0
        yaw += rate * DT
        aided.add_imu(ImuSample(t, yaw_rate_rad_s=rate))
        log.append(aided.update(odometry.update_wheel_angles(t, (0.0, 0.0, 0.0))))
    kinds = [e.kind for out in log for e in out.ended]
    assert kinds == [SKID]
    assert log[-1].odometry.pose.theta == pytest.approx(yaw - DT, abs=0.03)  # turned 1 rad
    assert log[-1].gyro_offset_rad_s == pytest.approx(0.0, abs=1e-9)  # not taken for an offset


def test_no_slip_is_reported_on_a_clean_circle_with_a_noisy_gyro():
    plant = IdealPlant(GEOMETRY)
    part = SimulatedImu(SimulatedImuConfig(seed=11))
    aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=GYRO))
    odometry = WheelOdometry(GEOMETRY)
    part.sample(0.0, plant.pose)
    aided.update(odometry.update(0.0, plant.encoder_counts))
    episodes = 0
    for k in range(1, 1501):  # 30 s: still, then a circle with the base turning at 0.6 rad/s
        t = k * DT
        body = (0.0, 0.0, 0.0) if t < 2.0 else (0.12, 0.0, 0.6)
        world = GEOMETRY.world_velocity_from_wheels(
            plant.pose.theta, GEOMETRY.wheel_speeds_from_body(*body)
        )
        plant.step(GEOMETRY.wheel_speeds_from_world(plant.pose.theta, *world), DT)
        aided.add_imu(part.sample(t, plant.pose))
        out = aided.update(odometry.update(t, plant.encoder_counts))
        episodes += len(out.ended) + (out.slip is not None)
    assert episodes == 0
    assert angle_error(out.odometry.pose.theta, plant.pose.theta) < math.radians(0.1)


def test_a_saturated_gyro_hands_the_interval_to_the_wheels():
    aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=GYRO))
    odometry = WheelOdometry(GEOMETRY)
    full = SPEC.range_rad_s
    sources = []
    for k in range(30):
        t = k * DT
        rate = full if 10 <= k < 15 else 0.0  # the board clips at full scale: the truth is unknown
        aided.add_imu(ImuSample(t, yaw_rate_rad_s=rate))
        sources.append(
            aided.update(odometry.update_wheel_angles(t, (0.0, 0.0, 0.0))).heading_source
        )
    # Samples 10-14 clipped: they cover (0.18 s, 0.28 s], the wheel intervals ending at 10-14.
    assert sources[10:15] == [WHEELS] * 5
    assert sources[15:] == [GYRO] * 15
    assert aided.pose_unwrapped.theta == 0.0  # the wheels said no turn while it was clipped


def test_a_gap_or_a_board_restart_is_bridged_by_the_wheels_and_bad_samples_change_nothing():
    aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=GYRO))
    odometry = WheelOdometry(GEOMETRY)
    rate = 0.5
    speeds = GEOMETRY.wheel_speeds_from_body(0.0, 0.0, rate)
    sources = []
    for k in range(60):
        t = k * DT
        if not 20 <= k < 30:  # 0.2 s without IMU samples
            epoch = 0 if k < 40 else 1  # and the board restarts at 0.8 s (its yaw from 0 again)
            yaw = rate * t if epoch == 0 else rate * (t - 0.8)
            aided.add_imu(ImuSample(t, yaw_rad=yaw, board_time_us=round(t * 1e6), epoch=epoch))
        sources.append(
            aided.update(odometry.update_wheel_angles(t, [s * t for s in speeds])).heading_source
        )
    assert sources[23:31] == [WHEELS] * 8 and sources[40] == WHEELS
    assert sources[31:40] == [GYRO] * 9 and sources[41:] == [GYRO] * 19
    assert aided.pose_unwrapped.theta == pytest.approx(rate * 59 * DT, abs=1e-9)
    before = aided.estimate
    for bad in (
        ImuSample(59 * DT, yaw_rate_rad_s=0.0),  # not after the last one
        ImuSample(2.0),  # neither a rate nor a yaw
        ImuSample(2.0, yaw_rate_rad_s=math.nan),
        ImuSample(2.0, yaw_rate_rad_s=0.0, linear_acceleration_m_s2=(0.0, 1.0)),
    ):
        with pytest.raises(ValueError):
            aided.add_imu(bad)
    with pytest.raises(ValueError, match="strictly increase"):
        aided.update(before.odometry)
    assert aided.estimate is before


def test_heading_variance_grows_with_the_random_walk_in_gyro_mode_and_with_turns_in_wheels_mode():
    rate, seconds = 0.5, 20.0
    results = {}
    for source in (GYRO, WHEELS):
        aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=source))
        odometry = WheelOdometry(GEOMETRY)
        speeds = GEOMETRY.wheel_speeds_from_body(0.0, 0.0, rate)
        for k in range(round(seconds / DT) + 1):
            t = k * DT
            aided.add_imu(ImuSample(t, yaw_rate_rad_s=rate))
            out = aided.update(odometry.update_wheel_angles(t, [s * t for s in speeds]))
        results[source] = out
    turned = rate * seconds
    # Gyro: the angle random walk N²/2·t, the offset prior (2 °/s) integrated over the 20 s
    # (the base never stood still, so it was never learnt), the 1 % sensitivity over 10 rad.
    offset_part = (SPEC.initial_offset_std_rad_s * seconds) ** 2
    expected = SPEC.angle_random_walk_rad2_per_s * seconds + offset_part + (0.01 * turned) ** 2
    assert results[GYRO].pose_variance[2] == pytest.approx(expected, rel=0.05)
    assert results[GYRO].yaw_rate_variance is not None
    # Wheels: 0.0025 rad² per rad turned.
    assert results[WHEELS].pose_variance[2] == pytest.approx(0.0025 * turned, rel=1e-6)
    assert results[WHEELS].yaw_rate_variance is None


def test_reset_and_switching_the_source_keep_the_pose_continuous():
    aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=GYRO))
    odometry = WheelOdometry(GEOMETRY)
    speeds = GEOMETRY.wheel_speeds_from_body(0.1, 0.0, 0.4)
    last = None
    for k in range(100):
        t = k * DT
        if k == 30:
            aided.set_heading_source(WHEELS)
        if k == 60:
            aided.set_heading_source(GYRO)
        if k == 80:
            aided.reset(Pose2D(1.0, 2.0, 3.0))
            assert aided.estimate.pose_variance == (0.0, 0.0, 0.0)
            last = aided.estimate.odometry.pose
        aided.add_imu(ImuSample(t, yaw_rate_rad_s=0.4))
        out = aided.update(odometry.update_wheel_angles(t, [s * t for s in speeds]))
        if last is not None:
            assert math.hypot(out.odometry.pose.x - last.x, out.odometry.pose.y - last.y) < 0.01
            assert angle_error(out.odometry.pose.theta, last.theta) < 0.01
        last = out.odometry.pose
    with pytest.raises(ValueError, match="heading source"):
        aided.set_heading_source("compass")


def test_restart_timeline_keeps_pose_and_offset():
    aided = GyroOdometry(GEOMETRY, config=GyroOdometryConfig(heading_source=GYRO))
    odometry = WheelOdometry(GEOMETRY)
    for k in range(50):
        aided.add_imu(ImuSample(k * DT, yaw_rate_rad_s=0.01))
        aided.update(odometry.update_wheel_angles(k * DT, (0.0, 0.0, 0.0)))
    offset, pose = aided.gyro.filter.offset_rad_s, aided.pose_unwrapped
    aided.restart_timeline(0.0)
    odometry.restart_timeline(0.0)
    aided.add_imu(ImuSample(0.02, yaw_rate_rad_s=0.01))
    out = aided.update(odometry.update_wheel_angles(0.02, (0.0, 0.0, 0.0)))
    assert out.odometry.pose == pose and aided.gyro.filter.offset_rad_s == offset


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match="heading_source"):
        GyroOdometryConfig(heading_source="compass")
    with pytest.raises(ValueError, match="rate_window_s"):
        GyroOdometryConfig(rate_window_s=0.0)
    with pytest.raises(ValueError, match="noise_density"):
        GyroSpec(noise_density_rad_s_rt_hz=-1.0)
    with pytest.raises(ValueError, match="scale_correction"):
        GyroIntegrator(SPEC, scale_correction=0.0)
