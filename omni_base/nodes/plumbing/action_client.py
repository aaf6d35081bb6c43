"""One action goal sent and followed to its end: the action client send_goal and send_trajectory
share (navigate_to_pose and follow_path).

Find the server (a few seconds at most), stamp the goal on the running clock (``wait_for_clock``:
with use_sim_time once the first /clock is there), send it, print its feedback as a progress line,
and end with its result; or, when ``--timeout`` expires or Ctrl-C/SIGTERM arrives, cancel it and
wait for the server to confirm. Every wait is bounded. The waits up to the cancel spin through
``shutdown.spin_once``, so a signal ends them between two spins; the cancel's own wait does not
look at signals (more of them are absorbed meanwhile). The exit codes and every line said:
action_report. rclpy is imported inside the functions.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from omni_base.nodes.plumbing import shutdown, topics
from omni_base.nodes.plumbing.action_report import (
    CANCEL_ERROR_GOAL_TERMINATED,
    CANCEL_ERROR_NONE,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    INTERRUPTED,
    TIMED_OUT,
    Ending,
    ProgressLine,
    action_path,
    cancel_code,
    cancel_report,
    log_report,
    result_report,
)
from omni_base.nodes.plumbing.one_shot import wait_for_clock
from omni_base.nodes.plumbing.shutdown import ShutdownRequested, spin_once

SERVER_TIMEOUT_S = 5.0  # for the action server to be discovered
RESPONSE_TIMEOUT_S = 5.0  # for the server to accept or refuse the goal
CANCEL_TIMEOUT_S = 3.0  # for the cancel to be confirmed and the result to come
NO_WAIT_LOOK_S = 2.0  # --no-wait: how long an immediate refusal (an aborted result) is looked for
SPIN_S = 0.05

NO_NAV2_MSGS = (
    "nav2_msgs is not installed (ros-jazzy-nav2-msgs): its actions are what this tool sends"
)
WAIT_HELP = "wait until the goal ends (the default; --no-wait: exit 0 once it is accepted)"
DETACH_HELP = "on Ctrl-C/SIGTERM leave the goal running (default: cancel it, wait for the answer)"


@dataclass(frozen=True)
class FollowOptions:
    """How the tool follows its goal (its command line)."""

    wait: bool = True
    timeout_s: float = 60.0  # from sending the goal; then it is cancelled
    detach: bool = False  # on Ctrl-C/SIGTERM leave the goal running
    controller: str = topics.CONTROLLER  # node name, for its ~/cancel service in a warning


@dataclass(frozen=True)
class ActionGoal:
    """One goal for one action: how to build it once the clock runs, and how it reads."""

    action_type: Any  # e.g. nav2_msgs.action.NavigateToPose
    action_name: str  # relative: it moves with the node's namespace, as Nav2's do
    kind: str  # how the lines name it: "goal", "trajectory"
    build: Callable[[float], tuple[Any, str]]  # now (s) → (the Goal message, the "sent" line)
    describe_feedback: Callable[[Any], str]  # a Feedback message → the progress line


def cancel_service(namespace: str, controller: str) -> str:
    """The full name of the controller's ~/cancel service (/robot1/controller/cancel)."""
    return action_path(namespace, f"{controller}/{topics.CANCEL.removeprefix('~/')}")


def send_and_follow(
    executor: Any,
    node: Any,
    goal: ActionGoal,
    options: FollowOptions,
    progress: ProgressLine | None = None,
) -> int:
    """The whole tool once its node runs: discovery, clock, goal, its end; the exit code
    (interrupted: 128 + the signal, so 130 on Ctrl-C and 143 on SIGTERM, as the other tools)."""
    code = _send_and_follow(executor, node, goal, options, progress)
    return shutdown.exit_code(code) if code == EXIT_INTERRUPTED else code


def _send_and_follow(
    executor: Any,
    node: Any,
    goal: ActionGoal,
    options: FollowOptions,
    progress: ProgressLine | None,
) -> int:
    from rclpy.action import ActionClient

    log = node.get_logger()
    client = ActionClient(node, goal.action_type, goal.action_name)
    try:
        try:
            if not _spin_until(executor, client.server_is_ready, SERVER_TIMEOUT_S):
                where = action_path(node.get_namespace(), goal.action_name)
                log.error(
                    f"no action server at {where} within {SERVER_TIMEOUT_S:g} s: "
                    "is the controller running?"
                )
                return EXIT_FAILED
            # Stamped only now, on the clock the controller uses (sim time once /clock has
            # come): a goal stamped before a slow discovery would start in the past.
            now_s = wait_for_clock(executor, node)
            if now_s is None:
                return EXIT_FAILED
            message, sent_line = goal.build(now_s)
        except ShutdownRequested:
            log.warning(f"interrupted before the {goal.kind} was sent")
            return EXIT_INTERRUPTED
        follower = _Follower(executor, node, client, goal, options, progress)
        log.info(sent_line)
        return follower.run(message)
    finally:
        client.destroy()  # destroy_node leaves waitables alone


def _spin_until(executor: Any, condition: Callable[[], bool], timeout_s: float) -> bool:
    """Spin until ``condition()``; False after ``timeout_s``. Ctrl-C/SIGTERM raise
    ShutdownRequested between two spins."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        remaining_s = deadline - time.monotonic()
        if remaining_s <= 0.0:
            return False
        spin_once(executor, min(SPIN_S, remaining_s))
    return True


def _spin_plain(executor: Any, condition: Callable[[], bool], timeout_s: float) -> bool:
    """As ``_spin_until``, deaf to signals: the bounded wait for a cancel's answer."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        remaining_s = deadline - time.monotonic()
        if remaining_s <= 0.0:
            return False
        executor.spin_once(timeout_sec=min(SPIN_S, remaining_s))
    return True


