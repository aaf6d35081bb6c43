"""The rclpy MessageKit: real message classes for the builders in ``conversions``.

rclpy sequences of float64 are ``array.array('d')``: the generated setters accept it (or a list of
floats) but reject a numpy array (rosidl_generator_py ``_msg.py.em``), so the kit converts to it.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from functools import cache

from omni_base.nodes.plumbing.conversions import MessageKit


def _float64_sequence(values: Sequence[float]) -> array.array:
    return array.array("d", values)


def _float32_sequence(values: Sequence[float]) -> array.array:
    return array.array("f", values)


@cache
def rclpy_kit() -> MessageKit:
    """Built on first use so importing this module does not import every message package."""
    from builtin_interfaces.msg import Duration, Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import (
        Point,
        Pose,
        PoseStamped,
        PoseWithCovariance,
        Quaternion,
        Transform,
        TransformStamped,
        Twist,
        TwistWithCovariance,
        Vector3,
        Vector3Stamped,
    )
    from nav_msgs.msg import Odometry, Path
    from sensor_msgs.msg import BatteryState, Imu, JointState
    from std_msgs.msg import Bool, Float64MultiArray, Header, MultiArrayLayout

    classes = {
        "builtin_interfaces/msg/Duration": Duration,
        "builtin_interfaces/msg/Time": Time,
        "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
        "diagnostic_msgs/msg/DiagnosticStatus": DiagnosticStatus,
        "diagnostic_msgs/msg/KeyValue": KeyValue,
        "geometry_msgs/msg/Point": Point,
        "geometry_msgs/msg/Pose": Pose,
        "geometry_msgs/msg/PoseStamped": PoseStamped,
        "geometry_msgs/msg/PoseWithCovariance": PoseWithCovariance,
        "geometry_msgs/msg/Quaternion": Quaternion,
        "geometry_msgs/msg/Transform": Transform,
        "geometry_msgs/msg/TransformStamped": TransformStamped,
        "geometry_msgs/msg/Twist": Twist,
        "geometry_msgs/msg/TwistWithCovariance": TwistWithCovariance,
        "geometry_msgs/msg/Vector3": Vector3,
        "geometry_msgs/msg/Vector3Stamped": Vector3Stamped,
        "nav_msgs/msg/Odometry": Odometry,
        "nav_msgs/msg/Path": Path,
        "sensor_msgs/msg/BatteryState": BatteryState,
        "sensor_msgs/msg/Imu": Imu,
        "sensor_msgs/msg/JointState": JointState,
        "std_msgs/msg/Bool": Bool,
        "std_msgs/msg/Float64MultiArray": Float64MultiArray,
        "std_msgs/msg/Header": Header,
        "std_msgs/msg/MultiArrayLayout": MultiArrayLayout,
    }
    return MessageKit(
        types=classes, float64_sequence=_float64_sequence, float32_sequence=_float32_sequence
    )
