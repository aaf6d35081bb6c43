"""Serial backend: the host side of protocol v1.3 … v1.0 (docs/serial-protocol.md), pyserial.

Everything happens inside ``poll(now_s)`` and ``write_wheel_speeds(...)``, which only ever do
non-blocking reads (``timeout=0``) and writes, so a ROS timer can call them. Writes go to the file
descriptor with ``os.write`` (pyserial 3.5's ``write`` with ``write_timeout=0`` spins forever on
EAGAIN when the board stops reading); a frame that does not fit, or that would queue behind more
than ``_MAX_QUEUED_BYTES`` already waiting, is dropped and counted, and output blocked for
``link_timeout_s`` means the link is lost. A state machine handles connect → handshake → connected
→ link lost → back-off → reconnect. The handshake asks for v1.3 (6-byte HELLO, minor 3; an older
board answers its own minor) and falls back to v1.0 when the board answers in v1.0 or not at all
(§9). A v1.3 board with an IMU sends IMU_REPORT: ``poll_imu`` hands its samples to ``BaseDriver``.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import serial

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import BackendStatus, EncoderSample, LinkState
from omni_base.drivers.board_imu import BoardImu
from omni_base.gyro import ImuSample
from omni_base.odometry import CounterUnwrapper
from omni_base.velocity_loop import VelocityLoopGains

try:
    from termios import error as _termios_error
except ImportError:  # not a POSIX host
    _termios_error = OSError

_READ_CHUNK = 4096
# What flushing a port that is already gone raises (termios.error is not an OSError).
_FLUSH_ERRORS = (serial.SerialException, OSError, AttributeError, _termios_error)
# More than this already waiting in the kernel's output queue: the board is not keeping up, and a
# command queued behind it would reach the motors late. Drop instead (a few frames' worth).
_MAX_QUEUED_BYTES = 256
_CLOSE_DRAIN_S = 0.05  # close() waits this long at most for its STOP to leave the port
# Reboot detection from the board clock (see SerialBackend._note_boot).
BOARD_TIME_BACK_TOLERANCE_S = 0.005
BOARD_TIME_AHEAD_TOLERANCE_S = 2.0
_BOARD_TIME_HALF_S = 2**31 * 1e-6  # beyond half the u32 µs range a step is ambiguous
# Unanswered 6-byte HELLOs before falling back to the 5-byte one (a v1.0 board drops them).
V1_1_HELLO_TRIES = 3


def fault_names(flags: int) -> tuple[str, ...]:
    """Names of the set fault bits (unknown bits as ``BIT<n>``)."""
    names = []
    for bit in range(16):
        if flags & (1 << bit):
            try:
                names.append(p.Fault(1 << bit).name or f"BIT{bit}")
            except ValueError:
                names.append(f"BIT{bit}")
    return tuple(names)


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


class SerialBackend:
    """Protocol v1 host. Implements ``MotorBackend``; see docs/serial-protocol.md §8."""

    name = "serial"

    def __init__(
        self,
        config: SerialConfig | None = None,
        open_port: Callable[..., Any] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.config = SerialConfig() if config is None else config
        self.counter_bits = self.config.counter_bits
        self._open_port = open_port or serial.serial_for_url
        self._log = log or (lambda _msg: None)
        self._port: Any = None
        self._state = LinkState.DISCONNECTED
        self._message = "not connected yet"
        self._parser = p.FrameParser()
        self._tx_seq = 0
        self._rx_seq: int | None = None
        self._frames_lost = 0
        self._decode_errors = 0
        self._next_attempt_s = -math.inf
        self._backoff_s = self.config.reconnect_initial_s
        self._opened_s = 0.0
        self._last_rx_s = 0.0
        self._last_hello_s = -math.inf
        self._last_heartbeat_s = -math.inf
        self._boot_id: int | None = None
        self._board_time_us: int | None = None  # latest board time seen in this boot
        self._board_time_rx_s = 0.0
        self._epoch = 0
        self._clock = BoardClock(self.config.clock_drift_allowance)
        self._reconnects = 0
        self._reboots = 0
        self._connections = 0
        self.board_info: p.HelloAck | None = None
        self.board_gains: p.Gains | None = None  # v1.1: the velocity-loop gains in effect
        self.last_status: p.Status | None = None
        self._hello_minor: int | None = None  # None: 5-byte HELLO; else the minor asked for
        self._hellos_unanswered = 0
        self._last_fault = ""
        self._tx_dropped = 0
        self._tx_blocked_since: float | None = None
        # Velocity-loop gains (v1.1): what we ask for, whether the board has confirmed them.
        self._gains_wanted: VelocityLoopGains | None = self.config.velocity_gains
        self._gains_sent_s: float | None = None  # a SET_GAINS awaiting its GAINS reply
        self._gains_skip_handshake_reply = False  # the GAINS that follows HELLO_ACK v1.1
        self._gains_state = "not set (the board's own)" if self._gains_wanted is None else "pending"
        self._gains_v10_warned = False
        # The board's IMU (v1.3): None when the handshake said it has none.
        self._imu: BoardImu | None = None
        self._imu_samples: list[ImuSample] = []

    # --- public --------------------------------------------------------------------------------
    @property
    def state(self) -> LinkState:
        return self._state

    def poll(self, now_s: float) -> list[EncoderSample]:
        """Advance the connection state machine and return the encoder reports received."""
        if self._port is None:
            if now_s >= self._next_attempt_s:
                self._try_open(now_s)
            if self._port is None:
                return []
        samples: list[EncoderSample] = []
        try:
            data = self._port.read(_READ_CHUNK)
        except (serial.SerialException, OSError) as exc:
            self._lose(now_s, f"read failed on {self.config.port}: {exc}")
            return samples
        # The inter-byte timeout (§2.1) only on a read that returned nothing: bytes read together
        # may have arrived far apart, but nothing has arrived since the last read.
        frames = (
            self._parser.feed(data, now_s, expire=False) if data else self._parser.expire(now_s)
        )
        for frame in frames:
            self._handle(frame, now_s, samples)
            if self._port is None:
                return samples
        self._timers(now_s)
        return samples

    def poll_imu(self, now_s: float) -> list[ImuSample]:
        """The IMU samples received since the last call (``ImuSource``; none from a board
        without the part or below v1.3). ``BaseDriver`` calls it right after ``poll``."""
        samples, self._imu_samples = self._imu_samples, []
        return samples

    def write_wheel_speeds(self, wheel_speeds_rad_s: Sequence[float], now_s: float) -> None:
        """Send the speeds when connected; otherwise nothing moves, so nothing is sent."""
        if self._state is not LinkState.CONNECTED:
            return
        try:
            message = p.SetWheelVelocities.from_rad_s(wheel_speeds_rad_s)
        except p.ProtocolError as exc:
            self._log(f"not sending wheel speeds {tuple(wheel_speeds_rad_s)}: {exc}; sending STOP")
            self._send(p.Stop(), now_s)
            return
        self._send(message, now_s)

    def set_velocity_gains(self, gains: VelocityLoopGains | None, now_s: float) -> None:
        """Ask for these board loop gains now (if connected in v1.1) and after every handshake.

        None: stop asking (the board keeps what it has until it reboots). The board's GAINS reply
        lands in ``board_gains``; ``gains_confirmed`` says whether it equals the request.
        """
        if gains is not None:
            gains.to_wire()
        self._gains_wanted = gains
        if gains is None:
            self._gains_sent_s = None
            self._gains_state = "not set (the board's own)"
            return
        self._gains_state = "pending"
        if self._state is LinkState.CONNECTED and self._board_takes_gains():
            self._gains_skip_handshake_reply = False
            self._send_gains(now_s)

    @property
    def gains_confirmed(self) -> bool:
        """The board's last GAINS equals the gains asked for (False when none asked for)."""
        wanted, got = self._gains_wanted, self.board_gains
        return wanted is not None and got is not None and self._same_gains(got, wanted)

    @property
    def gains_state(self) -> str:
        """One line: confirmed, pending, a mismatch, or why the board cannot take gains."""
        return self._gains_state

    @property
    def board_fault_flags(self) -> int | None:
        """The fault bits of the board's latest STATUS while connected, else None (unknown)."""
        board = self.last_status
        if board is None or self._state is not LinkState.CONNECTED:
            return None
        return board.fault_flags

    @property
    def supply_v(self) -> float | None:
        """The supply the board measures (v1.2 STATUS), volts; None while unknown."""
        board = self.last_status
        if board is None or self._state is not LinkState.CONNECTED:
            return None
        return board.supply_v

    def clear_estop(self) -> str | None:
        """Ask the board to clear its latched wired e-stop (§6.10): a HELLO, which clears ESTOP
        when the loop is closed. Returns why it cannot now (not connected, loop open), or None
        when the HELLO is on its way (the next STATUS tells whether it cleared)."""
        flags = self.board_fault_flags
        if flags is None:
            return f"the board on {self.config.port} is not connected"
        if flags & p.Fault.ESTOP_OPEN:
            return "the wired e-stop loop is open: close it first"
        if flags & p.Fault.ESTOP:
            self._log("clearing the board's wired e-stop (HELLO)")
            self._rehandshake(self._last_rx_s, "clearing the wired e-stop; handshaking again")
        return None

    def stop(self, now_s: float) -> None:
        if self._state is LinkState.CONNECTED:
            self._send(p.Stop(), now_s)

    def close(self) -> None:
        """STOP the motors (best effort) and release the port."""
        if self._port is not None:
            drained = True
            if self._state is LinkState.CONNECTED:
                self._send(p.Stop(), self._last_rx_s)
                # Let the STOP out before unsent output is dropped.
                drained = self._drain(_CLOSE_DRAIN_S)
            # Flushing output that has left discards, on a pty, what the other end has not read
            # yet: flush only when something is stuck (a board that stopped reading).
            self._close_port(discard_output=not drained)
        self._state = LinkState.DISCONNECTED
        self._message = "closed"

    def status(self) -> BackendStatus:
        stats = self._parser.stats
        board = self.last_status
        faults = (
            fault_names(board.fault_flags) if board and self._state is LinkState.CONNECTED else ()
        )
        details = {"port": self.config.port, "tx_frames_dropped": str(self._tx_dropped)}
        if self.board_info is not None:
            info = self.board_info
            details.update(
                protocol=f"{info.protocol_version}.{info.minor_version or 0}",
                firmware=f"{info.firmware_major}.{info.firmware_minor}",
                boot_id=f"0x{info.boot_id:08x}",
                board_watchdog_ms=str(info.watchdog_ms),
                report_period_ms=str(info.report_period_ms),
                counter_bits=str(info.counter_bits),
            )
            if info.extended:
                details.update(
                    decoding_factor=str(info.decoding_factor),
                    gear_ratio=f"{(info.gear_ratio_milli or 0) / 1000:.3f}",
                    board_max_wheel_speed_rad_s=f"{(info.max_wheel_speed_mrad_s or 0) / 1000:.3f}",
                )
        if self.board_gains is not None:
            details["board_gains"] = " ".join(f"{g:.4f}" for g in self.board_gains.gains)
        if self._gains_wanted is not None:
            g = self._gains_wanted
            details["requested_gains"] = f"{g.kff:.4f} {g.kp:.4f} {g.ki:.4f}"
        details["gains"] = self._gains_state
        details["board_state"] = "unknown" if board is None else _state_name(board.state)
        if self.board_info is not None and self.board_info.imu_part is not None:
            info = self.board_info
            part = info.imu_part
            name = p.ImuPart(part).name if part in set(p.ImuPart) else f"part {part}"
            details["imu"] = (
                f"{name} every {info.imu_period_ms} ms" if info.has_imu else "none on the board"
            )
            if self._imu is not None and (self._imu.read_errors or self._imu.saturated):
                details["imu_read_errors"] = str(self._imu.read_errors)
                details["imu_saturated_reports"] = str(self._imu.saturated)
        if self.board_info is not None and self.board_info.supply_nominal_mv is not None:
            details["supply_nominal_v"] = f"{self.board_info.supply_nominal_mv / 1000:.2f}"
            details["undervoltage_v"] = f"{(self.board_info.undervoltage_mv or 0) / 1000:.2f}"
        if board is not None:
            details["board_rx_errors"] = str(board.rx_error_count)
            if board.supply_mv is not None:
                details["supply_v"] = (
                    f"{board.supply_mv / 1000:.2f}" if board.supply_mv else "not measured yet"
                )
            details["board_applied_mrad_s"] = " ".join(str(v) for v in board.applied_speeds_mrad_s)
        return BackendStatus(
            state=self._state,
            message=self._message,
            frames_ok=stats.frames,
            frame_errors=stats.errors + self._decode_errors,
            frames_lost=self._frames_lost,
            board_faults=faults,
            last_board_fault=self._last_fault,
            reconnects=self._reconnects,
            reboots=self._reboots,
            details=details,
        )

    # --- connection ----------------------------------------------------------------------------
    def _try_open(self, now_s: float) -> None:
        cfg = self.config
        try:
            port = self._open_port(cfg.port, baudrate=cfg.baudrate, timeout=0, write_timeout=0)
        except (serial.SerialException, OSError, ValueError) as exc:
            self._schedule_retry(now_s, f"cannot open {cfg.port} ({cfg.port_source}): {exc}")
            return
        self._port = port
        with contextlib.suppress(serial.SerialException, OSError):
            port.reset_input_buffer()  # bytes from before we were listening are stale
        self._parser.reset()
        self._tx_seq = 0
        self._rx_seq = None
        with contextlib.suppress(*_FLUSH_ERRORS):
            port.reset_output_buffer()  # nor may old commands reach the board late
        self._opened_s = now_s
        self._last_rx_s = now_s
        self._start_handshake()
        self._tx_blocked_since = None
        # The transport delay may differ after a replug; the boot and its clock carry over, to
        # catch a board that rebooted while unplugged.
        self._clock = BoardClock(self.config.clock_drift_allowance)
        self._state = LinkState.CONNECTING
        self._message = f"handshaking on {cfg.port}"
        if self._connections:
            self._reconnects += 1
        self._connections += 1
        self._timers(now_s)

    def _schedule_retry(self, now_s: float, message: str) -> None:
        if message != self._message:
            self._log(message)
        self._message = message
        self._state = LinkState.DISCONNECTED
        self._next_attempt_s = now_s + self._backoff_s
        self._backoff_s = min(self._backoff_s * 2.0, self.config.reconnect_max_s)

    def _drain(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the output queue to empty; True if it did."""
        deadline = time.monotonic() + timeout_s
        try:
            while self._port.out_waiting:
                if time.monotonic() >= deadline:
                    return False
                time.sleep(0.002)
        except (*_FLUSH_ERRORS, NotImplementedError):
            return False
        return True

    def _close_port(self, discard_output: bool = True) -> None:
        port, self._port = self._port, None
        if port is not None:
            # Discard unsent output first: closing a tty waits for it to drain (up to 30 s on a
            # USB serial port whose device stopped reading).
            if discard_output:
                with contextlib.suppress(*_FLUSH_ERRORS):
                    port.reset_output_buffer()
            with contextlib.suppress(serial.SerialException, OSError):
                port.close()

    def _lose(self, now_s: float, reason: str) -> None:
        """Link gone: the motors are considered stopped; reconnect after a back-off."""
        self._close_port()
        self.last_status = None  # whatever the board said last no longer holds
        self._schedule_retry(now_s, f"link lost: {reason}")

    def _timers(self, now_s: float) -> None:
        cfg = self.config
        if self._port is None:
            return
        if self._state is LinkState.CONNECTING:
            if now_s - self._opened_s > cfg.handshake_timeout_s:
                self._close_port()
                self._schedule_retry(
                    now_s,
                    f"no HELLO_ACK from the board on {cfg.port} in {cfg.handshake_timeout_s} s",
                )
                return
            if now_s - self._last_hello_s >= cfg.hello_interval_s:
                if self._hello_minor is not None and self._hellos_unanswered >= V1_1_HELLO_TRIES:
                    self._log(
                        f"no answer to {V1_1_HELLO_TRIES} v1.1 HELLOs on {cfg.port}: "
                        "trying v1.0 (an older firmware)"
                    )
                    self._hello_minor = None
                hello = p.Hello(
                    p.PROTOCOL_VERSION,
                    round(cfg.board_watchdog_s * 1000),
                    round(cfg.report_period_s * 1000),
                    self._hello_minor,
                )
                self._last_hello_s = now_s
                self._hellos_unanswered += 1
                self._send(hello, now_s)
            return
        blocked = self._tx_blocked_since
        if blocked is not None and now_s - blocked > cfg.link_timeout_s:
            self._lose(
                now_s,
                f"the board has not read its input for {cfg.link_timeout_s} s "
                f"(serial output blocked, {self._tx_dropped} frames dropped)",
            )
            return
        if now_s - self._last_rx_s > cfg.link_timeout_s:
            self._lose(now_s, f"no valid frame from the board for {cfg.link_timeout_s} s")
            return
        if now_s - self._last_heartbeat_s >= cfg.heartbeat_period_s:
            self._last_heartbeat_s = now_s
            self._send(p.Heartbeat(int(now_s * 1000)), now_s)
        sent = self._gains_sent_s
        if sent is not None and now_s - sent > cfg.gains_reply_timeout_s:
            self._log("no GAINS reply to SET_GAINS: sending it again")
            self._gains_skip_handshake_reply = False
            self._send_gains(now_s)

    def _send(self, message: p.Message, now_s: float) -> None:
        if self._port is None:
            return
        frame = p.encode_message(message, self._tx_seq)
        self._tx_seq = (self._tx_seq + 1) & 0xFF
        try:
            written = self._write_nonblocking(frame)
        except (serial.SerialException, OSError) as exc:
            self._lose(now_s, f"write failed on {self.config.port}: {exc}")
            return
        if written >= len(frame):
            if self._tx_blocked_since is not None:
                self._log(f"serial output to {self.config.port} flowing again")
            self._tx_blocked_since = None
            return
        # Not (completely) sent: the board is not reading. A truncated frame is resynchronized on.
        self._tx_dropped += 1
        if self._tx_blocked_since is None:
            self._tx_blocked_since = now_s
            self._log(
                f"serial output to {self.config.port} is not draining (board not reading?): "
                "dropping frames"
            )

    def _write_nonblocking(self, frame: bytes) -> int:
        """Bytes of ``frame`` written without waiting; 0 when the output queue is backed up."""
        port = self._port
        try:
            queued = port.out_waiting
        except (*_FLUSH_ERRORS, NotImplementedError):
            queued = 0
        if queued and queued + len(frame) > _MAX_QUEUED_BYTES:
            return 0
        try:
            fd = port.fileno()
        except (OSError, ValueError, AttributeError):  # a URL port (loop://, …) has no fd
            written = port.write(frame)
            return len(frame) if written is None else written
        try:
            return os.write(fd, frame)
        except (BlockingIOError, InterruptedError):
            return 0

    # --- receiving -----------------------------------------------------------------------------
    def _handle(self, frame: p.Frame, now_s: float, samples: list[EncoderSample]) -> None:
        try:
            message = p.decode_message(frame, to_board=False)
        except p.ProtocolError:
            self._decode_errors += 1
            return
        self._last_rx_s = now_s
        if isinstance(message, (p.EncoderReport, p.Status, p.ImuReport)):
            self._note_boot(message.boot_id, now_s, message.board_time_us)  # may restart seq
        if self._rx_seq is not None:
            self._frames_lost += (frame.seq - self._rx_seq - 1) & 0xFF
        self._rx_seq = frame.seq
        if isinstance(message, p.HelloAck):
            self._on_hello_ack(message, now_s)
        elif isinstance(message, p.Gains):
            self._on_gains(message)
        elif isinstance(message, p.EncoderReport):
            t_s = self._clock.host_time(message.board_time_us, now_s)
            mask = (1 << self.counter_bits) - 1
            counts = tuple(c & mask for c in message.counts)
            samples.append(EncoderSample(t_s, counts, self._epoch, self._clock.last_board_us))
        elif isinstance(message, p.ImuReport):
            if self._imu is not None and self._state is LinkState.CONNECTED:
                t_s, board_us = self._clock.date(message.board_time_us, now_s)
                sample = self._imu.sample(message, t_s, board_us, self._epoch)
                if sample is not None:
                    self._imu_samples.append(sample)
        elif isinstance(message, p.Status):
            if self._state is LinkState.CONNECTED and (
                message.state == p.BoardState.BOOTED or message.fault_flags & p.Fault.NOT_CONFIGURED
            ):
                # Frames arrive in order, so this STATUS was sent after our HELLO_ACK: the board
                # lost its configuration (a reset that kept its boot id and clock?).
                self._log("the board reports it is not configured; handshaking again")
                self._rehandshake(now_s, "board not configured; handshaking again")
            self.last_status = message
            names = fault_names(message.fault_flags & ~int(p.Fault.RX_ERRORS))
            if names:
                self._last_fault = " ".join(names)

    def _note_boot(self, boot_id: int, now_s: float, board_time_us: int | None = None) -> None:
        """Detect a board reboot from the boot id every report and status carries, and from the
        board's clock: within one boot it never goes back (beyond reordering of reports and
        STATUS) nor ahead of the host's by far, so either means a reboot the boot id missed
        (a firmware without an entropy source drawing the same id every boot)."""
        reason = None
        if boot_id != self._boot_id:
            if self._boot_id is not None:
                reason = f"boot id 0x{self._boot_id:08x} → 0x{boot_id:08x}"
        elif board_time_us is not None and self._board_time_us is not None:
            step_s = (((board_time_us - self._board_time_us + 2**31) & 0xFFFFFFFF) - 2**31) * 1e-6
            host_s = now_s - self._board_time_rx_s
            if step_s < -BOARD_TIME_BACK_TOLERANCE_S:
                reason = f"board time went back {-step_s:.3f} s, boot id unchanged"
            elif step_s > host_s + BOARD_TIME_AHEAD_TOLERANCE_S and host_s < _BOARD_TIME_HALF_S:
                reason = f"board time jumped {step_s:.1f} s in {host_s:.1f} s, boot id unchanged"
            elif step_s <= 0.0:
                board_time_us = None  # a STATUS a little older than the last report: keep the max
        if reason is not None:
            self._reboots += 1
            self._log(f"board rebooted ({reason})")
        if boot_id != self._boot_id or reason is not None:
            self._new_boot(boot_id)
            if self._state is LinkState.CONNECTED:
                # A rebooted board ignores motion commands until it has been greeted again.
                self._rehandshake(now_s, "board rebooted; handshaking again")
        if board_time_us is not None:
            self._board_time_us, self._board_time_rx_s = board_time_us, now_s

    def _rehandshake(self, now_s: float, message: str) -> None:
        self._state = LinkState.CONNECTING
        self._message = message
        self._opened_s = now_s
        self._start_handshake()

    def _start_handshake(self) -> None:
        self._last_hello_s = -math.inf
        self._hello_minor = self.config.protocol_minor or None
        self._hellos_unanswered = 0

    def _new_boot(self, boot_id: int) -> None:
        self._boot_id = boot_id
        self._board_time_us = None
        self._epoch += 1
        self._clock = BoardClock(self.config.clock_drift_allowance)
        self._rx_seq = None  # the board's sequence numbers restart at 0
        self.last_status = None
        if self._imu is not None:
            self._imu.restart()

    def _on_hello_ack(self, ack: p.HelloAck, now_s: float) -> None:
        if self._state is not LinkState.CONNECTING:
            return
        cfg = self.config
        if self._hello_minor is not None and not ack.extended:
            # A board answering in v1.0: greet it in v1.0 from now on (its answer is valid).
            self._hello_minor = None
        problem = self._handshake_problem(ack)
        if problem is not None:
            self._close_port()
            self._backoff_s = cfg.reconnect_max_s
            self._schedule_retry(now_s, f"handshake refused: {problem}")
            return
        self._warn_about_settings(ack)
        self._note_boot(ack.boot_id, now_s)
        self.board_info = ack
        self._imu = BoardImu(ack) if ack.has_imu else None
        if not ack.extended or not ack.minor_version:
            self.board_gains = None
        self._state = LinkState.CONNECTED
        self._backoff_s = cfg.reconnect_initial_s
        self._last_heartbeat_s = -math.inf
        version = f"v1.{ack.minor_version or 0}"
        self._message = (
            f"connected on {cfg.port} ({version}): firmware "
            f"{ack.firmware_major}.{ack.firmware_minor}, boot 0x{ack.boot_id:08x}"
        )
        self._log(self._message)
        self._gains_after_handshake(now_s)

    # --- velocity-loop gains (v1.1) ------------------------------------------------------------
    def _board_takes_gains(self) -> bool:
        info = self.board_info
        return info is not None and info.extended and bool(info.minor_version)

    def _gains_after_handshake(self, now_s: float) -> None:
        """Every handshake (first, reconnect, after a reboot) sends the gains again."""
        self._gains_sent_s = None
        if self._gains_wanted is None:
            return
        if not self._board_takes_gains():
            self._gains_state = "not settable: a v1.0 board keeps its compiled-in gains"
            if not self._gains_v10_warned:
                self._gains_v10_warned = True
                self._log(
                    f"warning: the board on {self.config.port} speaks protocol v1.0 and cannot "
                    "take the velocity-loop gains (parameters 'serial.velocity_loop.*'): it runs "
                    "its compiled-in gains; update its firmware to v1.1 to set them"
                )
            return
        # The board sends its gains in effect right after a v1.1 HELLO_ACK, before it reads
        # our SET_GAINS: that first GAINS is not the reply.
        self._gains_skip_handshake_reply = True
        self._gains_state = "pending"
        self._send_gains(now_s)

    def _send_gains(self, now_s: float) -> None:
        wanted = self._gains_wanted
        if wanted is None:
            return
        self._gains_sent_s = now_s
        self._send(p.SetGains(*wanted.to_wire()), now_s)

    @staticmethod
    def _same_gains(got: p.Gains, wanted: VelocityLoopGains) -> bool:
        return (got.kff_e4, got.kp_e4, got.ki_e4) == wanted.to_wire()

    def _on_gains(self, message: p.Gains) -> None:
        self.board_gains = message
        wanted = self._gains_wanted
        if wanted is None or self._gains_sent_s is None:
            return
        if self._same_gains(message, wanted):
            self._gains_sent_s = None
            self._gains_skip_handshake_reply = False
            if self._gains_state != "confirmed":
                self._log(
                    f"board velocity-loop gains set: kff {wanted.kff:.4f}, kp {wanted.kp:.4f}, "
                    f"ki {wanted.ki:.4f}"
                )
            self._gains_state = "confirmed"
            return
        if self._gains_skip_handshake_reply:
            self._gains_skip_handshake_reply = False
            return
        self._gains_sent_s = None
        kff, kp, ki = message.gains
        self._gains_state = (
            f"mismatch: asked {wanted.kff:.4f} {wanted.kp:.4f} {wanted.ki:.4f}, board applies "
            f"{kff:.4f} {kp:.4f} {ki:.4f}"
        )
        self._log(f"warning: board velocity-loop gains {self._gains_state} (clamped by the board)")

    def _handshake_problem(self, ack: p.HelloAck) -> str | None:
        """Why this HELLO_ACK cannot be driven with the configured parameters, or None."""
        cfg = self.config
        asked_watchdog_ms = round(cfg.board_watchdog_s * 1000)
        problem = None
        if not ack.accepted or ack.protocol_version != p.PROTOCOL_VERSION:
            problem = (
                f"board speaks protocol v{ack.protocol_version}, host v{p.PROTOCOL_VERSION} "
                "(update the firmware or the driver)"
            )
        elif ack.n_wheels != p.N_WHEELS:
            problem = f"board drives {ack.n_wheels} wheels, the driver needs {p.N_WHEELS}"
        elif ack.counter_bits != cfg.counter_bits:
            problem = (
                f"board has {ack.counter_bits}-bit counters but parameter "
                f"'encoder_counter_bits' is {cfg.counter_bits}"
            )
        elif cfg.encoder_ppr and ack.encoder_ppr != cfg.encoder_ppr:
            problem = (
                f"board has {ack.encoder_ppr} ppr encoders but parameter 'encoder_ppr' is "
                f"{cfg.encoder_ppr}"
            )
        elif asked_watchdog_ms and ack.watchdog_ms != asked_watchdog_ms:
            # Asking 0 means "the board's default": whatever it applied is the answer.
            problem = (
                f"board applied a {ack.watchdog_ms} ms watchdog but parameter "
                f"'serial.board_watchdog_s' asks for {asked_watchdog_ms} ms"
            )
        elif ack.extended and cfg.decoding_factor and ack.decoding_factor != cfg.decoding_factor:
            problem = (
                f"board decodes its encoders ×{ack.decoding_factor} but parameter "
                f"'encoder_decoding_factor' is {cfg.decoding_factor}"
            )
        elif (
            ack.extended and cfg.gear_ratio and ack.gear_ratio_milli != round(cfg.gear_ratio * 1000)
        ):
            problem = (
                f"board has gear ratio {(ack.gear_ratio_milli or 0) / 1000:g} but parameter "
                f"'encoder_gear_ratio' is {cfg.gear_ratio:g}"
            )
        return problem

    def _warn_about_settings(self, ack: p.HelloAck) -> None:
        cfg = self.config
        asked_ms = round(cfg.report_period_s * 1000)
        if ack.report_period_ms != asked_ms:
            self._log(
                f"board reports every {ack.report_period_ms} ms, not the {asked_ms} ms of "
                "parameter 'serial.report_period_s' (clamped to what its link carries)"
            )
        if (
            ack.extended
            and cfg.max_wheel_speed_rad_s
            and (ack.max_wheel_speed_mrad_s or 0) < p.rad_s_to_mrad_s(cfg.max_wheel_speed_rad_s)
        ):
            self._log(
                f"warning: the board clamps wheel speeds to "
                f"{(ack.max_wheel_speed_mrad_s or 0) / 1000:g} rad/s, below parameter "
                f"'max_wheel_speed_rad_s' = {cfg.max_wheel_speed_rad_s:g}"
            )


def _state_name(state: int) -> str:
    try:
        return p.BoardState(state).name
    except ValueError:
        return f"UNKNOWN({state})"
