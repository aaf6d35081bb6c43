"""Test-wide settings and the rclpy fixture.

Property tests are deterministic (same examples every run) and untimed. Tests that need ROS 2
take the ``rclpy`` fixture: where rclpy is missing each of them skips on its own, because
launch_testing's pytest plugin imports every module while collecting and a skip at import time
would skip the whole directory (test_collection.py checks that no module does).
"""

from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import settings

# Derandomized so CI and every developer see the same examples; no deadline, because a loaded
# 2-core machine makes per-example timing meaningless (speed lives in bench/, not in tests).
settings.register_profile("omni_base", derandomize=True, deadline=None)
settings.load_profile("omni_base")


@pytest.fixture
def rclpy() -> Iterator[Any]:
    """rclpy, initialised for this test and shut down after it (skips where ROS 2 is absent)."""
    module = pytest.importorskip("rclpy", reason="needs ROS 2 Jazzy (rclpy): run by colcon test")
    module.init()
    try:
        yield module
    finally:
        module.try_shutdown()


@pytest.fixture
def nav2_actions(rclpy: Any) -> Any:
    """nav2_msgs.action with rclpy initialised (skips where rclpy or nav2_msgs is absent)."""
    return pytest.importorskip(
        "nav2_msgs.action", reason="needs nav2_msgs (ros-jazzy-nav2-msgs): run by colcon test"
    )
