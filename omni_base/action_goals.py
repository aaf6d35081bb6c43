"""Goals as ROS actions (Nav2's NavigateToPose and FollowPath), decided without rclpy.

The controller serves both actions on top of the same ``ControllerSupervisor`` that takes goals
and paths from topics: an action goal is one more target, tagged with its goal id, and the
supervisor's final status for that tag decides how the action ends. This module holds that
mapping (status → action outcome, error code and message), which action goals are still running,
and the feedback each action reports (distance, elapsed and remaining time, speed).

Result codes: Jazzy's ``NavigateToPose`` result defines only ``NONE = 0``; ``FollowPath`` defines
the controller server's codes (100–107), and Nav2's navigator passes those on in its own
result. Both actions here use FollowPath's numbers, with these meanings:

======================== ===== ==============================================================
code                     value the action ended because
======================== ===== ==============================================================
``NONE``                 0     it succeeded (reached = settled), or it was cancelled on request
``UNKNOWN``              100   another target (a topic goal, a path, cmd_vel, a newer action
                               goal) replaced it
``INVALID_PATH``         103   the goal or path was refused: its frame, a non-finite value, too
                               far (``max_goal_distance_m``), stamped too far in the past/future
``NO_VALID_CONTROL``     106   the e-stop is (or became) engaged, or the control step failed
``CONTROLLER_TIMED_OUT`` 107   odometry stopped (a lost link, a frozen or stepped-back clock, a
                               simulator reset): the wheels were stopped
======================== ===== ==============================================================
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Generic, NamedTuple, TypeVar

from omni_base.angles import wrap_angle
from omni_base.control import ControllerConfig
from omni_base.kinematics import Pose2D, Velocity2D
from omni_base.supervision import (
    ABORTED,
    ACCEPTED,
    CANCELLED,
    REACHED,
    REJECTED,
    TargetStatus,
    TargetTag,
)
from omni_base.trajectory import SampledPath

NAVIGATE_TO_POSE = "navigate_to_pose"  # the action names, relative as Nav2's
FOLLOW_PATH = "follow_path"

# FollowPath.Result's codes (nav2_msgs, Jazzy), used by both actions.
NONE = 0
UNKNOWN = 100
INVALID_PATH = 103
NO_VALID_CONTROL = 106
CONTROLLER_TIMED_OUT = 107

# How the supervisor's statuses name their causes (TargetStatus.cause) → result code.
CAUSE_CODES = {
    "replaced": UNKNOWN,
    "invalid": INVALID_PATH,
    "estop": NO_VALID_CONTROL,
    "fault": NO_VALID_CONTROL,
    "odometry": CONTROLLER_TIMED_OUT,
    "cancelled": NONE,
}

SUCCEEDED, CANCELED = "succeeded", "canceled"  # the action's terminal states, with ABORTED


class Outcome(NamedTuple):
    """How an action goal ends: ``state`` is "succeeded", "aborted" or "canceled"."""

    state: str
    error_code: int
    error_msg: str


def outcome_of(status: TargetStatus) -> Outcome | None:
    """The action outcome a final target status means; None while the target is still running
    (accepted). A refusal ends the action as aborted with the reason, as Nav2 reports a goal it
    accepted and could not start."""
    if status.state == ACCEPTED:
        return None
    if status.state == REACHED:
        return Outcome(SUCCEEDED, NONE, "")
    code = CAUSE_CODES.get(status.cause, UNKNOWN)
    if status.state == CANCELLED:
        return Outcome(CANCELED, NONE, status.reason or "cancelled")
    if status.state == REJECTED:
        return Outcome(ABORTED, code, f"rejected: {status.reason}")
    return Outcome(ABORTED, code, status.reason or "aborted")


H = TypeVar("H")


class ActionGoals(Generic[H]):
    """The action goals the controller is running, each with an opaque handle (the node's goal
    handle and its completion), and which of them a decision's statuses end."""

    def __init__(self) -> None:
        self._running: dict[TargetTag, H] = {}

    def __len__(self) -> int:
        return len(self._running)

    def __contains__(self, tag: object) -> bool:
        return tag in self._running

    def start(self, tag: TargetTag, handle: H) -> None:
        if not tag.goal_id:
            raise ValueError("an action goal's tag needs its goal id")
        self._running[tag] = handle

    def handle(self, tag: TargetTag) -> H | None:
        return self._running.get(tag)

    def running(self) -> Iterable[tuple[TargetTag, H]]:
        return tuple(self._running.items())

    def finished(self, statuses: Iterable[TargetStatus]) -> list[tuple[H, Outcome]]:
        """The running goals these statuses end, with their outcomes (each goal once)."""
        out = []
        for status in statuses:
            handle = self._running.get(status.tag)
            outcome = None if handle is None else outcome_of(status)
            if outcome is not None:
                del self._running[status.tag]
                out.append((handle, outcome))
        return out

    def abandon(self, tag: TargetTag) -> H | None:
        """Forget a goal without an outcome (its handle is gone already)."""
        return self._running.pop(tag, None)


