"""The serial backend's session with one board: frames received, reboot detection, the
handshake's checks and the velocity-loop gains exchange (docs/serial-protocol.md §4, §8, §9).

:class:`BoardSession` is the half of :class:`~omni_base.drivers.serial_backend.SerialBackend`
that reads what the board says; the port, its reconnect state machine and sending stay there.
It is a mixin, not used alone: it works on the backend's state (set up in its ``__init__``) and
calls its ``_send``, ``_close_port``, ``_schedule_retry`` and ``_log``.
"""

from __future__ import annotations

import math

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import EncoderSample, LinkState
from omni_base.drivers.board_clock import BoardClock
from omni_base.drivers.board_imu import BoardImu
from omni_base.velocity_loop import VelocityLoopGains

# Reboot detection from the board clock (see BoardSession._note_boot).
BOARD_TIME_BACK_TOLERANCE_S = 0.005
BOARD_TIME_AHEAD_TOLERANCE_S = 2.0
_BOARD_TIME_HALF_S = 2**31 * 1e-6  # beyond half the u32 µs range a step is ambiguous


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


class BoardSession:
    """Receiving and the handshake of ``SerialBackend`` (a mixin, see the module docstring)."""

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
