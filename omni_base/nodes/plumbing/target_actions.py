"""The controller's ``navigate_to_pose`` and ``follow_path`` action servers (nav2_msgs, Jazzy).

Each accepted action goal becomes one more target of the node's ``ControllerSupervisor``, tagged
with its goal id: the node starts it (``start``), the supervisor decides everything, and the
supervisor's final status for that tag ends the action (``omni_base.action_goals``). So a goal
from a topic and one from an action preempt each other, and e-stop, lost odometry and a frozen
clock end an action exactly as they end a topic goal, with the wheels stopped.

rclpy's execute callback is a coroutine here: it starts the target and awaits its outcome, a
``Future`` the node completes from whatever callback ends the target. Jazzy's single-threaded
executor resumes a waiting coroutine once per wake-up, so an action costs nothing between
odometry messages. A cancel request stops the wheels in the cancel callback itself; rclpy moves
the goal to CANCELING right after, and the coroutine then ends it CANCELED.

nav2_msgs is imported when the servers are built: without it the controller logs one warning and
serves the topics only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from omni_base import action_goals as ag
from omni_base.kinematics import Pose2D, Velocity2D
from omni_base.nodes.plumbing import conversions as cv
from omni_base.supervision import ControllerSupervisor, TargetTag
from omni_base.trajectory import SampledPath

FEEDBACK_PERIOD_S = 0.1  # at most 10 feedback messages a second (odometry comes at 50 Hz)


@dataclass
class _Running:
    """One action goal between its start and its outcome."""

    goal_handle: Any
    done: Any  # rclpy.task.Future, completed with an Outcome
    accepted_s: float  # node clock
    target: Pose2D | SampledPath | None = None  # set once the supervisor has taken it
    last_feedback_steady_s: float = field(default=-float("inf"))


class TargetActions:
    """Both action servers of one controller node.

    ``start(kind, request, tag)`` hands a goal ("goal": the NavigateToPose request, or
    "trajectory": FollowPath's) to the node, which converts it, gives it to the supervisor and
    publishes the decision; it returns the target taken (None: refused). ``cancel(tag)`` cancels
    that target through the supervisor. The node passes every decision's statuses to
    ``finish`` and calls ``feedback`` after each control step.
    """

    def __init__(
        self,
        node: Any,
        supervisor: ControllerSupervisor,
        kit: cv.MessageKit,
        frame_id: str,
        start: Callable[[str, Any, TargetTag], Pose2D | SampledPath | None],
        cancel: Callable[[TargetTag], None],
    ) -> None:
        self._node = node
        self._supervisor = supervisor
        self._kit = kit
        self._frame_id = frame_id
        self._start = start
        self._cancel = cancel
        self._goals: ag.ActionGoals[_Running] = ag.ActionGoals()
        self._servers: list[Any] = []
        self._types: dict[str, Any] = {}
        try:
            from nav2_msgs.action import FollowPath, NavigateToPose
        except ImportError:
            node.get_logger().warning(
                "nav2_msgs is not installed: no navigate_to_pose / follow_path actions "
                "(goal_pose and trajectory topics only; install ros-jazzy-nav2-msgs)"
            )
            return
        from rclpy.action import ActionServer

        self._types = {"goal": NavigateToPose, "trajectory": FollowPath}
        for kind, action_type, name in (
            ("goal", NavigateToPose, ag.NAVIGATE_TO_POSE),
            ("trajectory", FollowPath, ag.FOLLOW_PATH),
        ):
            self._servers.append(
                ActionServer(
                    node,
                    action_type,
                    name,
                    execute_callback=self._executor_for(kind),
                    cancel_callback=self._on_cancel_request,
                )
            )

    @property
    def available(self) -> bool:
        return bool(self._servers)

    def destroy(self) -> None:
        """rclpy's destroy_node leaves action servers alone: the node calls this first."""
        for server in self._servers:
            server.destroy()
        self._servers.clear()

    # --- what the node calls ---------------------------------------------------------------
    def finish(self, statuses: Any) -> None:
        """End the action goals these statuses end (their coroutines resume and report)."""
        for entry, outcome in self._goals.finished(statuses):
            entry.done.set_result(outcome)

    def feedback(
        self,
        tag: TargetTag | None,
        stamp_s: float,
        pose: Pose2D,
        twist: Velocity2D | None,
        now_s: float,
        steady_s: float,
    ) -> None:
        """Feedback for the active target, when it is an action goal (at most every
        FEEDBACK_PERIOD_S of the steady clock)."""
        entry = None if tag is None else self._goals.handle(tag)
        if entry is None or entry.target is None:
            return
        if steady_s - entry.last_feedback_steady_s < FEEDBACK_PERIOD_S:
            return
        entry.last_feedback_steady_s = steady_s
        action_type = self._types[tag.kind]
        if isinstance(entry.target, SampledPath):
            progress = ag.follow_progress(pose, entry.target, stamp_s, twist)
            msg = cv.build_follow_feedback(action_type.Feedback, progress)
        else:
            supervisor = self._supervisor
            progress = ag.navigate_progress(
                pose,
                entry.target,
                supervisor.controller.config,
                now_s - entry.accepted_s,
                supervisor.config.settle_time_s,
            )
            msg = cv.build_navigate_feedback(
                self._kit, action_type.Feedback, stamp_s, self._frame_id, pose, progress
            )
        entry.goal_handle.publish_feedback(msg)

    # --- rclpy callbacks -------------------------------------------------------------------
    def _executor_for(self, kind: str) -> Callable[[Any], Any]:
        async def execute(goal_handle: Any) -> Any:
            return await self._execute(kind, goal_handle)

        return execute

    async def _execute(self, kind: str, goal_handle: Any) -> Any:
        from rclpy.task import Future

        action_type = self._types[kind]
        request = goal_handle.request
        header = request.pose.header if kind == "goal" else request.path.header
        tag = cv.action_goal_tag(kind, header, goal_handle.goal_id.uuid)
        if goal_handle.is_cancel_requested:  # cancelled between acceptance and execution
            goal_handle.canceled()
            return self._result(action_type, ag.Outcome(ag.CANCELED, ag.NONE, "cancelled"))
        now_s = self._node.get_clock().now().nanoseconds * 1e-9
        entry = _Running(goal_handle, Future(), now_s)
        self._goals.start(tag, entry)  # before start: a refusal ends it at once
        target = self._start(kind, request, tag)
        if tag in self._goals:
            if self._supervisor.active_tag == tag:
                entry.target = target
            else:  # the start failed before the supervisor took it (logged by the node)
                self._goals.abandon(tag)
                entry.done.set_result(ag.Outcome(ag.ABORTED, ag.UNKNOWN, "could not be started"))
        outcome = await entry.done
        if outcome.state == ag.SUCCEEDED:
            goal_handle.succeed()
        elif outcome.state == ag.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:  # aborted, or stopped by the ~/cancel service rather than by this action's cancel
            goal_handle.abort()
        verdict = outcome.state if outcome.state != ag.CANCELED else "cancelled"
        text = f": {outcome.error_msg}" if outcome.error_msg else ""
        self._node.get_logger().info(
            f"{ag.NAVIGATE_TO_POSE if kind == 'goal' else ag.FOLLOW_PATH} goal {verdict}{text}"
        )
        return self._result(action_type, outcome)

    def _on_cancel_request(self, goal_handle: Any) -> Any:
        from rclpy.action import CancelResponse

        goal_id = bytes(bytearray(goal_handle.goal_id.uuid)).hex()
        for tag, _ in self._goals.running():
            if tag.goal_id == goal_id:
                self._cancel(tag)  # zero wheels now; the status ends the goal
                break
        return CancelResponse.ACCEPT

    @staticmethod
    def _result(action_type: Any, outcome: ag.Outcome) -> Any:
        return action_type.Result(**cv.action_result_fields(outcome))
