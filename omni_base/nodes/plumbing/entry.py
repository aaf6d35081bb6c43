"""The console scripts' entry points: a Ctrl-C while a program is still starting ends it quietly.

``ros2 run omni_base controller`` first imports the node's module and with it rclpy, the message
packages and numpy, a fraction of a second in which Python's default handler would raise
KeyboardInterrupt inside some import and print a traceback of import machinery. So each entry
point here installs, before it imports its program, a SIGINT handler that ends the process at
once with exit code 130 (128 + SIGINT, as a shell reports a program it stopped) and prints
nothing: nothing has started that would need stopping. The program's own handling replaces it
when it starts (``shutdown.install`` in every node's and tool's ROS session, omni-base-sim's own
handler). A SIGINT the shell started us with ignored (a background job) stays ignored.

Imports nothing heavy, and nothing of omni_base but by name when called.
"""

from __future__ import annotations

import importlib
import os
import signal
import threading
from typing import Any

EXIT_INTERRUPTED = 128 + signal.SIGINT  # 130

# console script name → the module whose main() it runs (setup.py lists these functions).
PROGRAMS = {
    "omni-base-sim": "omni_base.tools.sim_cli",
    "controller": "omni_base.nodes.controller",
    "sim_driver": "omni_base.nodes.sim_driver",
    "driver": "omni_base.nodes.driver",
    "board_emulator": "omni_base.nodes.board_emulator",
    "board_check": "omni_base.nodes.board_check",
    "tune": "omni_base.nodes.tune",
    "send_goal": "omni_base.nodes.send_goal",
    "send_trajectory": "omni_base.nodes.send_trajectory",
    "record_run": "omni_base.nodes.record_run",
    "calibrate": "omni_base.nodes.calibrate",
}


def _exit_quietly(signum: int, _frame: object) -> None:
    """While starting: end at once, no output. Never an exception, which an import could turn
    into another error or swallow; no clean-up to skip, since nothing runs yet."""
    os._exit(128 + signum)


def guard_start() -> None:
    """Install the starting-up SIGINT handler (the main thread only; an ignored SIGINT stays)."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _exit_quietly)


def run(module_name: str, function: str = "main") -> Any:
    """Guard, import ``module_name`` and call its ``function``; what it returns (the exit code).

    The guard stays until the program installs its own SIGINT handler: the tools import rclpy
    only inside their main, and their ROS session installs the handler right after that import.
    """
    guard_start()
    return getattr(importlib.import_module(module_name), function)()


def omni_base_sim() -> Any:
    return run(PROGRAMS["omni-base-sim"])


def controller() -> Any:
    return run(PROGRAMS["controller"])


def sim_driver() -> Any:
    return run(PROGRAMS["sim_driver"])


def driver() -> Any:
    return run(PROGRAMS["driver"])


def board_emulator() -> Any:
    return run(PROGRAMS["board_emulator"])


def board_check() -> Any:
    return run(PROGRAMS["board_check"])


def tune() -> Any:
    return run(PROGRAMS["tune"])


def send_goal() -> Any:
    return run(PROGRAMS["send_goal"])


def send_trajectory() -> Any:
    return run(PROGRAMS["send_trajectory"])


def record_run() -> Any:
    return run(PROGRAMS["record_run"])


def calibrate() -> Any:
    return run(PROGRAMS["calibrate"])
