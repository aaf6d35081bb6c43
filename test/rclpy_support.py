"""Bounded waits for rclpy tests: spin until the very condition the test then asserts."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any


def spin_until(
    executor: Any, condition: Callable[[], bool], timeout_s: float, step_s: float = 0.02
) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout_s`` (monotonic) has passed."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            return False
        executor.spin_once(timeout_sec=min(step_s, remaining))
    return True


def spin_for(executor: Any, duration_s: float, each: Callable[[], None] = lambda: None) -> None:
    """Spin for ``duration_s`` (monotonic), calling ``each()`` before every spin."""
    deadline = time.monotonic() + duration_s
    while time.monotonic() < deadline:
        each()
        executor.spin_once(timeout_sec=0.02)
