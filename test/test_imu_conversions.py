"""sensor_msgs/Imu built and read on the real Jazzy definitions (through CDR), and the
covariance the gyro-aided odometry publishes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from jazzy_types import kit, over_dds

from omni_base.gyro import GRAVITY_M_S2, GyroReading
from omni_base.gyro_odometry import GYRO, WHEELS, AidedEstimate
from omni_base.kinematics import Pose2D, Velocity2D
from omni_base.nodes.plumbing import conversions as cv
from omni_base.nodes.plumbing import imu_conversions as ic
from omni_base.odometry import OdometryEstimate

READING = GyroReading(
    t_s=12.5,
    yaw_rate_rad_s=0.4,
    yaw_rate_variance=2e-7,
    yaw_rad=-3.0,
    yaw_variance=4e-5,
    linear_acceleration_m_s2=(0.1, -0.2, GRAVITY_M_S2),
    saturated=False,
    held=False,
)


def test_imu_message_follows_rep_145_and_reads_back_after_cdr():
    msg = over_dds(ic.build_imu(kit(), 100.25, "robot1/imu_link", READING, 3.8e-4))
    assert msg.header.frame_id == "robot1/imu_link"
    assert cv.stamp_to_seconds(msg.header.stamp) == pytest.approx(100.25, abs=1e-9)
    assert cv.orientation_to_yaw(msg.orientation) == pytest.approx(-3.0, abs=1e-12)
    assert np.diag(np.reshape(msg.orientation_covariance, (3, 3))).tolist() == [1e6, 1e6, 4e-5]
    assert (msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z) == (0, 0, 0.4)
    assert np.reshape(msg.angular_velocity_covariance, (3, 3))[2, 2] == 2e-7
    a = msg.linear_acceleration
    assert (a.x, a.y, a.z) == pytest.approx((0.1, -0.2, GRAVITY_M_S2))
    assert np.diag(np.reshape(msg.linear_acceleration_covariance, (3, 3))).tolist() == [3.8e-4] * 3
    sample = ic.imu_sample_from_msg(msg, "robot1/imu_link")
    assert sample.yaw_rate_rad_s == 0.4 and sample.yaw_rad == pytest.approx(-3.0, abs=1e-12)
    assert sample.t_s == pytest.approx(100.25, abs=1e-9)
    assert sample.linear_acceleration_m_s2 == pytest.approx((0.1, -0.2, GRAVITY_M_S2))


def test_no_acceleration_is_marked_minus_one_and_variances_are_never_zero():
    reading = READING._replace(linear_acceleration_m_s2=None, yaw_variance=0.0)
    msg = over_dds(ic.build_imu(kit(), 1.0, "imu_link", reading, 0.0))
    assert msg.linear_acceleration_covariance[0] == -1.0
    assert msg.orientation_covariance[8] == ic.MIN_VARIANCE
    assert ic.imu_sample_from_msg(msg).linear_acceleration_m_s2 is None


def test_bad_imu_messages_are_rejected_with_the_reason():
    msg = over_dds(ic.build_imu(kit(), 1.0, "imu_link", READING, 1e-3))
    with pytest.raises(ValueError, match="frame 'imu_link' is not 'other'"):
        ic.imu_sample_from_msg(msg, "other")
    none = np.zeros(9)
    none[0] = -1.0
    msg = ic.build_imu(kit(), 1.0, "imu_link", READING, 1e-3)
    msg.angular_velocity_covariance = none
    msg.orientation_covariance = none
    with pytest.raises(ValueError, match="neither"):
        ic.imu_sample_from_msg(over_dds(msg))
    msg = ic.build_imu(kit(), 1.0, "imu_link", READING._replace(yaw_rate_rad_s=math.inf), 1e-3)
    with pytest.raises(ValueError, match="not finite"):
        ic.imu_sample_from_msg(over_dds(msg))
    with pytest.raises(ValueError, match="covariance diagonal"):
        ic.build_imu(kit(), 1.0, "imu_link", READING._replace(yaw_variance=math.nan), 1e-3)


def aided(source, yaw_rate_variance, slip=(0.0, 0.0, 0.0)) -> AidedEstimate:
    odometry = OdometryEstimate(1.0, Pose2D(0, 0, 0), Velocity2D(0, 0, 0), (0.0,) * 3, (0.0,) * 3)
    return AidedEstimate(
        odometry, source, (0.01, 0.01, 2e-4), yaw_rate_variance, slip, 0.0, 0.0, False, None, ()
    )


def test_gyro_mode_covariance_is_the_model_where_it_has_one_and_the_parameters_elsewhere():
    params = cv.OdometryCovariance()
    out = ic.aided_covariance(aided(GYRO, 3e-7, slip=(0.02, 0.02, 0.0)), params)
    assert out.pose_diagonal == (0.01, 0.01, 1e6, 1e6, 1e6, 2e-4)
    assert out.twist_diagonal == pytest.approx((1e-3 + 0.02, 1e-3 + 0.02, 1e6, 1e6, 1e6, 3e-7))
    # The wheels gave this update's heading: ωz keeps the parameter's variance, plus the slip's.
    out = ic.aided_covariance(aided(WHEELS, None, slip=(0.0, 0.0, 0.5)), params)
    assert out.twist_diagonal[5] == pytest.approx(1e-2 + 0.5)
    built = over_dds(
        cv.build_odometry(kit(), 1.0, Pose2D(0, 0, 0), Velocity2D(0, 0, 0), cv.FrameIds(), out)
    )
    assert built.pose.covariance[35] == 2e-4