class _Follower:
    """One sent goal: its goal handle and result futures (rclpy.action, Jazzy), its feedback,
    and the cancel when the tool gives up on it."""

    def __init__(
        self,
        executor: Any,
        node: Any,
        client: Any,
        goal: ActionGoal,
        options: FollowOptions,
        progress: ProgressLine | None,
    ) -> None:
        self.executor, self.client, self.goal, self.options = executor, client, goal, options
        self.log = node.get_logger()
        self.where = action_path(node.get_namespace(), goal.action_name)
        self.cancel_service = cancel_service(node.get_namespace(), options.controller)
        self.progress = progress if progress is not None else ProgressLine(sys.stderr)
        self.sent: Any = None  # Future of the ClientGoalHandle
        self.handle: Any = None  # the ClientGoalHandle once answered (kept: rclpy holds a weakref)
        self.result: Any = None  # Future of the GetResult response
        self.feedbacks = 0
        self.printing = options.wait  # the progress line, until the tool stops following

    def run(self, message: Any) -> int:
        try:
            return self._follow(message)
        except ShutdownRequested:
            self._stop_printing()
            return self._interrupted()

    def _on_feedback(self, msg: Any) -> None:
        self.feedbacks += 1
        if self.printing:
            self.progress.show(self.goal.describe_feedback(msg.feedback))

    def _stop_printing(self) -> None:
        """End the progress line: what follows (the cancel's wait, the last line) prints none."""
        self.printing = False
        self.progress.end()

    def _follow(self, message: Any) -> int:
        kind, start_s = self.goal.kind, time.monotonic()
        self.sent = self.client.send_goal_async(message, feedback_callback=self._on_feedback)
        if not _spin_until(self.executor, self.sent.done, RESPONSE_TIMEOUT_S):
            self.log.error(
                f"no answer to the {kind} from {self.where} within {RESPONSE_TIMEOUT_S:g} s; "
                f"if the base moves, stop it with `ros2 service call {self.cancel_service} "
                "std_srvs/srv/Trigger`"
            )
            return EXIT_FAILED
        if not self._accepted():
            return EXIT_FAILED
        if not self.options.wait:
            # The controller accepts every goal and aborts a refused one at once: a first
            # feedback says it runs, an early result that it did not.
            _spin_until(
                self.executor, lambda: self.result.done() or self.feedbacks > 0, NO_WAIT_LOOK_S
            )
            if self.result.done():
                return log_report(self.log, result_report(kind, self._ending()))
            self.log.info(f"{kind} accepted (--no-wait: it goes on without this tool)")
            return EXIT_OK
        left_s = self.options.timeout_s - (time.monotonic() - start_s)
        ended = _spin_until(self.executor, self.result.done, left_s)
        self._stop_printing()
        if ended:
            return log_report(self.log, result_report(kind, self._ending()))
        return self._cancel(TIMED_OUT)

    def _accepted(self) -> bool:
        self.handle = self.sent.result()
        if not self.handle.accepted:
            self.log.error(f"the {self.goal.kind} was refused by {self.where}")
            return False
        self.result = self.handle.get_result_async()
        return True

    def _interrupted(self) -> int:
        kind = self.goal.kind
        if self.options.detach:
            self.log.warning(f"interrupted: the {kind} is left running (--detach)")
            return EXIT_INTERRUPTED
        if self.handle is None:  # the answer to the goal must come before it can be cancelled
            if not _spin_plain(self.executor, self.sent.done, RESPONSE_TIMEOUT_S):
                self.log.error(
                    f"interrupted: no answer to the {kind} within {RESPONSE_TIMEOUT_S:g} s; if "
                    f"the base moves, stop it with `ros2 service call {self.cancel_service} "
                    "std_srvs/srv/Trigger`"
                )
                return EXIT_INTERRUPTED
            if not self._accepted():
                return EXIT_INTERRUPTED
        if self.result.done():
            ending = self._ending()
            return log_report(self.log, self._cancel_report(INTERRUPTED, None, ending))
        return self._cancel(INTERRUPTED)

    def _cancel(self, why: str) -> int:
        """Cancel the goal, wait (bounded) for the answer and the result, say what happened."""
        answer = self.handle.cancel_goal_async()

        def settled() -> bool:
            # The result ends the wait; so does a cancel refused (the goal goes on: say so now).
            if self.result.done():
                return True
            code = self._answer(answer)
            return code is not None and code not in (
                CANCEL_ERROR_NONE,
                CANCEL_ERROR_GOAL_TERMINATED,
            )

        _spin_plain(self.executor, settled, CANCEL_TIMEOUT_S)
        ending = self._ending() if self.result.done() else None
        return log_report(self.log, self._cancel_report(why, self._answer(answer), ending))

    def _cancel_report(self, why: str, answer: int | None, ending: Ending | None) -> Any:
        return cancel_report(
            self.goal.kind,
            why,
            answer,
            ending,
            timeout_s=self.options.timeout_s,
            waited_s=CANCEL_TIMEOUT_S,
            cancel_service=self.cancel_service,
        )

    def _answer(self, future: Any) -> int | None:
        """The CancelGoal return code for our goal, None before the answer."""
        if not future.done():
            return None
        response = future.result()
        ours = bytes(self.handle.goal_id.uuid)
        listed = any(bytes(g.goal_id.uuid) == ours for g in response.goals_canceling)
        return cancel_code(int(response.return_code), listed)

    def _ending(self) -> Ending:
        response = self.result.result()  # GetResultService.Response: status, result
        result = response.result
        return Ending(
            int(response.status),
            int(getattr(result, "error_code", 0)),
            str(getattr(result, "error_msg", "")),
        )
