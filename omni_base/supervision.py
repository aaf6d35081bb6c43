"""What the base should do right now: which input wins, and when silence or stale data stops it.

Pure decision logic of the controller and sim_driver nodes (no rclpy), driven by explicit times so
tests run it with a fake clock. Two clocks are involved and kept apart on purpose:

- ``now_s``: the node's clock at the moment a callback runs. All *ages* and timeouts use it, so a
  sender with a wrong clock cannot keep the base moving.
- the odometry *stamp*: the time the pose was measured. The control law (and a trajectory) is
  evaluated at it, so a command follows its pose, whatever the transport delay.

Rules (issue 4):
- The newest target wins: a goal, a trajectory or a cmd_vel replaces whatever was active (the
  integral resets); ``cancel`` stops and holds.
- Goal and trajectory modes run the law once per odometry message; odometry older than
  ``odom_timeout_s`` (or none yet) → zero wheel commands. When fresh odometry returns, the target
  is re-armed so the integral does not jump by the error times the gap.
- cmd_vel mode needs no odometry; its command is repeated by the watchdog until ``cmd_vel`` is older
  than ``cmd_vel_timeout_s``, then the wheels get zeros and the controller goes idle.
- An odometry stamp older than the previous one is rejected (a duplicate stamp is ignored); one
  more than a second older starts a new timeline (simulator reset): the target restarts from it.
- A clock that steps back makes every age unknown: it counts as a timeout, never as fresh.
- The driver's e-stop cancels the target: after the release the base stays still until a new one.
- ``goal_reached`` is published when it changes, and false on every new goal (an acknowledgement
  for ``send_goal --wait``); true once the goal is inside both tolerances (the core latches it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from omni_base.control import PoseController, limit_wheel_speeds
from omni_base.kinematics import Pose2D, Velocity2D
from omni_base.trajectory import Trajectory


class Mode(Enum):
    IDLE = "idle"
    GOAL = "goal"
    TRAJECTORY = "trajectory"
    VELOCITY = "cmd_vel"


class Decision(NamedTuple):
    """What a node publishes after one event; ``None`` fields mean "publish nothing"."""

    wheel_speeds_rad_s: tuple[float, ...] | None = None
    goal_reached: bool | None = None  # only when the latched value changes
    error: Pose2D | None = None  # tracking error q − q_d
    warning: str | None = None  # one log line
    reference: Pose2D | None = None  # q_d of this control step (controller/reference)


NOTHING = Decision()


@dataclass(frozen=True)
class SupervisorConfig:
    odom_timeout_s: float = 0.5
    cmd_vel_timeout_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("odom_timeout_s", "cmd_vel_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def _expired(age_s: float, timeout_s: float) -> bool:
    """Older than the timeout, or from the "future": a clock that stepped back makes the age
    unknown, and an unknown age is a timeout, never a fresh input."""
    return age_s > timeout_s or age_s < 0.0


class StampGuard:
    """Accepts only stamps that move forward (integer nanoseconds, compared exactly).

    A stamp more than ``restart_after_s`` behind the last one is not a reordered message but a
    new timeline (a simulator reset, a bag played again): it is accepted and reported as a
    "restart", so the caller can start its target afresh instead of refusing odometry forever.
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


