"""sensor_msgs/Imu to and from the core's gyro types, and the covariance the gyro-aided odometry
publishes; no rclpy import (``conversions``' conventions: duck-typed readers, builders over a
``MessageKit``, ValueError fit for one log line).

The ``imu`` topic (REP-145): frame ``imu_link`` (``imu_frame_id``), rates in rad/s,
accelerations in m/s² with gravity (+9.81 on z at rest), everything in the IMU's own frame.

* orientation: the offset-corrected integrated yaw (``GyroReading.yaw_rad``) about z, in a
  fixed frame of the IMU's own (its yaw at start is 0); its covariance is diag(roll, pitch,
  yaw) = (1e6, 1e6, the gyro's yaw variance): roll and pitch are not measured. Fuse it
  differentially (or fuse only the rate): its zero is not the odometry's.
* angular velocity: (0, 0, the corrected yaw rate), covariance diag(1e6, 1e6, its variance):
  the part's x and y rates are not sent.
* linear acceleration: as the part reports it, covariance diag(var, var, var); where the board
  sends none, zeros and covariance[0] = −1 (the message's "no estimate" convention).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from omni_base.gyro import GyroReading, ImuSample
from omni_base.gyro_odometry import AidedEstimate
from omni_base.nodes.plumbing.conversions import (
    MessageKit,
    OdometryCovariance,
    build_header,
    build_quaternion,
    build_vector3,
    orientation_to_yaw,
    stamp_to_seconds,
)

UNMEASURED_VARIANCE = 1e6  # as the odometry's z, roll and pitch: present, not measured
NO_ESTIMATE = -1.0  # sensor_msgs/Imu: covariance[0] = −1 marks a field without data
MIN_VARIANCE = 1e-9  # a published variance is never 0 (a filter would take it as exact)


def _diagonal(values: tuple[float, float, float]) -> np.ndarray:
    diag = [float(v) for v in values]
    if not all(math.isfinite(v) and v >= 0.0 for v in diag):
        raise ValueError(f"covariance diagonal needs 3 finite values >= 0, got {diag}")
    # A fixed float64[9]: both bindings take a float64 numpy array.
    return np.diag(np.asarray(diag, dtype=np.float64)).reshape(9)


def _no_estimate() -> np.ndarray:
    out = np.zeros(9, dtype=np.float64)
    out[0] = NO_ESTIMATE
    return out


def build_imu(
    kit: MessageKit,
    t_s: float,
    frame_id: str,
    reading: GyroReading,
    accel_variance: float,
) -> Any:
    """sensor_msgs/Imu of one corrected gyro sample, stamped ``t_s`` (module docstring)."""
    yaw_var = max(float(reading.yaw_variance), MIN_VARIANCE)
    rate_var = max(float(reading.yaw_rate_variance), MIN_VARIANCE)
    accel = reading.linear_acceleration_m_s2
    if accel is None:
        accel_msg, accel_cov = build_vector3(kit, 0.0, 0.0, 0.0), _no_estimate()
    else:
        var = max(float(accel_variance), MIN_VARIANCE)
        accel_msg, accel_cov = build_vector3(kit, *accel), _diagonal((var, var, var))
    return kit.new(
        "sensor_msgs/msg/Imu",
        header=build_header(kit, t_s, frame_id),
        orientation=build_quaternion(kit, reading.yaw_rad),
        orientation_covariance=_diagonal((UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, yaw_var)),
        angular_velocity=build_vector3(kit, 0.0, 0.0, reading.yaw_rate_rad_s),
        angular_velocity_covariance=_diagonal((UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, rate_var)),
        linear_acceleration=accel_msg,
        linear_acceleration_covariance=accel_cov,
    )


def imu_sample_from_msg(msg: Any, frame_id: str | None = None) -> ImuSample:
    """sensor_msgs/Imu → ImuSample (an external IMU's z rate and yaw, for ``add_imu``).

    A field whose covariance[0] is −1 is absent; a message with neither a rate nor an
    orientation, a non-finite value or (``frame_id`` given) another frame raises ValueError.
    """
    if frame_id is not None and msg.header.frame_id != frame_id:
        raise ValueError(f"imu: frame '{msg.header.frame_id}' is not '{frame_id}'")
    rate = None
    if float(msg.angular_velocity_covariance[0]) != NO_ESTIMATE:
        rate = float(msg.angular_velocity.z)
        if not math.isfinite(rate):
            raise ValueError(f"imu: angular velocity z {rate!r} is not finite")
    yaw = None
    if float(msg.orientation_covariance[0]) != NO_ESTIMATE:
        try:
            yaw = orientation_to_yaw(msg.orientation)
        except ValueError as exc:
            raise ValueError(f"imu: {exc}") from None
    if rate is None and yaw is None:
        raise ValueError("imu: neither an angular velocity nor an orientation")
    accel = None
    if float(msg.linear_acceleration_covariance[0]) != NO_ESTIMATE:
        a = msg.linear_acceleration
        accel = (float(a.x), float(a.y), float(a.z))
        if not all(math.isfinite(v) for v in accel):
            raise ValueError(f"imu: linear acceleration {accel} is not finite")
    return ImuSample(
        stamp_to_seconds(msg.header.stamp),
        yaw_rate_rad_s=rate,
        yaw_rad=yaw,
        linear_acceleration_m_s2=accel,
    )


def aided_covariance(aided: AidedEstimate, parameters: OdometryCovariance) -> OdometryCovariance:
    """What odom carries in gyro mode: x, y, yaw of the pose from the model, vx, vy the
    parameters' plus what a slip episode adds, ωz the gyro's (or the parameter's where the
    wheels gave the heading) plus the slip's; z, roll, pitch stay the parameters'."""
    pose = list(parameters.pose_diagonal)
    twist = list(parameters.twist_diagonal)
    x_var, y_var, yaw_var = aided.pose_variance
    pose[0], pose[1], pose[5] = (max(v, MIN_VARIANCE) for v in (x_var, y_var, yaw_var))
    slip_vx, slip_vy, slip_wz = aided.slip_twist_variance
    twist[0] += slip_vx
    twist[1] += slip_vy
    rate_var = aided.yaw_rate_variance
    twist[5] = (twist[5] if rate_var is None else max(rate_var, MIN_VARIANCE)) + slip_wz
    return OdometryCovariance(tuple(pose), tuple(twist))
