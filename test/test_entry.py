"""A Ctrl-C in a program's first fraction of a second (still importing) ends it quietly with 130.

Real processes and real signals: the program is started the way its console script starts it
(``omni_base.nodes.plumbing.entry``), imports a module that is deliberately slow to import (it
says so, then sleeps: rclpy's and the message packages' imports stand in no other way here),
and gets SIGINT sent to its process group, as a terminal's Ctrl-C does. Each child runs in its
own session, with SIGINT at its default disposition: a suite started as a background job has it
ignored, inherited, and would then test nothing (the child says what its handler is, and the
test asserts it). Tools stopped by Ctrl-C once running exit 130 too, after their clean-up.
"""

from __future__ import annotations

import ast
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omni_base.drivers import protocol as p
from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.nodes.plumbing import entry

ROOT = Path(__file__).resolve().parents[1]
SLOW_IMPORT = """
import signal
import sys
import time

handler = signal.getsignal(signal.SIGINT)
name = getattr(handler, "__name__", None) or signal.Handlers(handler).name
print(f"importing, SIGINT handler {name}", flush=True)
time.sleep(60)  # an import that takes long; the test's SIGINT comes meanwhile


def main():
    return 0
"""


def _start_in_own_group(args: list[str], env: dict[str, str], sigint=signal.SIG_DFL):
    def child_signals() -> None:
        signal.signal(signal.SIGINT, sigint)

    return subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        cwd=ROOT,
        env=env,
        start_new_session=True,  # its own process group, for killpg
        preexec_fn=child_signals,
    )


def _readline(stream, timeout_s: float) -> str:
    ready, _, _ = select.select([stream], [], [], timeout_s)
    assert ready, f"no output within {timeout_s} s"
    return stream.readline()


def _slow_program(tmp_path: Path) -> dict[str, str]:
    (tmp_path / "slow_program.py").write_text(SLOW_IMPORT)
    path = os.pathsep.join(filter(None, [str(tmp_path), str(ROOT), os.environ.get("PYTHONPATH")]))
    return dict(os.environ, PYTHONPATH=path)


def _interrupt_while_importing(tmp_path: Path, code: str) -> tuple[int, str, str]:
    proc = _start_in_own_group([sys.executable, "-c", code], _slow_program(tmp_path))
    try:
        first = _readline(proc.stdout, 60.0)
        assert first.startswith("importing"), first + proc.stderr.read()
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, first, out + err


# What the console script setuptools writes does: import the entry function, exit with it.
THROUGH_ENTRY = (
    "import sys; from omni_base.nodes.plumbing import entry; sys.exit(entry.run('slow_program'))"
)
WITHOUT_ENTRY = "import sys; import slow_program; sys.exit(slow_program.main())"


def test_ctrl_c_while_the_program_imports_exits_130_and_prints_nothing(tmp_path: Path) -> None:
    code, first, output = _interrupt_while_importing(tmp_path, THROUGH_ENTRY)
    assert "SIGINT handler _exit_quietly" in first  # installed, not ignored
    assert code == entry.EXIT_INTERRUPTED == 130, output
    assert output == ""


def test_without_the_entry_guard_the_same_ctrl_c_prints_a_traceback(tmp_path: Path) -> None:
    """The control: what a console script pointing at the module itself did (Python ends an
    uncaught KeyboardInterrupt by SIGINT's default action, after the traceback)."""
    code, first, output = _interrupt_while_importing(tmp_path, WITHOUT_ENTRY)
    assert "SIGINT handler default_int_handler" in first  # a terminal's Python, not ignored
    assert code == -signal.SIGINT, output
    assert "Traceback" in output and "KeyboardInterrupt" in output, output


def test_a_sigint_ignored_at_start_stays_ignored(tmp_path: Path) -> None:
    """A background job's SIGINT is ignored (POSIX); the guard must not make Ctrl-C reach it."""
    env = _slow_program(tmp_path)
    proc = _start_in_own_group([sys.executable, "-c", THROUGH_ENTRY], env, signal.SIG_IGN)
    try:
        first = _readline(proc.stdout, 60.0)
        assert "SIGINT handler SIG_IGN" in first, first
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.communicate(timeout=30.0)
    assert proc.returncode == -signal.SIGTERM


def test_every_console_script_goes_through_the_entry_guard_to_a_main() -> None:
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    scripts = [
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and " = " in node.value
    ]
    listed = dict(s.split(" = ") for s in scripts)
    assert set(listed) == set(entry.PROGRAMS)
    for name, target in listed.items():
        function = name.replace("-", "_")
        assert target == f"omni_base.nodes.plumbing.entry:{function}"
        assert callable(getattr(entry, function))
        module_path = ROOT / (entry.PROGRAMS[name].replace(".", "/") + ".py")
        assert "\ndef main(" in module_path.read_text(encoding="utf-8"), module_path
    script = (ROOT / "scripts" / "omni-base-sim").read_text(encoding="utf-8")
    assert "entry import omni_base_sim" in script


@pytest.mark.parametrize(
    ("tool", "options"),
    [("board_check", ["--hold", "20"]), ("tune", [])],
    ids=["board_check", "tune"],
)
def test_a_tool_stopped_by_ctrl_c_sends_stop_then_exits_130(
    tmp_path: Path, tool: str, options: list[str]
) -> None:
    """The no-ROS board_check (jogging) or tune (identifying), driving a real-time board, gets
    a terminal's Ctrl-C: it closes the port with a STOP (the clean-up), says so, and exits 130,
    no traceback."""
    board = BoardEmulator(link_path=str(tmp_path / "board"))
    received: list[p.MessageType] = []
    handle = board._handle

    def recording(frame: p.Frame, now_s: float) -> None:  # what the board was sent, in order
        received.append(frame.msg_type)
        handle(frame, now_s)

    board._handle = recording  # type: ignore[method-assign]
    board.start()
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    args = [sys.executable, "-m", f"omni_base.drivers.{tool}", "--port", board.port_path]
    proc = _start_in_own_group([*args, *options], env)
    try:
        _wait_for(lambda: any(board.targets_rad_s), 60.0, "a wheel turning")
        assert proc.poll() is None
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30.0)
        _wait_for(lambda: p.MessageType.STOP in received, 10.0, "the STOP reaching the board")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        board.close()
    assert proc.returncode == 130, out + err
    assert f"{tool}: interrupted; the board was told to stop" in out, out + err
    assert "Traceback" not in out + err, out + err
    assert not any(board.targets_rad_s)


def _wait_for(condition, within_s: float, what: str) -> None:
    deadline = time.monotonic() + within_s
    while not condition():
        assert time.monotonic() < deadline, f"{what}: not within {within_s} s"
        time.sleep(0.01)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_tool_exits_128_plus_the_signal(signum: int) -> None:
    """What the ROS tools return once interrupted (one_shot.interrupted_exit_code): 130 for
    Ctrl-C, 143 for SIGTERM, and 1 (not done) when the ROS context ended without a signal."""
    from omni_base.nodes.plumbing import one_shot, shutdown

    saved = {s: signal.getsignal(s) for s in shutdown.SIGNALS}
    shutdown.reset()
    try:
        assert one_shot.interrupted_exit_code() == one_shot.EXIT_NOT_DONE
        shutdown.install()
        signal.raise_signal(signum)
        assert one_shot.interrupted_exit_code() == 128 + signum
        assert one_shot.EXIT_INTERRUPTED == 128 + signal.SIGINT
    finally:
        for s, handler in saved.items():
            signal.signal(s, handler)
        shutdown.reset()