class ControllerSupervisor:
    """Mode arbitration, timeouts and goal_reached around a ``PoseController``."""

    def __init__(
        self, controller: PoseController, config: SupervisorConfig = SupervisorConfig()
    ) -> None:
        self.controller = controller
        self.config = config
        self.mode = Mode.IDLE
        self._n = controller.geometry.n_wheels
        self._zeros = (0.0,) * self._n
        self._stamps = StampGuard()
        self._odom_received_s: float | None = None
        self._odom_stale = True
        self._velocity: Velocity2D | None = None
        self._velocity_received_s = -math.inf
        self._goal: Pose2D | None = None
        self._trajectory: Trajectory | None = None
        self._reached_published: bool | None = None

    # --- targets ---------------------------------------------------------------------------
    def on_goal(self, goal: Pose2D, now_s: float) -> Decision:
        self.controller.set_goal(goal)
        self.mode, self._goal, self._trajectory = Mode.GOAL, goal, None
        # Always false on a new goal, even if it already was: tools waiting for this goal take the
        # false as "accepted" and only then trust a true.
        return Decision(
            goal_reached=self._publish_reached(False, force=True),
            warning=self._stale_warning(now_s),
        )

    def on_trajectory(self, trajectory: Trajectory, now_s: float) -> Decision:
        self.controller.set_trajectory(trajectory)
        self.mode, self._goal, self._trajectory = Mode.TRAJECTORY, None, trajectory
        return Decision(
            goal_reached=self._publish_reached(False), warning=self._stale_warning(now_s)
        )

    def on_cmd_vel(self, body_twist: Velocity2D, now_s: float) -> Decision:
        """Body-frame velocity: wheel speeds at once, without odometry."""
        if self.mode is not Mode.VELOCITY:
            self.controller.clear()
            self._goal = self._trajectory = None
        self.mode = Mode.VELOCITY
        self._velocity, self._velocity_received_s = body_twist, now_s
        return Decision(
            wheel_speeds_rad_s=self._velocity_speeds(), goal_reached=self._publish_reached(False)
        )

    def on_cancel(self, now_s: float) -> Decision:
        """Stop and hold: zero wheels now, nothing more until a new target."""
        self._to_idle()
        return Decision(wheel_speeds_rad_s=self._zeros, goal_reached=self._publish_reached(False))

    def on_estop(self, engaged: bool, now_s: float) -> Decision:
        """The driver's e-stop: engaging it drops the target, so releasing it moves nothing."""
        if not engaged:
            return NOTHING
        was = self.mode
        self._to_idle()
        return Decision(
            wheel_speeds_rad_s=self._zeros,
            goal_reached=self._publish_reached(False),
            warning=None
            if was is Mode.IDLE
            else f"e-stop engaged: {was.value} cancelled; send a new target after the release",
        )

    # --- measurements and time ---------------------------------------------------------------
    def on_odometry(self, stamp_ns: int, pose: Pose2D, now_s: float) -> Decision:
        previous_ns = self._stamps.last_ns
        verdict = self._stamps.check(stamp_ns)
        if verdict == "duplicate":
            return NOTHING
        if verdict == "backwards":
            return Decision(
                warning=f"odometry stamp {stamp_ns * 1e-9:.9f} s is older than the previous "
                f"{previous_ns * 1e-9:.9f} s; ignored"
            )
        self._odom_received_s = now_s
        recovered = self._odom_stale or verdict == "restart"
        self._odom_stale = False
        if self.mode not in (Mode.GOAL, Mode.TRAJECTORY):
            return NOTHING
        if recovered:
            self._rearm()
        warning = None
        if verdict == "restart":
            warning = (
                f"odometry time jumped back from {previous_ns * 1e-9:.3f} s to "
                f"{stamp_ns * 1e-9:.3f} s (simulator reset?): target restarted"
            )
        try:
            out = self.controller.step(pose, stamp_ns * 1e-9)
        except ValueError as exc:  # nothing may raise out of a callback: stop instead
            return Decision(wheel_speeds_rad_s=self._zeros, warning=f"control step failed: {exc}")
        reached = self._publish_reached(out.reached) if self.mode is Mode.GOAL else None
        return Decision(
            wheel_speeds_rad_s=out.wheel_speeds_rad_s,
            goal_reached=reached,
            error=out.error,
            warning=warning,
            reference=out.reference,
        )

    def on_watchdog(self, now_s: float) -> Decision:
        """Called by a slow timer: enforce the odometry and cmd_vel timeouts."""
        if self.mode is Mode.VELOCITY:
            age = now_s - self._velocity_received_s
            if _expired(age, self.config.cmd_vel_timeout_s):
                self._to_idle()
                return Decision(
                    wheel_speeds_rad_s=self._zeros,
                    warning=f"cmd_vel silent for {age:.2f} s > cmd_vel_timeout_s: stopping",
                )
            return Decision(wheel_speeds_rad_s=self._velocity_speeds())
        if self.mode in (Mode.GOAL, Mode.TRAJECTORY) and self._odometry_too_old(now_s):
            # Zeros every tick while stale (cheap, and robust to a lost message); log once.
            warning = None if self._odom_stale else self._stale_warning(now_s)
            self._odom_stale = True
            return Decision(wheel_speeds_rad_s=self._zeros, warning=warning)
        if self._odometry_too_old(now_s):
            self._odom_stale = True
        return NOTHING

    def set_config(self, config: SupervisorConfig) -> None:
        self.config = config

    # --- internals -------------------------------------------------------------------------
    def _odometry_too_old(self, now_s: float) -> bool:
        received = self._odom_received_s
        if received is None:
            return True
        age = now_s - received
        return _expired(age, self.config.odom_timeout_s)

    def _stale_warning(self, now_s: float) -> str | None:
        if self._odom_received_s is None:
            return "no odometry received yet: holding the wheels at zero"
        age = now_s - self._odom_received_s
        if age < 0.0:
            return f"clock stepped back {-age:.2f} s behind the last odometry: wheels at zero"
        if _expired(age, self.config.odom_timeout_s):
            return f"odometry is {age:.2f} s old > odom_timeout_s: wheels at zero"
        return None

    def _rearm(self) -> None:
        if self._goal is not None:
            self.controller.set_goal(self._goal)
        elif self._trajectory is not None:
            self.controller.set_trajectory(self._trajectory)

    def _to_idle(self) -> None:
        self.controller.clear()
        self.mode, self._goal, self._trajectory, self._velocity = Mode.IDLE, None, None, None

    def _velocity_speeds(self) -> tuple[float, ...]:
        vx, vy, wz = self._velocity
        speeds = self.controller.geometry.wheel_speeds_from_body(vx, vy, wz)
        return limit_wheel_speeds(speeds, self.controller.config.max_wheel_speed_rad_s)[0]

    def _publish_reached(self, reached: bool, force: bool = False) -> bool | None:
        if reached == self._reached_published and not force:
            return None
        self._reached_published = reached
        return reached


