"""What send_goal and send_trajectory say and exit with, decided without rclpy.

An action goal ends with a ``GoalStatus`` and, for Nav2's actions, an ``error_code`` and an
``error_msg``; a tool that gave up (``--timeout``, Ctrl-C) cancelled it first and knows what the
server answered. These functions turn that into the exit code and the one line the tool logs,
and ``ProgressLine`` prints the feedback: one line rewritten in place on a terminal, at most one
line a second into a pipe or a file.

Exit codes, one meaning each:

===== ===========================================================================================
code  meaning
===== ===========================================================================================
0     reached (``--no-wait``: accepted and running)
1     aborted or rejected (the error code's name and the message are printed; the controller's
      ``~/cancel`` aborts with ``NONE``), cancelled by another client, no action server within a
      few seconds (is the controller running?), or no ``/clock`` with ``use_sim_time``
2     bad arguments (argparse), before anything is sent
124   ``--timeout`` expired: the goal was cancelled (as ``timeout(1)`` exits)
130   interrupted by Ctrl-C or SIGTERM: the goal was cancelled, unless ``--detach`` (128 + SIGINT,
      as a shell reports it)
===== ===========================================================================================

A cancel the server did not confirm is said loudly, with the controller's ``~/cancel`` service
to call; the exit code stays 124 or 130.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

from omni_base import action_goals as ag
from omni_base.nodes.plumbing.one_shot import EXIT_INTERRUPTED

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_TIMED_OUT = 124

EXIT_CODES_EPILOG = (
    "exit codes: 0 reached (--no-wait: accepted); 1 aborted or rejected (the reason is printed), "
    "or no action server (is the controller running?); 2 bad arguments; 124 --timeout expired "
    "(the goal was cancelled); 130 Ctrl-C, 143 SIGTERM (the goal was cancelled unless --detach)."
)

# action_msgs/msg/GoalStatus (Jazzy); a test compares them with the generated class.
STATUS_UNKNOWN = 0
STATUS_ACCEPTED = 1
STATUS_EXECUTING = 2
STATUS_CANCELING = 3
STATUS_SUCCEEDED = 4
STATUS_CANCELED = 5
STATUS_ABORTED = 6
STATUS_NAMES = {
    STATUS_UNKNOWN: "UNKNOWN",
    STATUS_ACCEPTED: "ACCEPTED",
    STATUS_EXECUTING: "EXECUTING",
    STATUS_CANCELING: "CANCELING",
    STATUS_SUCCEEDED: "SUCCEEDED",
    STATUS_CANCELED: "CANCELED",
    STATUS_ABORTED: "ABORTED",
}

# action_msgs/srv/CancelGoal.Response.return_code (Jazzy).
CANCEL_ERROR_NONE = 0
CANCEL_ERROR_REJECTED = 1
CANCEL_ERROR_UNKNOWN_GOAL_ID = 2
CANCEL_ERROR_GOAL_TERMINATED = 3

# FollowPath.Result's codes (nav2_msgs, Jazzy): those the controller sends (action_goals) and the
# rest of Nav2's controller server, so a tool pointed at Nav2 itself names them too.
ERROR_NAMES = {
    ag.NONE: "NONE",
    ag.UNKNOWN: "UNKNOWN",
    101: "INVALID_CONTROLLER",
    102: "TF_ERROR",
    ag.INVALID_PATH: "INVALID_PATH",
    104: "PATIENCE_EXCEEDED",
    105: "FAILED_TO_MAKE_PROGRESS",
    ag.NO_VALID_CONTROL: "NO_VALID_CONTROL",
    ag.CONTROLLER_TIMED_OUT: "CONTROLLER_TIMED_OUT",
}

TIMED_OUT, INTERRUPTED = "timed out", "interrupted"  # why a tool cancels its goal


def error_name(code: int) -> str:
    """``INVALID_PATH (103)``; a code no table names is shown as a number."""
    name = ERROR_NAMES.get(code)
    return f"{name} ({code})" if name else f"error code {code}"


@dataclass(frozen=True)
class Report:
    """The tool's exit code and its last line, at a logger level (info, warning or error)."""

    exit_code: int
    level: str
    text: str


@dataclass(frozen=True)
class Ending:
    """How the server says a goal ended: its GoalStatus and the result's error code and text."""

    status: int
    error_code: int = ag.NONE
    error_msg: str = ""


def result_report(kind: str, ending: Ending) -> Report:
    """The exit code and line for a goal that ended on its own (the tool did not cancel it)."""
    if ending.status == STATUS_SUCCEEDED:
        return Report(EXIT_OK, "info", f"{kind} reached")
    msg = ending.error_msg.strip()
    if ending.status == STATUS_ABORTED:
        reason = msg or "no reason given"
        return Report(
            EXIT_FAILED, "error", f"{kind} aborted: {error_name(ending.error_code)}: {reason}"
        )
    if ending.status == STATUS_CANCELED:
        return Report(
            EXIT_FAILED,
            "error",
            f"{kind} cancelled by another client" + (f" ({msg})" if msg else ""),
        )
    name = STATUS_NAMES.get(ending.status, str(ending.status))
    return Report(EXIT_FAILED, "error", f"{kind} ended with status {name}")


