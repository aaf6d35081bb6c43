"""ROS 2 Jazzy message types for the conversion tests: the real ones where rclpy is there.

On a Jazzy machine the tests run against the generated message classes and rclpy's CDR
serialization (issue 16.9: 35 tests skipped there for want of rosbags); only where ROS is absent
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
