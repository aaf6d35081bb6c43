"""The serial backend's configuration: port, timing, and what to check against the board."""

from __future__ import annotations

import math
from dataclasses import dataclass

from omni_base.drivers import protocol as p
from omni_base.velocity_loop import VelocityLoopGains


@dataclass(frozen=True)
class SerialConfig:
    """Port and timing (s). ``counter_bits`` must equal the board's (checked at handshake); the
    encoder chain (ppr, and with a v1.1 board decoding factor and gear ratio) is checked when
    given (0: not checked), and a board speed limit below ``max_wheel_speed_rad_s`` is warned
    about. ``board_watchdog_s`` 0 asks for the board's default and accepts what it applies.
    ``velocity_gains``: the board's velocity-loop gains, sent (SET_GAINS) after every v1.1
    handshake and checked against its GAINS reply; None leaves the board's own."""

    port: str = "/dev/ttyUSB0"
    baudrate: int = 115200
    counter_bits: int = 32
    encoder_ppr: int = 0  # checked against HELLO_ACK's; 0: not checked
    decoding_factor: int = 0  # checked against a v1.1 HELLO_ACK's; 0: not checked
    gear_ratio: float = 0.0  # checked (×1000, rounded) against a v1.1 HELLO_ACK's; 0: not checked
    max_wheel_speed_rad_s: float = 0.0  # warn if the board's own limit is lower; 0: no check
    protocol_minor: int = p.PROTOCOL_MINOR  # the minor asked for first: 2, 1, or 0 (v1.0 only)
    board_watchdog_s: float = 0.2
    report_period_s: float = 0.01
    link_timeout_s: float = 0.5
    hello_interval_s: float = 0.2
    handshake_timeout_s: float = 1.0
    heartbeat_period_s: float = 0.2
    reconnect_initial_s: float = 0.05
    reconnect_max_s: float = 0.5
    # Upper bound on host/board clock drift; lets the delay estimate follow a slower board clock.
    clock_drift_allowance: float = 5e-4
    velocity_gains: VelocityLoopGains | None = None
    gains_reply_timeout_s: float = 0.3  # SET_GAINS unanswered this long is sent again
    # How the user gave the port, for the messages about it: the node's parameter, or the
    # command line's option (``--port`` of ``python -m omni_base.drivers.board_check``).
    port_source: str = "parameter 'serial.port'"

    def __post_init__(self) -> None:
        if not self.port:
            raise ValueError(f"{self.port_source} is empty")
        for name in (
            "report_period_s",
            "link_timeout_s",
            "hello_interval_s",
            "handshake_timeout_s",
            "heartbeat_period_s",
            "reconnect_initial_s",
            "reconnect_max_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"parameter 'serial.{name}' must be > 0, got {value!r}")
        if not (self.board_watchdog_s == 0.0 or 0.02 <= self.board_watchdog_s <= 2.0):
            raise ValueError(
                "parameter 'serial.board_watchdog_s' must be in [0.02, 2.0] (or 0: board default)"
            )
        if self.protocol_minor not in range(p.PROTOCOL_MINOR + 1):
            raise ValueError(
                f"protocol_minor must be 0 … {p.PROTOCOL_MINOR}, got {self.protocol_minor!r}"
            )
        for name in ("decoding_factor", "gear_ratio", "max_wheel_speed_rad_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be >= 0 (0: not checked), got {value!r}")
        if self.velocity_gains is not None:
            if not isinstance(self.velocity_gains, VelocityLoopGains):
                raise ValueError(
                    f"velocity_gains must be VelocityLoopGains, got {self.velocity_gains!r}"
                )
            self.velocity_gains.to_wire()  # a gain the wire cannot carry fails here, named
        if not 0.002 <= self.report_period_s <= 0.1:
            raise ValueError("parameter 'serial.report_period_s' must be in [0.002, 0.1]")
        if self.link_timeout_s < 5.0 * self.report_period_s:
            raise ValueError(
                f"parameter 'serial.link_timeout_s' ({self.link_timeout_s} s) must be at least 5 "
                f"report periods (5 × 'serial.report_period_s' = {5.0 * self.report_period_s} s)"
            )
