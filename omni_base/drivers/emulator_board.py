"""Board emulator: plays the motor board of docs/serial-protocol.md on a pseudo-terminal.

Motors are the core's ``RealisticPlant`` (lag, saturation, 300 ppr encoders wrapping at
``counter_bits``), behind the board's own watchdog. It speaks v1.1 (or v1.0 with
``minor_version=0``). It has no PWM velocity loop: the plant follows the speed targets directly,
and SET_GAINS is accepted and echoed but the gains are not used. Fault switches: drop or garble
bytes, stall a wheel, reboot (counters reset, new boot id), vanish (close the port, like a pulled
cable) and come back (a new pty; ``link_path`` is a symlink kept pointing at the live one, like a
udev name). Wiring faults for bring-up (``EmulatorConfig``): a reversed motor (a positive target
turns the wheel backwards, its encoder following) and a swapped encoder pair (the encoder counts
the opposite way to its motor).

Drive it with ``step(now_s)`` from any clock (tests run it in lock-step with a fake clock) or
``start()`` a real-time thread. ``python -m omni_base.drivers.emulator`` runs it from a shell;
its configuration is :mod:`omni_base.drivers.emulator_config`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import math
import os
import random
import threading
import time
import tty

from omni_base.drivers import protocol as p
from omni_base.drivers.emulator_config import ByteFaults, EmulatorConfig
from omni_base.kinematics import Pose2D
from omni_base.sim.simulation import RealisticPlant

FIRMWARE_VERSION = (1, 1)
DEFAULT_WATCHDOG_MS = 200
DEFAULT_REPORT_PERIOD_MS = 10
MIN_WATCHDOG_MS, MAX_WATCHDOG_MS = 20, 2000
MAX_REPORT_PERIOD_MS = 100
STATUS_PERIOD_S = 0.1
STALL_MIN_COMMAND_RAD_S = 0.5
STALL_FRACTION = 0.1
STALL_TIME_S = 0.3
NOT_CONFIGURED_STATUS_INTERVAL_S = 0.1


class BoardEmulator:
    """One emulated board on a pty. Not thread-safe except through ``start()``/``stop()``."""

    def __init__(self, config: EmulatorConfig | None = None, link_path: str | None = None) -> None:
        self.config = EmulatorConfig() if config is None else config
        self.link_path = link_path
        self.faults = ByteFaults()
        self._rng = random.Random(self.config.seed)
        # Boot ids from the OS's entropy, never from the plant/fault seed: two boards (or two
        # boots of one) with the same seed must still tell the host they restarted.
        self._boot_id_source = random.SystemRandom()
        self.boot_id = 0
        self.plant = RealisticPlant(self.config.geometry, self.config.plant)
        self._master: int | None = None
        self._slave_name = ""
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._running = False
        self._now_s: float | None = None
        self.reboots = 0
        self.frames_received = 0
        # Bytes handed to the pty so far, across reboots: a lock-step host reads until it has
        # them all (the kernel moves them to its side asynchronously, later on a busy machine).
        self.tx_bytes = 0
        self._motor_signs = tuple(
            -1.0 if i in self.config.reversed_motors else 1.0 for i in range(p.N_WHEELS)
        )
        self._counter_mask = (1 << self.config.counter_bits) - 1
        self._boot(0.0)
        self._open_pty()

    # --- board state ---------------------------------------------------------------------------
    def _boot(self, now_s: float) -> None:
        previous = self.boot_id
        while self.boot_id in (0, previous):
            self.boot_id = self._boot_id_source.randrange(1, 1 << 32)
        self._boot_s = now_s
        self.configured = False
        self.watchdog_s = DEFAULT_WATCHDOG_MS / 1000
        self.report_period_s = DEFAULT_REPORT_PERIOD_MS / 1000
        self.targets_rad_s: tuple[float, ...] = (0.0, 0.0, 0.0)
        self._last_command_s = now_s
        self._last_command_seq = 0
        self._tx_seq = 0
        self._parser = p.FrameParser()
        self._decode_errors = 0
        self._rx_errors_reported = 0
        self.minor_in_effect: int | None = None  # None: no HELLO yet; 0: a v1.0 handshake
        self.gains_e4 = self.config.gains_e4
        self._flags = p.Fault.NOT_CONFIGURED
        self._last_sent_flags: int | None = None
        self._next_report_s = now_s
        self._next_status_s = now_s
        self._last_not_configured_status_s = -math.inf
        self._stall_since: list[float | None] = [None, None, None]

    @property
    def port_path(self) -> str:
        """The path a host opens: the stable symlink if one was asked for, else the pty."""
        return self.link_path or self._slave_name

    @property
    def pty_path(self) -> str:
        return self._slave_name

    @property
    def connected(self) -> bool:
        return self._master is not None

    @property
    def fault_flags(self) -> p.Fault:
        return self._flags

    @property
    def rx_errors(self) -> int:
        """rx_error_count of §2: framing errors plus frames of a wrong type or length."""
        return self._parser.stats.errors + self._decode_errors

    @property
    def encoder_counts(self) -> tuple[int, ...]:
        """The counters as the board reads them (a swapped encoder pair counts backwards)."""
        swapped, mask = self.config.swapped_encoders, self._counter_mask
        return tuple(
            (-c) & mask if i in swapped else c for i, c in enumerate(self.plant.encoder_counts)
        )

    # --- fault switches ------------------------------------------------------------------------
    def stall_wheel(self, index: int, stalled: bool = True) -> None:
        with self._lock:
            self.plant.stall_wheel(index, stalled)

    def reboot(self) -> None:
        """Reset: counters to 0, motors off, new boot id, waits for HELLO again."""
        with self._lock:
            now = self._now_s or 0.0
            self.plant.reset_encoder_counters()
            self.reboots += 1
            self._boot(now)

    def vanish(self) -> None:
        """Close the port, as if the USB cable were pulled (the board itself keeps running)."""
        with self._lock:
            if self._master is not None:
                os.close(self._master)
                self._master = None
            if self.link_path:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.link_path)

    def come_back(self) -> None:
        """Plug the cable back in: a fresh pty behind the same ``link_path``."""
        with self._lock:
            if self._master is None:
                self._open_pty()

    def inject(self, data: bytes) -> None:
        """Send raw bytes to the host (garbage, partial frames), bypassing the byte faults."""
        with self._lock:
            self._write_raw(data)

    # --- pty -----------------------------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = os.openpty()
        # Raw mode before anyone opens the slave: no echo of our own frames, no CR/LF mangling.
        tty.setraw(slave)
        self._slave_name = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(master, False)
        self._master = master
        if self.link_path:
            tmp = f"{self.link_path}.tmp{os.getpid()}"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(self._slave_name, tmp)
            os.replace(tmp, self.link_path)  # atomic: a host never sees a missing link

    def _write_raw(self, data: bytes) -> None:
        if self._master is None or not data:
            return
        try:
            self.tx_bytes += os.write(self._master, data)
        except OSError as exc:
            # EIO: no host has the port open; EAGAIN: host not reading. A UART just drops it.
            if exc.errno not in (errno.EIO, errno.EAGAIN):
                raise

    def _send(self, message: p.Message) -> None:
        frame = p.encode_message(message, self._tx_seq)
        self._tx_seq = (self._tx_seq + 1) & 0xFF
        self._write_raw(self._apply_faults(frame, self.faults.drop_tx, self.faults.garble_tx))

    def _apply_faults(self, data: bytes, drop: float, garble: float) -> bytes:
        if drop <= 0.0 and garble <= 0.0:
            return data
        out = bytearray()
        rng = self._rng
        for byte in data:
            if drop > 0.0 and rng.random() < drop:
                continue
            out.append(rng.randrange(256) if garble > 0.0 and rng.random() < garble else byte)
        return bytes(out)

    def _read_input(self) -> bytes:
        if self._master is None:
            return b""
        chunks = []
        while True:
            try:
                data = os.read(self._master, 4096)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno == errno.EIO:  # no host has the slave open
                    break
                raise
            if not data:
                break
            chunks.append(data)
        return b"".join(chunks)

    # --- the firmware loop ---------------------------------------------------------------------
    def board_time_us(self, now_s: float) -> int:
        return round((now_s - self._boot_s) * p.US_PER_S) & 0xFFFFFFFF

    def step(self, now_s: float) -> None:
        """Run the firmware up to ``now_s``: input, watchdog, motors, reports."""
        with self._lock:
            if self._now_s is None:
                self._now_s = now_s
                self._boot_s = now_s
                self._next_report_s = now_s
                self._next_status_s = now_s
                self._last_command_s = now_s
            # The reports that fell due since the last step first, as a board sends them in
            # real time: a reply stamped now_s must not precede reports stamped before it (a
            # host reads board time going back as a reboot), however late this step runs.
            # The motors advance latching the counters exactly at each report instant.
            while self._next_report_s <= now_s:
                self._advance_plant(self._next_report_s)
                self._send(
                    p.EncoderReport(
                        self.boot_id,
                        self.board_time_us(self._next_report_s),
                        self.encoder_counts,  # type: ignore[arg-type]
                    )
                )
                self._next_report_s += self.report_period_s
            self._advance_plant(now_s)
            data = self._read_input()
            if data:
                data = self._apply_faults(data, self.faults.drop_rx, self.faults.garble_rx)
            # Frame by frame, so each error is flagged before any STATUS built after it (a reply
            # to a good frame later in the same chunk carries the flag with the count).
            for frame in self._parser.iter_feed(data, now_s):
                self._note_rx_errors()
                self._handle(frame, now_s)
            self._note_rx_errors()
            self._watchdog(now_s)
            self._update_faults(now_s)
            # A change of fault_flags sends STATUS at once, except RX_ERRORS (§5.7).
            changed = int(self._flags & ~p.Fault.RX_ERRORS) != self._last_sent_flags
            if now_s >= self._next_status_s or changed:
                self._send_status(now_s)

    def _advance_plant(self, t_s: float) -> None:
        assert self._now_s is not None
        dt_max = self.config.physics_dt_s
        # A reversed motor turns the other way for the same drive; the encoder rides on it.
        drive = tuple(s * v for s, v in zip(self._motor_signs, self.targets_rad_s))
        while t_s - self._now_s > 1e-12:
            dt = min(dt_max, t_s - self._now_s)
            self.plant.step(drive, dt)
            self._now_s += dt

    def _note_rx_errors(self) -> None:
        if self.rx_errors > self._rx_errors_reported:
            self._set_flag(p.Fault.RX_ERRORS, True)

    def _rx_error(self) -> None:
        self._decode_errors += 1
        self._note_rx_errors()

    def _handle(self, frame: p.Frame, now_s: float) -> None:
        try:
            message = p.decode_message(frame, to_board=True)
            if self.config.minor_version < 1 and (
                isinstance(message, p.SetGains)
                or (isinstance(message, p.Hello) and message.minor_version is not None)
            ):
                raise p.ProtocolError("a v1.0 board knows neither SET_GAINS nor a 6-byte HELLO")
        except p.ProtocolError:
            self._rx_error()
            return
        self.frames_received += 1
        if isinstance(message, p.Hello):
            self._on_hello(message, now_s)
        elif isinstance(message, p.SetWheelVelocities):
            if not self.configured:
                if now_s - self._last_not_configured_status_s >= NOT_CONFIGURED_STATUS_INTERVAL_S:
                    self._last_not_configured_status_s = now_s
                    self._send_status(now_s)
                return
            limit = self.config.max_wheel_speed_rad_s
            speeds = message.wheel_speeds_rad_s
            clamped = tuple(max(-limit, min(limit, v)) for v in speeds)
            self._set_flag(p.Fault.SPEED_CLAMPED, clamped != speeds)
            self.targets_rad_s = clamped
            self._last_command_s = now_s
            self._last_command_seq = frame.seq
            self._set_flag(p.Fault.WATCHDOG, False)
        elif isinstance(message, p.Stop):
            # Accepted in every state, before the handshake too: stopping is always safe.
            self.targets_rad_s = (0.0, 0.0, 0.0)
            self._last_command_seq = frame.seq
            self._send_status(now_s)
        elif isinstance(message, p.Heartbeat):
            self._send_status(now_s)
        elif isinstance(message, p.SetGains):
            if not self.minor_in_effect:  # no v1.1 handshake yet: ignored, an rx error
                self._rx_error()
                return
            # u16 on the wire is the board's whole range: nothing more to clamp here.
            self.gains_e4 = (message.kff_e4, message.kp_e4, message.ki_e4)
            self._send(p.Gains(*self.gains_e4))

    def _on_hello(self, hello: p.Hello, now_s: float) -> None:
        accepted = hello.protocol_version == p.PROTOCOL_VERSION
        cfg = self.config
        extended = hello.minor_version is not None
        minor = min(hello.minor_version or 0, cfg.minor_version)
        if accepted:
            wd_ms = hello.watchdog_ms or DEFAULT_WATCHDOG_MS
            rp_ms = hello.report_period_ms or DEFAULT_REPORT_PERIOD_MS
            self.watchdog_s = min(max(wd_ms, MIN_WATCHDOG_MS), MAX_WATCHDOG_MS) / 1000
            period_ms = min(max(rp_ms, cfg.min_report_period_ms), MAX_REPORT_PERIOD_MS)
            self.report_period_s = period_ms / 1000
            self.targets_rad_s = (0.0, 0.0, 0.0)
            self.configured = True
            self.minor_in_effect = minor
            for flag in (p.Fault.NOT_CONFIGURED, p.Fault.WATCHDOG, p.Fault.SPEED_CLAMPED):
                self._set_flag(flag, False)
            self._next_report_s = max(self._next_report_s, now_s)
        ack = p.HelloAck(
            p.PROTOCOL_VERSION,
            *FIRMWARE_VERSION,
            3,
            cfg.counter_bits,
            int(accepted),
            round(self.watchdog_s * 1000),
            round(self.report_period_s * 1000),
            cfg.plant.encoder.ppr,
            self.boot_id,
        )
        if extended:
            encoder = cfg.plant.encoder
            ack = dataclasses.replace(
                ack,
                minor_version=minor,
                decoding_factor=encoder.decoding_factor,
                gear_ratio_milli=min(round(encoder.gear_ratio * 1000), 0xFFFF),
                max_wheel_speed_mrad_s=p.rad_s_to_mrad_s(cfg.max_wheel_speed_rad_s),
            )
        self._send(ack)
        if accepted and extended and minor >= 1:
            self._send(p.Gains(*self.gains_e4))

    def _watchdog(self, now_s: float) -> None:
        if any(self.targets_rad_s) and now_s - self._last_command_s > self.watchdog_s:
            self.targets_rad_s = (0.0, 0.0, 0.0)
            self._set_flag(p.Fault.WATCHDOG, True)

    def _update_faults(self, now_s: float) -> None:
        stalled = False
        for i, (target, speed) in enumerate(zip(self.targets_rad_s, self.plant.wheel_speeds_rad_s)):
            if abs(target) > STALL_MIN_COMMAND_RAD_S and abs(speed) < STALL_FRACTION * abs(target):
                since = self._stall_since[i]
                if since is None:
                    self._stall_since[i] = now_s
                elif now_s - since >= STALL_TIME_S:
                    stalled = True
            else:
                self._stall_since[i] = None
        self._set_flag(p.Fault.STALL, stalled)

    def _set_flag(self, flag: p.Fault, on: bool) -> None:
        self._flags = (self._flags | flag) if on else (self._flags & ~flag)

    def _send_status(self, now_s: float) -> None:
        if not self.configured:
            state = p.BoardState.BOOTED
        elif any(self.targets_rad_s):
            state = p.BoardState.RUNNING
        else:
            state = p.BoardState.IDLE
        self._send(
            p.Status(
                self.boot_id,
                self.board_time_us(now_s),
                int(self._flags),
                int(state),
                self._last_command_seq,
                self.rx_errors,
                tuple(p.rad_s_to_mrad_s(v) for v in self.targets_rad_s),  # type: ignore[arg-type]
            )
        )
        # RX_ERRORS has now been sent once with the count: it clears until the count rises again.
        self._rx_errors_reported = self.rx_errors
        self._set_flag(p.Fault.RX_ERRORS, False)
        self._last_sent_flags = int(self._flags)
        self._next_status_s = now_s + STATUS_PERIOD_S

    # --- board-neutral views (the same surface as drivers.simavr_board.SimavrBoard) ----------
    @property
    def pose(self) -> Pose2D:
        """Where the base really is (the plant's pose)."""
        return self.plant.pose

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, ...]:
        return self.plant.wheel_speeds_rad_s

    @property
    def wheel_angles_rad(self) -> tuple[float, ...]:
        return self.plant.wheel_angles_rad

    @property
    def report_line_time_s(self) -> float:
        """An ENCODER_REPORT is in the pty the moment its counters are latched."""
        return 0.0

    @property
    def model_edges(self) -> tuple[int, ...]:
        """Encoder edges the motors produced: here the plant's own (lossless) counters."""
        return self.plant.encoder_counts

    def reboot_keeping_boot_id(self) -> None:
        """A reboot after which the board sends its previous boot id again (no entropy source)."""
        with self._lock:
            boot_id = self.boot_id
            self.reboot()
            self.boot_id = boot_id

    def power_cycled(self) -> BoardEmulator:
        """Switch off and on: this board closes, a new one with the same configuration, link and
        boot id (a firmware without an entropy source) starts from zero."""
        self.close()
        board = BoardEmulator(self.config, link_path=self.link_path)
        board.boot_id = self.boot_id
        return board

    def stop_reading(self) -> None:
        """The firmware stops reading its input: the host's queue towards it fills up."""
        self._read_input = lambda: b""  # type: ignore[method-assign]

    # --- real-time thread ----------------------------------------------------------------------
    def start(self, period_s: float = 0.001) -> None:
        """Run ``step(time.monotonic())`` every ``period_s`` in a daemon thread."""
        if self._thread is not None:
            return
        self._running = True

        def loop() -> None:
            while self._running:
                self.step(time.monotonic())
                time.sleep(period_s)

        self._thread = threading.Thread(target=loop, name="board-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def close(self) -> None:
        self.stop()
        self.vanish()

    def __enter__(self) -> BoardEmulator:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()
