"""Ctrl-C and SIGTERM as a request, never as an exception thrown into whatever is running.

A Python signal handler runs in the main thread between two bytecodes of *any* Python code,
including code that a C extension calls back into: rclpy converting a message inside
``take_message`` (pybind11 then turns the exception into ``RuntimeError: Unable to convert call
argument``), or ``destroy_node`` during teardown when a second SIGINT arrives (a terminal signals
the whole process group, and ``ros2 launch`` forwards one more). So the handler only records the
request and wakes the executor; the spin loops check it between two spins (``spin_once``) and end,
and the teardown runs in order. Further signals are absorbed.

Blocking calls that only a signal can end (``input()``) run inside ``interruptible()``: there,
and only there, the handler raises ``KeyboardInterrupt``.

No rclpy import: the logic is tested without ROS. The state is per process, as signal
dispositions are, so it lives in one module-level object.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class ShutdownRequested(KeyboardInterrupt):
    """Raised by ordinary code that saw the request (``check``), never by the signal handler.

    A KeyboardInterrupt, so code that already ends quietly on Ctrl-C ends quietly on it too.
    """


class _Request:
    """The signal received (None: none yet), and what the handler may do about it."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0
        self.interruptible = 0  # depth of interruptible() blocks
        self.wake: Any = None  # callable that wakes the executor, or None

    def handle(self, signum: int, frame: Any) -> None:
        self.signum = signum if self.signum is None else self.signum
        self.count += 1
        wake = self.wake
        if wake is not None:
            # Whatever goes wrong here (an executor already shut down) must not escape into
            # the code the signal interrupted.
            with contextlib.suppress(Exception):
                wake()
        if self.interruptible and self.count == 1:
            raise KeyboardInterrupt


_REQUEST = _Request()


def install(wake: Any = None) -> None:
    """Handle SIGINT and SIGTERM by recording them (and calling ``wake()``) from now on.

    The handlers stay until the process exits, so a signal during teardown or interpreter exit
    is absorbed too. A request made before (a signal while starting) is kept.
    """
    _REQUEST.wake = wake
    for signum in SIGNALS:
        signal.signal(signum, _REQUEST.handle)


def set_wake(wake: Any) -> None:
    """Replace what the handler calls to wake a waiting executor (None: nothing)."""
    _REQUEST.wake = wake


def requested() -> bool:
    """True once SIGINT or SIGTERM has arrived."""
    return _REQUEST.signum is not None


def exit_code(default: int) -> int:
    """128 + the signal that arrived (130 for SIGINT, 143 for SIGTERM), as a shell reports a
    program it stopped; ``default`` when none did (an interruption of another kind)."""
    return default if _REQUEST.signum is None else 128 + _REQUEST.signum


def signal_count() -> int:
    """How many SIGINT/SIGTERM arrived (tests, logs)."""
    return _REQUEST.count


def check() -> None:
    """Raise ShutdownRequested if a signal has arrived (call it between two spins)."""
    if _REQUEST.signum is not None:
        raise ShutdownRequested(signal.Signals(_REQUEST.signum).name)


def spin_once(executor: Any, timeout_sec: float) -> None:
    """One ``executor.spin_once`` for a wait loop; raises ``ShutdownRequested`` (a
    KeyboardInterrupt) when Ctrl-C or SIGTERM has arrived, from here, not from the handler."""
    check()
    executor.spin_once(timeout_sec=timeout_sec)
    check()


def reset() -> None:
    """Forget a request (tests; a process never needs it)."""
    _REQUEST.signum = None
    _REQUEST.count = 0


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """A block the first signal may end with KeyboardInterrupt (for ``input()`` and the like:
    pure Python or a plain system call, never an rclpy call)."""
    check()
    _REQUEST.interruptible += 1
    try:
        yield
    finally:
        _REQUEST.interruptible -= 1
