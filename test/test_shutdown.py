"""Ctrl-C / SIGTERM as a recorded request (omni_base.nodes.plumbing.shutdown; no ROS needed).

The handler must never raise into the code it interrupts (a KeyboardInterrupt inside
rclpy's take_message became a pybind11 RuntimeError, a second SIGINT one in destroy_node); only
an ``interruptible()`` block (``input()``) may be ended by the first signal.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from omni_base.nodes.plumbing import shutdown


@pytest.fixture
def handlers() -> Iterator[None]:
    saved = {s: signal.getsignal(s) for s in shutdown.SIGNALS}
    shutdown.reset()
    try:
        yield
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
        shutdown.set_wake(None)
        shutdown.reset()


class Executor:
    """Counts spins and wake-ups, as the real executor's spin_once and wake would see them."""

    def __init__(self) -> None:
        self.spins = 0
        self.wakes = 0

    def spin_once(self, timeout_sec: float) -> None:
        self.spins += 1

    def wake(self) -> None:
        self.wakes += 1


def test_any_number_of_signals_is_recorded_and_nothing_raises(handlers: None) -> None:
    executor = Executor()
    shutdown.install(executor.wake)
    assert not shutdown.requested()
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGINT, signal.SIGINT):
        signal.raise_signal(signum)  # would be a KeyboardInterrupt here with the old handler
    assert shutdown.requested()
    assert shutdown.signal_count() == 4
    assert executor.wakes == 4  # each signal wakes a waiting executor at once


def test_the_spin_loop_sees_the_request_between_two_spins(handlers: None) -> None:
    executor = Executor()
    shutdown.install()
    shutdown.spin_once(executor, 0.01)
    assert executor.spins == 1
    signal.raise_signal(signal.SIGINT)
    with pytest.raises(shutdown.ShutdownRequested):
        shutdown.spin_once(executor, 0.01)
    assert executor.spins == 1  # no further spin once the request is known
    with pytest.raises(KeyboardInterrupt):  # what the tools already end quietly on
        shutdown.check()


def test_a_wake_that_fails_does_not_escape_the_handler(handlers: None) -> None:
    def broken() -> None:
        raise RuntimeError("executor already shut down")

    shutdown.install(broken)
    signal.raise_signal(signal.SIGTERM)
    assert shutdown.requested()


def test_only_an_interruptible_block_is_ended_and_only_by_the_first_signal(
    handlers: None,
) -> None:
    shutdown.install()
    reached_after_signal = False
    with pytest.raises(KeyboardInterrupt), shutdown.interruptible():
        signal.raise_signal(signal.SIGINT)
        reached_after_signal = True
    assert not reached_after_signal
    # Outside the block, and for every later signal, the handler only counts.
    signal.raise_signal(signal.SIGINT)
    assert shutdown.signal_count() == 2
    with pytest.raises(shutdown.ShutdownRequested), shutdown.interruptible():
        pass  # a request made before the block ends it on entry
