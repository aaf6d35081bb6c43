"""Board clock → host clock for the serial backend's reports (docs/serial-protocol.md §8)."""

from __future__ import annotations

from omni_base.odometry import CounterUnwrapper


class BoardClock:
    """Board time (u32 µs, wrapping) → host time, using the smallest observed transport delay.

    Host time is the backend's clock, which ``BaseDriver`` feeds from a monotonic clock: a host
    clock step would otherwise be followed only at the drift allowance (hours for a step forward).

    offset = min over reports of (host receive time − board time): the report that travelled
    fastest bounds the delay best. The minimum is allowed to creep up by the drift allowance so a
    board clock slower than the host's is followed.
    """

    def __init__(self, drift_allowance: float) -> None:
        self._drift = drift_allowance
        self._unwrap = CounterUnwrapper(32)
        self._origin_us = 0
        self._offset_s: float | None = None
        self._last_board_us = 0
        self._last_board_s = 0.0

    @property
    def last_board_us(self) -> int:
        """The board time of the last report given to ``host_time``, unwrapped, in µs."""
        return self._last_board_us

    def host_time(self, board_time_us: int, rx_host_s: float) -> float:
        first = not self._unwrap.has_origin
        count = self._unwrap.update(board_time_us)
        if first:
            self._origin_us = board_time_us
        self._last_board_us = self._origin_us + count
        board_s = self._last_board_us * 1e-6
        candidate = rx_host_s - board_s
        if self._offset_s is None or candidate < self._offset_s:
            self._offset_s = candidate
        else:
            self._offset_s = min(
                candidate, self._offset_s + self._drift * (board_s - self._last_board_s)
            )
        self._last_board_s = board_s
        return board_s + self._offset_s

    def date(self, board_time_us: int, rx_host_s: float) -> tuple[float, int]:
        """Host time and unwrapped board µs of an instant near the last report (an IMU
        reading), without moving the mapping; before any report, ``rx_host_s`` itself."""
        if self._offset_s is None:
            return rx_host_s, board_time_us
        step = ((board_time_us - self._last_board_us + 2**31) & 0xFFFFFFFF) - 2**31
        board_us = self._last_board_us + step
        return board_us * 1e-6 + self._offset_s, board_us
