"""ROS 2 Jazzy message types for the conversion tests: the real ones where rclpy is there.

On a Jazzy machine the tests run against the generated message classes and rclpy's CDR
serialization (35 tests skipped there for want of rosbags); only where ROS is absent
do they use the rosbags typestore of the same definitions.

launch_testing's pytest plugin imports every test module while collecting, and a skip raised
then ends the collection of the whole directory. So nothing here touches rclpy or rosbags at
import: the first call inside a test loads them, and where neither is there that test alone
skips.
"""

from __future__ import annotations

import importlib.util
from functools import cache
from typing import Any

import numpy as np
import pytest

from omni_base.nodes.plumbing import conversions as cv


@cache
def _typestore() -> Any:
    typesys = pytest.importorskip(
        "rosbags.typesys", reason="rosbags (Jazzy message definitions without ROS) not installed"
    )
    return typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


class _RclpyTypes(dict):
    """The generated class of any ``pkg/msg/Name``, imported on first use."""

    def __missing__(self, msgtype: str) -> Any:
        package, _, name = msgtype.split("/")
        cls = getattr(importlib.import_module(f"{package}.msg"), name)
        self[msgtype] = cls
        return cls


def have_rclpy() -> bool:
    return importlib.util.find_spec("rclpy") is not None


@cache
def kit() -> cv.MessageKit:
    """A conversions.MessageKit of the Jazzy types: rclpy's classes (the nodes' own kit) where
    rclpy is installed, else rosbags'; skips the calling test where neither is."""
    if have_rclpy():
        from omni_base.nodes.plumbing.ros_messages import rclpy_kit

        nodes_kit = rclpy_kit()  # the nodes' own kit, with every other type the tests build
        return cv.MessageKit(
            _RclpyTypes(nodes_kit.types), nodes_kit.float64_sequence, nodes_kit.float32_sequence
        )
    return cv.MessageKit(
        types=_typestore().types, float64_sequence=lambda v: np.asarray(v, dtype=np.float64)
    )


def over_dds(msg: Any) -> Any:
    """Serialize to CDR and back, as a message crossing DDS would be."""
    if hasattr(msg, "__msgtype__"):  # a rosbags message
        store = _typestore()
        return store.deserialize_cdr(store.serialize_cdr(msg, msg.__msgtype__), msg.__msgtype__)
    from rclpy.serialization import deserialize_message, serialize_message

    return deserialize_message(serialize_message(msg), type(msg))


def byte_value(value: Any) -> int:
    """A ``byte`` field as a number: rclpy gives ``bytes`` of length 1, rosbags an int."""
    return value[0] if isinstance(value, bytes) else int(value)


# The fields of nav2_msgs' NavigateToPose and FollowPath feedback and result (Jazzy), for the
# typestore where nav2_msgs itself is absent.
_NAV2_DEFINITIONS = {
    "nav2_msgs/msg/NavigateToPose_Feedback": (
        "geometry_msgs/PoseStamped current_pose\n"
        "builtin_interfaces/Duration navigation_time\n"
        "builtin_interfaces/Duration estimated_time_remaining\n"
        "int16 number_of_recoveries\n"
        "float32 distance_remaining\n"
    ),
    "nav2_msgs/msg/NavigateToPose_Result": "uint16 NONE=0\nuint16 error_code\nstring error_msg\n",
    "nav2_msgs/msg/FollowPath_Feedback": "float32 distance_to_goal\nfloat32 speed\n",
    "nav2_msgs/msg/FollowPath_Result": (
        "std_msgs/Empty result\nuint16 error_code\nstring error_msg\n"
    ),
}


@cache
def nav2_types() -> dict[str, Any]:
    """``{"NavigateToPose_Feedback": cls, ...}``: nav2_msgs' own classes where rclpy is there
    (that test skips if nav2_msgs is not built), else the typestore's of the same fields."""
    if have_rclpy():
        action = pytest.importorskip("nav2_msgs.action", reason="nav2_msgs is not installed")
        return {
            f"{name}_{part}": getattr(getattr(action, name), part)
            for name in ("NavigateToPose", "FollowPath")
            for part in ("Feedback", "Result")
        }
    typesys = pytest.importorskip("rosbags.typesys", reason="rosbags not installed")
    store = _typestore()
    for name, text in _NAV2_DEFINITIONS.items():
        if name not in store.types:
            store.register(typesys.get_types_from_msg(text, name))
    return {name.rsplit("/", 1)[1]: store.types[name] for name in _NAV2_DEFINITIONS}
