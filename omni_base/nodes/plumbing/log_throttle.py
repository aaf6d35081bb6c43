"""Per-message log lines throttled by what they are about, not by the line of code that logs.

A sender with a wrong frame at 10 Hz must not flood the log, yet a goal rejected
right after a cmd_vel rejection must still show. rclpy throttles per call site, and the nodes
log every decision through one call site, so they throttle here, by key, on a steady clock.
"""

from __future__ import annotations


class KeyedThrottle:
    """At most one line per key every ``period_s``; the next one says how many were held back."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self._last_s: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def admit(self, key: str | None, text: str, now_s: float) -> str | None:
        """The text to log now (with a count of held-back lines), or None to hold it back."""
        if key is None:
            return text
        last = self._last_s.get(key)
        if last is not None and 0.0 <= now_s - last < self.period_s:
            self._held[key] = self._held.get(key, 0) + 1
            return None
        self._last_s[key] = now_s
        held = self._held.pop(key, 0)
        return f"{text} (+{held} more '{key}' in the last {now_s - last:.1f} s)" if held else text
