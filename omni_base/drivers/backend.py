"""The interface every motor backend (serial board, DA card) offers to ``BaseDriver``.

A backend is polled, never waited on: ``poll`` returns whatever encoder readings arrived since the
last call and ``write_wheel_speeds`` queues an output. Both return at once, so the node's timer
callback never blocks.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

from omni_base.gyro import ImuSample


class LinkState(enum.Enum):
    """Connection to the motor hardware."""

    DISCONNECTED = "disconnected"  # no device: motors are considered stopped
    CONNECTING = "connecting"  # device open, handshake not finished
    CONNECTED = "connected"  # commands reach the motors


class EncoderSample(NamedTuple):
    """Raw counters latched at host time ``t_s``.

    ``epoch`` increases whenever the counters restarted from an unknown origin (board reboot):
    the consumer must then take the next reading as a new origin instead of a difference.
    ``board_time_us`` is the latch instant on the board's own clock (integer µs as the board
    counts them, unwrapped, any origin; it restarts with ``epoch``) where the hardware reports one:
    a rate measured over it is free of the host's receive jitter, which the mapping to host time
    (``t_s``) can only bound, not remove. ``t_s`` dates a sample; rates use ``board_time_us``.
    """

    t_s: float
    raw_counts: tuple[int, ...]
    epoch: int
    board_time_us: int | None = None

    @property
    def board_time_s(self) -> float | None:
        """``board_time_us`` in seconds (None where the hardware has no clock of its own)."""
        return None if self.board_time_us is None else self.board_time_us * 1e-6


@dataclass
class BackendStatus:
    """Plain-data health of a backend, for diagnostics."""

    state: LinkState
    message: str
    frames_ok: int = 0
    frame_errors: int = 0
    frames_lost: int = 0
    board_faults: tuple[str, ...] = ()  # faults the hardware reports right now
    last_board_fault: str = ""  # most recent non-empty fault set, kept after it clears
    reconnects: int = 0
    reboots: int = 0
    details: dict[str, str] = field(default_factory=dict)


class MotorBackend(Protocol):
    """What ``BaseDriver`` needs from the hardware.

    A backend whose hardware has a wired e-stop (the serial board, docs/serial-protocol.md §6.10)
    also offers ``board_fault_flags`` (the latest fault bits, None while unknown) and
    ``clear_estop()`` (ask the board to clear its latched e-stop); ``BaseDriver`` looks them up
    and treats a backend without them as having none.
    """

    name: str
    counter_bits: int

    def poll(self, now_s: float) -> list[EncoderSample]: ...

    def write_wheel_speeds(self, wheel_speeds_rad_s: Sequence[float], now_s: float) -> None: ...

    def status(self) -> BackendStatus: ...

    def close(self) -> None: ...


@runtime_checkable
class ImuSource(Protocol):
    """A backend whose board also sends IMU samples (the serial protocol's IMU message):
    ``BaseDriver.update`` polls it before the encoder samples. ``t_s`` of each sample is on the
    clock of ``EncoderSample.t_s``; ``epoch`` changes when the board restarted."""

    def poll_imu(self, now_s: float) -> list[ImuSample]: ...
