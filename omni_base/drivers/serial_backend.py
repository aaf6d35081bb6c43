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
What the board says (decoding, reboot detection, the handshake's checks, the gains exchange) is
:class:`~omni_base.drivers.serial_session.BoardSession`'s, a mixin of this class; the
configuration is :mod:`omni_base.drivers.serial_config`.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import serial

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import BackendStatus, EncoderSample, LinkState
from omni_base.drivers.board_clock import BoardClock
from omni_base.drivers.board_imu import BoardImu
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.serial_session import BoardSession, fault_names
from omni_base.gyro import ImuSample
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
# Unanswered 6-byte HELLOs before falling back to the 5-byte one (a v1.0 board drops them).
V1_1_HELLO_TRIES = 3


class SerialBackend(BoardSession):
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


def _state_name(state: int) -> str:
    try:
        return p.BoardState(state).name
    except ValueError:
        return f"UNKNOWN({state})"
