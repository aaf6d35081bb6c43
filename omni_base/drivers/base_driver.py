"""Backend-neutral driver logic the ``driver`` node runs from its timer.

Wheel commands in (host watchdog, direction-keeping speed limit, latching e-stop), encoder samples
out of the backend into the core's ``WheelOdometry`` (counter wrap, board reboots), diagnostics as
plain data. No rclpy: the node converts.

The gyro (boards that send IMU samples): each board IMU sample goes to ``add_imu_sample`` (as an
``omni_base.gyro.ImuSample`` on the monotonic clock, like ``EncoderSample.t_s``), which feeds
the core's ``GyroOdometry``; a backend with a ``poll_imu(now_s)`` method (``ImuSource``) is
polled for them in ``update``, before its encoder samples. ``odometry_output`` is what the node
publishes: the wheels' estimate exactly as without a gyro unless the heading source is ``gyro``
and a sample has arrived.

Two clocks: ``now_s`` is the node's clock (ROS time: it may step, with NTP or a fixed RTC) and
``mono_s`` a monotonic one (``time.monotonic()``). Everything that measures an interval (command
age, link and handshake timeouts, the board-clock mapping, odometry sample times) runs on
``mono_s``; estimates are converted to the node clock only when they come out (``estimate``).
``mono_s`` omitted means ``now_s`` is trusted to be monotonic (lock-step tests).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from omni_base.command_watchdog import CommandWatchdog
from omni_base.control import limit_wheel_speeds
from omni_base.drivers import protocol as p
from omni_base.drivers.backend import BackendStatus, ImuSource, LinkState, MotorBackend
from omni_base.gyro import GyroReading, ImuSample
from omni_base.gyro_odometry import WHEELS, AidedEstimate, GyroOdometry, GyroOdometryConfig
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.odometry import EncoderConfig, OdometryEstimate, WheelOdometry
from omni_base.slip import SlipEpisode

# diagnostic_msgs/DiagnosticStatus levels, as plain ints.
OK, WARN, ERROR = 0, 1, 2
ORIGIN = Pose2D(0.0, 0.0, 0.0)


@dataclass(frozen=True)
class DriverConfig:
    """Host-side limits. ``command_timeout_s = 0`` disables the host watchdog."""

    command_timeout_s: float = 0.5
    max_wheel_speed_rad_s: float = 30.0  # the controller's and the sim plant's default
    velocity_window_s: float = 0.1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.command_timeout_s) and self.command_timeout_s >= 0.0):
            raise ValueError(f"command_timeout_s must be >= 0, got {self.command_timeout_s!r}")
        if not (self.max_wheel_speed_rad_s > 0.0):
            raise ValueError(
                f"max_wheel_speed_rad_s must be > 0, got {self.max_wheel_speed_rad_s!r}"
            )


@dataclass(frozen=True)
class DriverDiagnostics:
    """One diagnostics status as plain data (the node turns it into DiagnosticStatus)."""

    level: int
    message: str
    values: dict[str, str]


class BaseDriver:
    """Runs one backend: ``set_wheel_command`` from the subscriber, ``update`` from the timer."""

    def __init__(
        self,
        backend: MotorBackend,
        geometry: BaseGeometry,
        encoder: EncoderConfig | None = None,
        config: DriverConfig | None = None,
        pose: Pose2D = ORIGIN,
        heading: GyroOdometryConfig | None = None,
    ) -> None:
        self.backend = backend
        self.geometry = geometry
        self.encoder = EncoderConfig() if encoder is None else encoder
        self.config = DriverConfig() if config is None else config
        if self.encoder.counter_bits != backend.counter_bits:
            raise ValueError(
                f"encoder.counter_bits is {self.encoder.counter_bits} but the {backend.name} "
                f"backend's counters are {backend.counter_bits}-bit"
            )
        self._n = geometry.n_wheels
        self.odometry = WheelOdometry(
            geometry, self.encoder, self.config.velocity_window_s, pose=pose
        )
        # Always there: without IMU samples it only mirrors the wheels (odometry_output).
        self.heading = GyroOdometry(geometry, self.encoder, heading, pose)
        self._imu_readings: list[GyroReading] = []
        self._rejected_imu = 0
        self._slip_episodes = 0
        self._slips: list[SlipEpisode] = []
        self._watchdog = CommandWatchdog(self._n, self.config.command_timeout_s)
        # Set when the host watchdog fires (silence: the normal end of a motion); the node logs it.
        self.last_warning: str | None = None
        # Set when the board's wired e-stop trips (a fault: the node logs it as a warning).
        self.estop_event: str | None = None
        self._estop = False
        # The board's wired e-stop (§6.10), latched here too: set when the board reports ESTOP,
        # cleared only by a release (set_estop(False)) once the board reports it clear, so
        # neither a reconnect nor a reboot of the board ends it.
        self._wired_estop = False
        self._wired_release_pending = False
        self._wired_trips = 0
        self._epoch: int | None = None
        self._output: tuple[float, ...] = (0.0,) * self._n
        self._scale = 1.0
        self._node_minus_mono_s = 0.0
        self._last_mono_s = 0.0
        self._rejected = 0
        self._stale_samples = 0
        self._updates = 0
        self._diag_t_s: float | None = None
        self._diag_updates = 0
        self._diag_frames = 0
        self._diag_errors = 0

    # --- inputs --------------------------------------------------------------------------------
    def set_wheel_command(
        self, wheel_speeds_rad_s: Sequence[float], now_s: float, mono_s: float | None = None
    ) -> str | None:
        """Accept a wheel command; returns a rejection reason (and commands zero) on bad input."""
        now_s = self._clock(now_s, mono_s)
        try:
            speeds = tuple(float(v) for v in wheel_speeds_rad_s)
        except (TypeError, ValueError):
            speeds = ()
        problem = None
        if len(speeds) != self._n:
            problem = f"expected {self._n} wheel speeds, got {len(speeds)}"
        elif not all(math.isfinite(v) for v in speeds):
            problem = f"wheel speeds must be finite, got {speeds}"
        if problem is not None:
            self._rejected += 1
            self._watchdog.on_command((0.0,) * self._n, now_s)
            return f"wheel command rejected ({problem}); wheels stopped"
        if self.estop_engaged:
            return None  # discarded: releasing the e-stop must not resume a stale command
        self._watchdog.on_command(speeds, now_s)
        return None

    def set_estop(self, engaged: bool) -> str | None:
        """Latching e-stop: zero output from now until released, whatever the commands say.

        Releasing also releases a latched wired e-stop (the board's, §6.10): the board is asked
        to clear it, which it does only with the loop closed; ``estop_engaged`` turns false once
        the board reports it clear. Returns why the base stays stopped after a release (the loop
        still open, the board not connected), else None.
        """
        self._estop = bool(engaged)
        if self._estop:
            # Releasing must not resume an old command: only fresh ones after the release count.
            self._watchdog.drop_command()
            self._wired_release_pending = False
            return None
        if not self._wired_estop:
            return None
        flags = self._board_flags()
        if flags is not None and not flags & p.Fault.ESTOP:
            self._wired_estop = False  # the board has cleared it already (a reconnect's HELLO)
            return None
        clear = getattr(self.backend, "clear_estop", None)
        problem = clear() if clear is not None else "the backend cannot clear a wired e-stop"
        if problem is None:
            self._wired_release_pending = True
            return None
        return f"wired e-stop stays engaged: {problem}"

    @property
    def supply_v(self) -> float | None:
        """The supply voltage the board measures (protocol v1.2), None while unknown."""
        return getattr(self.backend, "supply_v", None)

    @property
    def undervoltage(self) -> bool:
        """The board reports UNDERVOLTAGE (its motors are off)."""
        return bool((self._board_flags() or 0) & p.Fault.UNDERVOLTAGE)

    @property
    def wired_estop(self) -> bool:
        """The board's wired e-stop has stopped the base and is not released yet."""
        return self._wired_estop

    def _board_flags(self) -> int | None:
        return getattr(self.backend, "board_fault_flags", None)

    def _watch_wired_estop(self) -> None:
        flags = self._board_flags()
        if flags is None:
            return  # not connected: the latch stays as it is
        if flags & p.Fault.ESTOP:
            if not self._wired_estop:
                self._wired_estop = True
                self._wired_trips += 1
                self._watchdog.drop_command()
                self.estop_event = "wired e-stop: the board stopped the motors (loop opened)"
        elif self._wired_estop and self._wired_release_pending:
            self._wired_estop = False
            self._wired_release_pending = False

    def set_command_timeout(self, timeout_s: float) -> None:
        """Host watchdog timeout (s), 0 disables; applies at once (a live parameter)."""
        self._watchdog.set_timeout(timeout_s)
        self.config = DriverConfig(
            timeout_s, self.config.max_wheel_speed_rad_s, self.config.velocity_window_s
        )

    def set_max_wheel_speed(self, max_wheel_speed_rad_s: float) -> None:
        self.config = DriverConfig(
            self.config.command_timeout_s, max_wheel_speed_rad_s, self.config.velocity_window_s
        )

    @property
    def estop_engaged(self) -> bool:
        """The service e-stop or the board's wired one holds the output at zero."""
        return self._estop or self._wired_estop

    def reset_odometry(self, pose: Pose2D = ORIGIN) -> None:
        """Set the odometry pose (default: the origin); wheel-angle history is kept."""
        self.odometry.reset(pose)
        self.heading.reset(pose)

    def add_imu_sample(self, sample: ImuSample) -> GyroReading | None:
        """One IMU sample from the board (``t_s`` on the monotonic clock of the encoder
        samples). Returns the corrected reading, or None when the sample was rejected (not
        after the last one, non-finite: counted in the diagnostics)."""
        try:
            reading = self.heading.add_imu(sample)
        except ValueError:
            self._rejected_imu += 1
            return None
        self._imu_readings.append(reading)
        return reading

    def take_slip_episodes(self) -> list[SlipEpisode]:
        """The slip episodes that ended since the last call (for the node's log)."""
        slips, self._slips = self._slips, []
        return slips

    def take_imu_readings(self) -> list[GyroReading]:
        """The corrected IMU readings since the last call, stamped on the node clock."""
        readings, self._imu_readings = self._imu_readings, []
        offset = self._node_minus_mono_s
        return [r._replace(t_s=r.t_s + offset) for r in readings] if offset else readings

    # --- the timer -----------------------------------------------------------------------------
    def update(self, now_s: float, mono_s: float | None = None) -> OdometryEstimate | None:
        """Poll the backend, integrate odometry, send the wheel output. Returns the new estimate."""
        now_s = self._clock(now_s, mono_s)
        self._updates += 1
        estimate = None
        if isinstance(self.backend, ImuSource):
            for imu_sample in self.backend.poll_imu(now_s):
                self.add_imu_sample(imu_sample)
        commanded = any(v != 0.0 for v in self._output)
        for sample in self.backend.poll(now_s):
            if sample.epoch != self._epoch:
                if self._epoch is not None:
                    # Counters restarted (board reboot): the next reading is the new origin.
                    self.odometry.rebase_counters()
                self._epoch = sample.epoch
            last = self.odometry.estimate
            if last is not None and sample.t_s <= last.t_s:
                self._stale_samples += 1
                continue
            try:
                estimate = self.odometry.update(sample.t_s, sample.raw_counts, sample.board_time_us)
            except (TypeError, ValueError):
                self._stale_samples += 1
                continue
            ended = self.heading.update(estimate, commanded).ended
            self._slip_episodes += len(ended)
            self._slips.extend(ended)
        self._watch_wired_estop()
        self._output = self._compute_output(now_s)
        self.backend.write_wheel_speeds(self._output, now_s)
        return None if estimate is None else self._to_node_time(estimate)

    def _clock(self, now_s: float, mono_s: float | None) -> float:
        """The monotonic time to work with; remembers how far the node clock is from it."""
        if mono_s is None:
            mono_s = now_s
        self._node_minus_mono_s = now_s - mono_s
        self._last_mono_s = mono_s
        return mono_s

    def _to_node_time(self, estimate: OdometryEstimate) -> OdometryEstimate:
        if self._node_minus_mono_s == 0.0:
            return estimate
        return estimate._replace(t_s=estimate.t_s + self._node_minus_mono_s)

    def _compute_output(self, now_s: float) -> tuple[float, ...]:
        zero = (0.0,) * self._n
        # The shared watchdog decides: timeout, and a clock stepped back behind the command.
        command, log = self._watchdog.command(now_s)
        if log is not None:
            self.last_warning = log.text
        if self.estop_engaged or self._watchdog.timed_out:
            self._scale = 1.0
            return zero
        speeds, self._scale = limit_wheel_speeds(command, self.config.max_wheel_speed_rad_s)
        return tuple(speeds)

    def stop_now(self, now_s: float, mono_s: float | None = None) -> None:
        """Fail-safe: hold zero and write it to the motors at once, not at the next tick.

        For a node callback that failed: the timer may be the thing that is broken, and a DA card
        has no watchdog of its own to stop the motors meanwhile.
        """
        now_s = self._clock(now_s, mono_s)
        zero = (0.0,) * self._n
        self._watchdog.on_command(zero, now_s)
        self._output = zero
        self.backend.write_wheel_speeds(zero, now_s)

    # --- outputs -------------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self.backend.status().state is LinkState.CONNECTED

    @property
    def output_wheel_speeds(self) -> tuple[float, ...]:
        """What was sent to the motors by the last update (rad/s, wheel shaft, motor sign)."""
        return self._output

    @property
    def estimate(self) -> OdometryEstimate | None:
        """The latest odometry (stamped on the node clock); with the link down the wheels are
        considered stopped."""
        estimate = self.odometry.estimate
        if estimate is None:
            return None
        estimate = self._to_node_time(estimate)
        if not self.connected:
            zero = (0.0,) * self._n
            return estimate._replace(body_twist=Velocity2D(0.0, 0.0, 0.0), wheel_speeds_rad_s=zero)
        return estimate

    def odometry_output(self) -> tuple[OdometryEstimate, AidedEstimate | None] | None:
        """What the node publishes: ``(estimate, None)``, the wheels' ``estimate`` exactly as
        without a gyro, unless the heading source is ``gyro`` and an IMU sample has arrived:
        then the gyro-aided estimate and its model (for the covariance). None before any."""
        wheels = self.estimate
        aided = self.heading.estimate
        if (
            wheels is None
            or aided is None
            or self.heading.heading_source == WHEELS
            or not self.heading.has_gyro
        ):
            return None if wheels is None else (wheels, None)
        out = self._to_node_time(aided.odometry)
        if not self.connected:
            zero = (0.0,) * self._n
            out = out._replace(body_twist=Velocity2D(0.0, 0.0, 0.0), wheel_speeds_rad_s=zero)
        return out, aided

    def diagnostics(self, now_s: float, mono_s: float | None = None) -> DriverDiagnostics:
        """Connection, loop rate, frame error rate, last board fault (rates since the last call)."""
        now_s = now_s if mono_s is None else mono_s
        status: BackendStatus = self.backend.status()
        elapsed = None if self._diag_t_s is None else now_s - self._diag_t_s
        updates = self._updates - self._diag_updates
        frames = status.frames_ok - self._diag_frames
        errors = status.frame_errors - self._diag_errors
        self._diag_t_s, self._diag_updates = now_s, self._updates
        self._diag_frames, self._diag_errors = status.frames_ok, status.frame_errors
        loop_rate = updates / elapsed if elapsed else 0.0
        error_rate = errors / (frames + errors) if frames + errors else 0.0
        if status.state is not LinkState.CONNECTED:
            level, message = ERROR, f"{status.state.value}: {status.message}"
        elif self._wired_estop:
            flags = self._board_flags() or 0
            if flags & p.Fault.ESTOP_OPEN:
                message = "wired e-stop: loop open, motors off (close it, then release ~/estop)"
            elif flags & p.Fault.ESTOP:
                message = "wired e-stop latched: loop closed, release ~/estop to clear"
            else:
                message = "wired e-stop latched: release ~/estop to clear"
            level = WARN
        elif self._estop:
            level, message = WARN, "e-stop engaged: wheels held at zero"
        elif status.board_faults:
            level, message = WARN, "board fault: " + " ".join(status.board_faults)
        elif status.details.get("gains", "").startswith("mismatch"):
            level, message = WARN, "board velocity-loop gains " + status.details["gains"]
        elif error_rate > 0.01:
            level, message = WARN, f"frame error rate {error_rate:.1%}"
        else:
            level, message = OK, status.message
        values = {
            "backend": self.backend.name,
            "connection": status.state.value,
            "loop_rate_hz": f"{loop_rate:.1f}",
            "frame_error_rate": f"{error_rate:.4f}",
            "frames_ok": str(status.frames_ok),
            "frame_errors": str(status.frame_errors),
            "frames_lost": str(status.frames_lost),
            "last_board_fault": status.last_board_fault or "none",
            "board_faults_now": " ".join(status.board_faults) or "none",
            "reconnects": str(status.reconnects),
            "board_reboots": str(status.reboots),
            "estop": str(self.estop_engaged).lower(),
            "service_estop": str(self._estop).lower(),
            "wired_estop": self._wired_estop_state(),
            "wired_estop_trips": str(self._wired_trips),
            "command_timed_out": str(self._watchdog.timed_out).lower(),
            "speed_limit_scale": f"{self._scale:.3f}",
            "rejected_commands": str(self._rejected),
            "stale_samples": str(self._stale_samples),
            "output_rad_s": " ".join(f"{v:.3f}" for v in self._output),
        }
        if self.heading.has_gyro:
            aided = self.heading.estimate
            offset_deg_s = math.degrees(self.heading.gyro.filter.offset_rad_s)
            values.update(
                {
                    "heading_source": self.heading.heading_source,
                    "gyro_offset_deg_s": f"{offset_deg_s:.4f}",
                    "rejected_imu_samples": str(self._rejected_imu),
                    "slip_episodes": str(self._slip_episodes),
                    "slipping": str(aided is not None and aided.slip is not None).lower(),
                    "accel_bridged_s": f"{self.heading.bridge.bridged_s:.2f}",
                    "accel_bridge_timeouts": str(self.heading.bridge.timeouts),
                }
            )
        values.update(status.details)
        return DriverDiagnostics(level, message, values)

    def _wired_estop_state(self) -> str:
        flags = self._board_flags()
        if flags is None and getattr(self.backend, "clear_estop", None) is None:
            return "none"  # a backend without one (the DA card)
        loop = "unknown" if flags is None else ("open" if flags & p.Fault.ESTOP_OPEN else "closed")
        latched = "latched" if self._wired_estop else "clear"
        return f"{latched}, loop {loop}"

    def close(self) -> None:
        """Zero the output and release the hardware."""
        self._output = (0.0,) * self._n
        self.backend.write_wheel_speeds(self._output, self._last_mono_s)
        self.backend.close()