@dataclass(frozen=True)
class NavigateProgress:
    """NavigateToPose's feedback, SI: metres and seconds."""

    distance_remaining_m: float
    navigation_time_s: float
    estimated_time_remaining_s: float


def time_to_settle_s(error: float, gain: float, saturation: float, tolerance: float) -> float:
    """How long one axis of the point law takes from ``error`` into ``tolerance``: the closed
    loop ė = −K_p·e (law 15, the slow integral mode left out) decays exponentially; under law
    (16) it first runs at the saturated speed K_p·s down to |e| = s. An estimate: the wheel-speed
    limit and the dynamics of a real base make it longer."""
    e = abs(error)
    if e <= tolerance:
        return 0.0
    travel_s = 0.0
    if e > saturation:
        travel_s = (e - saturation) / (gain * saturation)
        e = saturation
    return travel_s + math.log(e / tolerance) / gain if e > tolerance else travel_s


def navigate_progress(
    pose: Pose2D,
    goal: Pose2D,
    config: ControllerConfig,
    elapsed_s: float,
    settle_time_s: float,
) -> NavigateProgress:
    """Distance left, time since the goal was accepted, and the time the law needs to settle
    (the slowest axis, plus the settle dwell)."""
    ex, ey = pose.x - goal.x, pose.y - goal.y
    eth = wrap_angle(pose.theta - goal.theta)
    saturated = config.law == "saturated"
    tolerances = (config.position_tolerance_m / math.sqrt(2.0),) * 2 + (
        config.heading_tolerance_rad,
    )
    remaining = 0.0
    for error, gain, saturation, tolerance in zip(
        (ex, ey, eth), config.kp, config.saturation, tolerances
    ):
        s = saturation if saturated else math.inf
        remaining = max(remaining, time_to_settle_s(error, gain, s, tolerance))
    return NavigateProgress(
        distance_remaining_m=math.hypot(ex, ey),
        navigation_time_s=max(0.0, elapsed_s),
        estimated_time_remaining_s=remaining + settle_time_s,
    )


@dataclass(frozen=True)
class FollowProgress:
    """FollowPath's feedback, SI: metres and metres per second."""

    distance_to_goal_m: float
    speed_m_s: float


def follow_progress(
    pose: Pose2D, path: SampledPath, t_s: float, twist: Velocity2D | None
) -> FollowProgress:
    """The path length still ahead of the reference at ``t_s`` plus the base's distance from
    that reference (what is left to drive), and the base's speed over the ground."""
    times, poses = path.times_s, path.poses
    reference = path.sample(min(max(t_s, times[0]), times[-1])).pose
    ahead = math.hypot(pose.x - reference.x, pose.y - reference.y)
    previous = reference
    for t, p in zip(times, poses):
        if t > t_s:
            ahead += math.hypot(p.x - previous.x, p.y - previous.y)
            previous = p
    speed = 0.0 if twist is None else math.hypot(twist.x_dot, twist.y_dot)
    return FollowProgress(distance_to_goal_m=ahead, speed_m_s=speed)
