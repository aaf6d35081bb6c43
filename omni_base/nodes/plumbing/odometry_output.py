"""What every driver publishes from an OdometryEstimate: odom, /tf and joint_states; and imu.

The simulated driver and the hardware driver both publish through this class, so their topics,
frames, covariances and QoS are identical and a controller cannot tell them apart.

Usage in a driver node::

    self._params = LiveParameters(self, SIM_DRIVER_NODE_PARAMS, validate, apply)
    self._output = OdometryOutput(self, self._params.values)
    ...                                       # in apply(values, changed):
    self._output.configure(values)            # covariance, joint names, enable_odom_tf are live
    ...                                       # in the timer, after WheelOdometry.update():
    self._output.publish(estimate)            # wheels: the parameters' covariance
    self._output.publish(estimate, aided)     # gyro mode: the model's (imu_conversions)
    self._output.publish_imu(reading, t_s)    # per corrected gyro sample

Parameters it reads (declare them: ``SHARED_PARAMS + ODOMETRY_OUTPUT_PARAMS + HEADING_PARAMS``):
odom_frame_id, base_frame_id, frame_prefix, enable_odom_tf, pose_covariance_diagonal,
twist_covariance_diagonal, wheel_joint_names, imu_frame_id.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from tf2_ros import TransformBroadcaster

from omni_base.gyro import ACCEL_NOISE_DENSITY_M_S2_RT_HZ, GyroReading
from omni_base.gyro_odometry import AidedEstimate
from omni_base.nodes.plumbing import topics
from omni_base.nodes.plumbing.conversions import build_joint_state, build_odometry, build_transform
from omni_base.nodes.plumbing.heading_parameters import imu_frame_from_values
from omni_base.nodes.plumbing.imu_conversions import aided_covariance, build_imu
from omni_base.nodes.plumbing.parameter_spec import (
    covariance_from_values,
    frames_from_values,
    joint_names_from_values,
)
from omni_base.nodes.plumbing.qos import overridable, profile
from omni_base.nodes.plumbing.ros_messages import rclpy_kit
from omni_base.odometry import OdometryEstimate


class OdometryOutput:
    """Publishers of a driver: ``odom`` (nav_msgs/Odometry), ``/tf``, ``joint_states``, ``imu``
    (sensor_msgs/Imu; a driver whose board has no gyro never publishes on it)."""

    def __init__(self, node: Node, values: Mapping[str, Any], n_wheels: int = 3) -> None:
        self._kit = rclpy_kit()
        self._n_wheels = n_wheels
        self.configure(values)
        self._odom_pub = node.create_publisher(
            Odometry,
            topics.ODOM,
            profile(topics.ODOMETRY_QOS),
            qos_overriding_options=overridable(),
        )
        self._joint_pub = node.create_publisher(
            JointState, topics.JOINT_STATES, profile(topics.STATE_QOS)
        )
        self._imu_pub = node.create_publisher(
            Imu, topics.IMU, profile(topics.ODOMETRY_QOS), qos_overriding_options=overridable()
        )
        self._last_imu_t_s: float | None = None
        # tf2_ros publishes on the absolute "/tf" (geometry2 tf2_ros_py transform_broadcaster.py).
        self._tf = TransformBroadcaster(node)

    def configure(self, values: Mapping[str, Any]) -> None:
        """(Re)read the output parameters; raises ValueError on a bad value (validate first)."""
        self._frames = frames_from_values(values)
        self._covariance = covariance_from_values(values)
        self._joint_names = joint_names_from_values(values, self._n_wheels)
        self._enable_tf = bool(values["enable_odom_tf"])
        self._imu_frame = imu_frame_from_values(values)

    @staticmethod
    def validate(values: Mapping[str, Any], n_wheels: int = 3) -> None:
        """The checks ``configure`` would fail on, without touching any state."""
        frames_from_values(values)
        covariance_from_values(values)
        joint_names_from_values(values, n_wheels)
        imu_frame_from_values(values)

    def publish(self, estimate: OdometryEstimate, aided: AidedEstimate | None = None) -> None:
        """Publish one estimate, stamped with its own time (not the time of publishing); with
        ``aided`` (gyro mode) its covariance is the model's where the model has one."""
        kit, t_s = self._kit, estimate.t_s
        covariance = (
            self._covariance if aided is None else aided_covariance(aided, self._covariance)
        )
        self._odom_pub.publish(
            build_odometry(kit, t_s, estimate.pose, estimate.body_twist, self._frames, covariance)
        )
        if self._enable_tf:
            self._tf.sendTransform([build_transform(kit, t_s, estimate.pose, self._frames)])
        self._joint_pub.publish(
            build_joint_state(
                kit,
                t_s,
                self._joint_names,
                estimate.wheel_angles_rad,
                estimate.wheel_speeds_rad_s,
            )
        )

    def publish_imu(self, reading: GyroReading, t_s: float) -> None:
        """Publish one corrected gyro sample stamped ``t_s`` (the node clock's time of it). The
        accelerometer's variance is its noise density over the samples' bandwidth."""
        last, self._last_imu_t_s = self._last_imu_t_s, t_s
        interval_s = 0.02 if last is None or not 1e-4 < t_s - last < 1.0 else t_s - last
        accel_variance = ACCEL_NOISE_DENSITY_M_S2_RT_HZ**2 / (2.0 * interval_s)
        self._imu_pub.publish(build_imu(self._kit, t_s, self._imu_frame, reading, accel_variance))
