"""Test-wide settings and the rclpy fixture.

Property tests are deterministic (same examples every run) and untimed. Tests that need ROS 2
take the ``rclpy`` fixture: where rclpy is missing each of them skips on its own, because
launch_testing's pytest plugin imports every module while collecting and a skip at import time
would skip the whole directory (test_collection.py checks that no module does).
"""

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

# Derandomized so CI and every developer see the same examples; no deadline, because a loaded
# 2-core machine makes per-example timing meaningless (speed lives in bench/, not in tests).
settings.register_profile("omni_base", derandomize=True, deadline=None)
settings.load_profile("omni_base")

# Child processes (`python -m omni_base...`, the nodes a test starts) import the tree under test,
# whatever installed it: `colcon build --symlink-install` leaves only a develop-mode .pth in the
# install space, which Python reads from site directories, never from PYTHONPATH, so a child of
# `colcon test` found no omni_base at all (about 80 failures on Jazzy).
_TREE = str(Path(__file__).resolve().parents[1])
if _TREE not in os.environ.get("PYTHONPATH", "").split(os.pathsep):
    os.environ["PYTHONPATH"] = os.pathsep.join(
        p for p in (_TREE, os.environ.get("PYTHONPATH", "")) if p
    )


@pytest.fixture
def rclpy() -> Iterator[Any]:
    """rclpy, initialised for this test and shut down after it (skips where ROS 2 is absent)."""
    module = pytest.importorskip("rclpy", reason="needs ROS 2 Jazzy (rclpy): run by colcon test")
    module.init()
    try:
        yield module
    finally:
        module.try_shutdown()
