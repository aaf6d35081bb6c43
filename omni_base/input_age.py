"""How old an input is, on two clocks, and whether its stamps move forward.

``Arrival`` keeps when an input last arrived on the node (ROS) clock and on a steady clock, and
calls it expired when either clock says so: a frozen, absent or jumping ROS clock can never keep
an old input alive. ``StampGuard`` accepts only stamps that move forward (and reports a new
timeline, such as a simulator reset, as a restart). Used by the controller's supervisor and by
the drivers' command watchdog.
"""

from __future__ import annotations

import math


def _expired(age_s: float, timeout_s: float) -> bool:
    """Older than the timeout, or from the "future": a clock that stepped back makes the age
    unknown, and an unknown age is a timeout, never a fresh input."""
    return age_s > timeout_s or age_s < 0.0


class Arrival:
    """When an input last arrived, on the node clock and on a steady clock.

    It is expired when either clock says it is older than the timeout (or the node clock says
    it is from the future): the steady clock catches a frozen node clock, the node clock a
    simulation that runs faster than real time.
    """

    __slots__ = ("now_s", "steady_s")

    def __init__(self) -> None:
        self.now_s: float | None = None
        self.steady_s: float | None = None

    @property
    def never(self) -> bool:
        return self.now_s is None

    def mark(self, now_s: float, steady_s: float | None) -> None:
        self.now_s, self.steady_s = now_s, now_s if steady_s is None else steady_s

    def expired(self, now_s: float, steady_s: float | None, timeout_s: float) -> bool:
        if self.now_s is None:
            return True
        steady = now_s if steady_s is None else steady_s
        return _expired(now_s - self.now_s, timeout_s) or steady - self.steady_s > timeout_s

    def age_s(self, steady_s: float | None, now_s: float) -> float:
        """The age to report: the steady clock's (meaningful whatever the node clock did)."""
        if self.now_s is None:
            return math.inf
        return (now_s if steady_s is None else steady_s) - self.steady_s


class StampGuard:
    """Accepts only stamps that move forward (integer nanoseconds, compared exactly).

    A stamp more than ``restart_after_s`` behind the last one is not a reordered message but a
    new timeline (a simulator reset, a bag played again): it is accepted and reported as a
    "restart", so the caller can drop its target instead of refusing odometry forever.
    """

    def __init__(self, restart_after_s: float = 1.0) -> None:
        self.last_ns: int | None = None
        self._restart_ns = int(restart_after_s * 1e9)

    def check(self, stamp_ns: int) -> str | None:
        """None for a new stamp; "duplicate", "backwards" (refused) or "restart" (accepted)."""
        last = self.last_ns
        if last is not None and stamp_ns <= last:
            if stamp_ns == last:
                return "duplicate"
            if last - stamp_ns <= self._restart_ns:
                return "backwards"
            self.last_ns = stamp_ns
            return "restart"
        self.last_ns = stamp_ns
        return None

    def reset(self) -> None:
        self.last_ns = None
