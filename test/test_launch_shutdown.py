"""``ros2 launch omni_base bringup.launch.py`` ends as a user ends it, and leaves nothing behind.

Ctrl-C as a terminal sends it: SIGINT to the whole process group (launch then forwards a second
one to each node), from a process whose SIGINT is at its default disposition (a background job's
children start with SIGINT ignored, and then everything looks clean). Each launch runs in its own
session; the test waits for both nodes' "ready" lines, signals the group, and waits for the
launch to exit and for the group to be empty.

Each test skips where ROS 2 (rclpy, ``ros2``, an installed omni_base) is absent; they run in the
colcon workspace on Jazzy. ``OMNI_BASE_SIGINT_REPEATS`` sets how many launches the repetition
test signals (default 3; the issue's target is 100 of 100 clean).
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

READY = ("controller ready", "sim_driver ready")
START_TIMEOUT_S = 60.0  # a loaded 2-core machine imports rclpy and numpy slowly
EXIT_TIMEOUT_S = 30.0  # launch's own SIGINT → SIGTERM → SIGKILL escalation takes ≤ 10 s
TRACEBACK_MARKERS = ("Traceback", "has died", "RuntimeError", "KeyboardInterrupt")


def _need_installed_omni_base() -> None:
    if importlib.util.find_spec("rclpy") is None or shutil.which("ros2") is None:
        pytest.skip("needs ROS 2 Jazzy (rclpy, ros2): run by colcon test")
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        get_package_share_directory("omni_base")
    except PackageNotFoundError:
        pytest.skip("omni_base is not installed in the sourced workspace")


def _as_from_a_terminal() -> None:
    """In the child: own session and process group, SIGINT and SIGTERM at their defaults."""
    os.setsid()
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class Launch:
    def __init__(self, log: Path, *arguments: str) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
        self.log = log
        self._out = log.open("wb")
        self.proc = subprocess.Popen(
            ["ros2", "launch", "omni_base", "bringup.launch.py", *arguments],
            stdin=subprocess.DEVNULL,
            stdout=self._out,
            stderr=subprocess.STDOUT,
            env=env,
            preexec_fn=_as_from_a_terminal,
        )
        self.pgid = self.proc.pid

    def text(self) -> str:
        return self.log.read_text(encoding="utf-8", errors="replace")

    def wait_for(self, condition, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    def ready(self) -> bool:
        text = self.text()
        return all(line in text for line in READY)

    def group_empty(self) -> bool:
        try:
            os.killpg(self.pgid, 0)
        except ProcessLookupError:
            return True
        return False

    def close(self) -> None:
        """Whatever happened, nothing of this launch survives the test."""
        if not self.group_empty():
            os.killpg(self.pgid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(timeout=10.0)
        self._out.close()


def _sigint_group_and_check(launch: Launch) -> None:
    assert launch.wait_for(launch.ready, START_TIMEOUT_S), launch.text()[-3000:]
    assert launch.proc.poll() is None, f"the launch ended by itself:\n{launch.text()[-3000:]}"
    os.killpg(launch.pgid, signal.SIGINT)
    code = launch.proc.wait(timeout=EXIT_TIMEOUT_S)
    assert launch.wait_for(launch.group_empty, EXIT_TIMEOUT_S), "nodes left running"
    text = launch.text()
    assert code == 0, text[-3000:]
    for marker in TRACEBACK_MARKERS:
        assert marker not in text, text[-3000:]
    assert text.count("process has finished cleanly") >= 2, text[-3000:]


def test_a_params_file_without_frame_prefix_launches_and_stops_cleanly(tmp_path: Path) -> None:
    _need_installed_omni_base()
    params = tmp_path / "m.yaml"
    params.write_text("controller:\n  ros__parameters:\n    kp: [6.0, 6.0, 6.0]\n")
    launch = Launch(tmp_path / "launch.log", f"params_file:={params}")
    try:
        _sigint_group_and_check(launch)
        assert "'frame_prefix'" not in launch.text()
    finally:
        launch.close()


def test_an_error_in_the_launch_logic_leaves_no_node_running(tmp_path: Path) -> None:
    _need_installed_omni_base()
    launch = Launch(tmp_path / "launch.log", "use_sim_time:=maybe")
    try:
        code = launch.proc.wait(timeout=START_TIMEOUT_S)
        assert launch.wait_for(launch.group_empty, EXIT_TIMEOUT_S), "nodes left running"
        text = launch.text()
        assert code != 0, text[-3000:]
        assert "use_sim_time:=maybe must be true or false" in text
        assert not any(line in text for line in READY), text[-3000:]
    finally:
        launch.close()


def test_repeated_ctrl_c_of_the_process_group_is_always_clean(tmp_path: Path) -> None:
    _need_installed_omni_base()
    repeats = int(os.environ.get("OMNI_BASE_SIGINT_REPEATS", "3"))
    for i in range(repeats):
        launch = Launch(tmp_path / f"launch_{i}.log")
        try:
            _sigint_group_and_check(launch)
        finally:
            launch.close()
