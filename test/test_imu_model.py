"""The synthetic IMU of the simulators: its noise, offset walk, quantization, range, scale
error, board-integrated yaw and accelerometer, against the model its docstring states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omni_base.angles import wrap_angle
from omni_base.gyro import GRAVITY_M_S2, GyroSpec, ImuMounting
from omni_base.kinematics import Pose2D
from omni_base.sim.imu_model import SimulatedImu, SimulatedImuConfig

DT = 0.02
SPEC = GyroSpec()


def run(config: SimulatedImuConfig, poses) -> tuple[list, list[float]]:
    imu = SimulatedImu(config)
    samples, offsets = [], []
    for k, pose in enumerate(poses):
        sample = imu.sample(k * DT, pose)
        if sample is not None:
            samples.append(sample)
            offsets.append(imu.offset_rad_s)
    return samples, offsets


def test_a_still_part_reads_its_walking_offset_plus_white_noise_of_the_stated_density():
    samples, offsets = run(SimulatedImuConfig(seed=1), [Pose2D(0, 0, 0)] * 6001)  # 120 s
    error = np.array([s.yaw_rate_rad_s for s in samples]) - np.array(offsets)
    # Per sample: N²/(2·dt) + LSB²/12 (the rounding); 6000 samples give the std to ~1 %.
    assert np.std(error) == pytest.approx(math.sqrt(SPEC.rate_variance(DT)), rel=0.05)
    assert abs(np.mean(error)) < 5.0 * np.std(error) / math.sqrt(len(error))
    # The offset walked by K·√t: its increments have variance K²·dt.
    steps = np.diff(offsets)
    assert np.std(steps) == pytest.approx(
        SPEC.bias_random_walk_rad_s_rt_s * math.sqrt(DT), rel=0.05
    )
    lsb = SPEC.resolution_rad_s
    codes = np.array([s.yaw_rate_rad_s for s in samples]) / lsb
    assert np.allclose(codes, np.round(codes), atol=1e-6)  # 16-bit output


def test_a_noise_free_part_is_scale_and_offset_exactly_and_clips_at_full_scale():
    config = SimulatedImuConfig(noise=False, scale_error=0.02, offset_rad_s=0.01)
    rate = 1.5
    samples, _ = run(config, [Pose2D(0, 0, rate * k * DT) for k in range(101)])
    assert all(s.yaw_rate_rad_s == pytest.approx(1.02 * rate + 0.01, abs=1e-12) for s in samples)
    # The board integrates what it reports; its yaw wraps into (−π, π].
    assert samples[-1].yaw_rad == pytest.approx(
        wrap_angle((1.02 * rate + 0.01) * 100 * DT), abs=1e-9
    )
    assert all(-math.pi < s.yaw_rad <= math.pi for s in samples)
    fast = 2.0 * SPEC.range_rad_s
    clipped, _ = run(config, [Pose2D(0, 0, wrap_angle(fast * k * DT)) for k in range(3)])
    assert clipped[-1].yaw_rate_rad_s == SPEC.range_rad_s


def test_the_accelerometer_reads_gravity_at_rest_and_the_centripetal_term_off_centre():
    still, _ = run(SimulatedImuConfig(seed=2), [Pose2D(0, 0, 0)] * 2001)
    accel = np.array([s.linear_acceleration_m_s2 for s in still])
    offset = SimulatedImuConfig().accel_offset_m_s2  # the part's zero-g offset
    assert accel.mean(axis=0) == pytest.approx(np.add(offset, [0, 0, GRAVITY_M_S2]), abs=1e-3)
    # 400 µg/√Hz over the 25 Hz of a 50 Hz sample: 0.02 m/s².
    assert accel[:, 0].std() == pytest.approx(400e-6 * GRAVITY_M_S2 * 5.0, rel=0.1)
    rate = 2.0
    mounting = ImuMounting((0.1, 0.0, 0.03), math.radians(90.0))
    config = SimulatedImuConfig(
        noise=False, offset_rad_s=0.0, accel_offset_m_s2=(0.0, 0.0, 0.0), mounting=mounting
    )
    turning, _ = run(config, [Pose2D(1.0, 2.0, rate * k * DT) for k in range(50)])
    ax, ay, az = turning[-1].linear_acceleration_m_s2
    # −ω²·r along base_link's x, which is the IMU's −y when it is yawed by 90°.
    assert (ax, ay, az) == pytest.approx((0.0, rate * rate * 0.1, GRAVITY_M_S2), abs=1e-9)


def test_the_first_call_is_the_reference_and_a_time_going_back_gives_nothing():
    imu = SimulatedImu()
    assert imu.sample(0.0, Pose2D(0, 0, 0)) is None
    assert imu.sample(0.02, Pose2D(0, 0, 0)) is not None
    assert imu.sample(0.01, Pose2D(0, 0, 0)) is None


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match="scale_error"):
        SimulatedImuConfig(scale_error=-1.0)
    with pytest.raises(ValueError, match="offset_rad_s"):
        SimulatedImuConfig(offset_rad_s=math.inf)