def cancel_code(return_code: int, ours_listed: bool) -> int:
    """The CancelGoal answer for our goal: rclpy's server keeps ``ERROR_NONE`` when its cancel
    callback refused and only leaves the goal out of ``goals_canceling``, so that is a refusal."""
    if return_code == CANCEL_ERROR_NONE and not ours_listed:
        return CANCEL_ERROR_REJECTED
    return return_code


CANCEL_ANSWERS = {
    None: "no answer",
    CANCEL_ERROR_REJECTED: "refused",
    CANCEL_ERROR_UNKNOWN_GOAL_ID: "the server does not know the goal",
}


def cancel_report(
    kind: str,
    why: str,
    answer: int | None,
    ending: Ending | None,
    *,
    timeout_s: float,
    waited_s: float,
    cancel_service: str,
) -> Report:
    """After the tool cancelled its goal (``why``: TIMED_OUT or INTERRUPTED): what the server
    answered (``answer``: a CancelGoal return code, None without one) and how the goal ended
    (``ending``, None if no result came within ``waited_s``).

    Interrupted exits 130 whatever became of the goal. Timed out exits 124, unless the goal
    ended on its own meanwhile (reached or aborted as the time ran out): then its result decides.
    A cancel nobody confirmed is an error line that says how to stop the base.
    """
    code = EXIT_TIMED_OUT if why == TIMED_OUT else EXIT_INTERRUPTED
    head = f"--timeout {timeout_s:g} s expired" if why == TIMED_OUT else "interrupted"
    if ending is not None and ending.status == STATUS_CANCELED:
        return Report(code, "warning", f"{head}: {kind} cancelled, the base stops")
    if ending is not None:  # it ended on its own before the cancel took effect
        own = result_report(kind, ending)
        exit_code = own.exit_code if why == TIMED_OUT else code
        return Report(exit_code, own.level, f"{head}; meanwhile the {own.text}")
    if answer == CANCEL_ERROR_NONE:
        return Report(
            code,
            "warning",
            f"{head}: cancel accepted, the base stops (no result within {waited_s:g} s)",
        )
    if answer == CANCEL_ERROR_GOAL_TERMINATED:
        return Report(code, "warning", f"{head}; the {kind} had already ended")
    said = CANCEL_ANSWERS.get(answer, f"answer {answer}")
    return Report(
        code,
        "error",
        f"{head}: the cancel was NOT confirmed ({said} within {waited_s:g} s): the base may still "
        f"move; stop it with `ros2 service call {cancel_service} std_srvs/srv/Trigger`",
    )


def action_path(namespace: str, name: str) -> str:
    """The full name a relative action name gets in ``namespace`` (/robot1/navigate_to_pose)."""
    ns = namespace.strip("/")
    return f"/{ns}/{name}" if ns else f"/{name}"


def number(value: float, fmt: str) -> str:
    """``value`` formatted, or ``?`` for a NaN or infinity (float32 feedback may carry them)."""
    return format(value, fmt) if math.isfinite(value) else "?"


class ProgressLine:
    """Feedback as one progress line: on a terminal rewritten in place (``\\r``, at most every
    ``TTY_INTERVAL_S``), elsewhere one line per ``LOG_INTERVAL_S`` at most, so a log file grows
    by a line a second however fast the server sends feedback."""

    TTY_INTERVAL_S = 0.1
    LOG_INTERVAL_S = 1.0

    def __init__(
        self,
        stream: TextIO,
        tty: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._stream = stream
        self.tty = stream.isatty() if tty is None else tty
        self._interval_s = self.TTY_INTERVAL_S if self.tty else self.LOG_INTERVAL_S
        self._clock = clock
        self._last_s = -math.inf
        self._width = 0  # of the line now on the terminal, to blank what a shorter one leaves
        self.shown = 0

    def show(self, text: str) -> bool:
        """Print ``text`` unless the last line was printed less than the interval ago."""
        now_s = self._clock()
        if now_s - self._last_s < self._interval_s:
            return False
        self._last_s = now_s
        if self.tty:
            self._stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
        else:
            self._stream.write(text + "\n")
        self._stream.flush()
        self.shown += 1
        return True

    def end(self) -> None:
        """End a rewritten line, so the next log line starts on a line of its own."""
        if self.tty and self._width:
            self._stream.write("\n")
            self._stream.flush()
            self._width = 0


def log_report(logger: Any, report: Report) -> int:
    """Log the report's line at its level; its exit code."""
    getattr(logger, report.level)(report.text)
    return report.exit_code