class CommandWatchdog:
    """A driver's command hold: the last wheel command until it is ``timeout_s`` old.

    ``timeout_s = 0`` disables the timeout (the last command is held forever, as a bench test may
    want); the default in the nodes is 0.5 s. A clock that stepped back behind the last command
    expires it whatever the timeout: its age is unknown, so it is not held (nor, on hardware,
    the board's watchdog fed with it) until the clock catches up. Shared by sim_driver and the
    hardware driver (``BaseDriver``), so both stop on the same rules.
    """

    def __init__(self, n_wheels: int, timeout_s: float = 0.5) -> None:
        self._zeros = (0.0,) * n_wheels
        self._command = self._zeros
        self._received_s: float | None = None
        self._timed_out = True
        self.set_timeout(timeout_s)

    @property
    def timed_out(self) -> bool:
        """True before any command, and while the last one is expired (as of ``command()``)."""
        return self._timed_out

    def set_timeout(self, timeout_s: float) -> None:
        if not (math.isfinite(timeout_s) and timeout_s >= 0.0):
            raise ValueError(f"command timeout must be finite and >= 0, got {timeout_s!r}")
        self.timeout_s = timeout_s

    def on_command(self, wheel_speeds_rad_s: Sequence[float], now_s: float) -> None:
        if len(wheel_speeds_rad_s) != len(self._zeros):
            raise ValueError(
                f"wheel command has {len(wheel_speeds_rad_s)} values, expected {len(self._zeros)}"
            )
        self._command = tuple(float(v) for v in wheel_speeds_rad_s)
        self._received_s = now_s
        self._timed_out = False

    def drop_command(self) -> None:
        """Hold zero from now on without changing the command's age (an e-stop: its release must
        not resume the old command)."""
        self._command = self._zeros

    def command(self, now_s: float) -> tuple[tuple[float, ...], str | None]:
        """The speeds to apply now, and a warning the first time the command has expired."""
        if self._received_s is None:
            return self._zeros, None
        age = now_s - self._received_s
        if age < 0.0 or (self.timeout_s > 0.0 and _expired(age, self.timeout_s)):
            warning = None
            if not self._timed_out:
                warning = (
                    f"wheel_commands silent for {age:.2f} s > command_timeout_s="
                    f"{self.timeout_s:.2f}: stopping the wheels"
                    if age >= 0.0
                    else f"clock stepped back {-age:.2f} s since the last wheel_commands: "
                    "stopping the wheels until a new command"
                )
            self._timed_out = True
            return self._zeros, warning
        self._timed_out = False
        return self._command, None
