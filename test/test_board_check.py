"""board_check against boards with deliberately miswired models.

The board under test is the fixture ``make_board`` (a factory taking a ``Wiring``), once the Python
emulator and once the firmware under simavr (its harness miswires the model the same ways); each
board is a class with four members (``port``, ``advance``, ``rim_turn_rad``, ``close``). Host and
board run in lock-step on one fake clock: the check's ``sleep(dt)`` advances the board.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pytest

from omni_base.drivers import board_check as cli
from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.drivers.emulator_config import EmulatorConfig
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.wiring_check import CheckConfig, CheckReport, Rim, WheelFinding, run_check
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import EncoderConfig
from omni_base.sim.simulation import PlantConfig

CONFIG = CheckConfig(speed_rad_s=1.0, hold_s=0.6, settle_s=0.25, coast_s=0.3)


@dataclass(frozen=True)
class Wiring:
    """How a board is (mis)wired; wheel indices are 0-based."""

    reversed_motors: tuple[int, ...] = ()  # leads swapped: a positive drive turns it backwards
    swapped_encoders: tuple[int, ...] = ()  # A/B swapped: counts against its motor
    mounted_reversed: tuple[int, ...] = ()  # wired right, motor mounted the other way round
    gear_ratio: float = 1.0  # the board's real gearbox


class EmulatedBoard:
    """The Python emulator as the board under test."""

    def __init__(self, wiring: Wiring, tmp_path: Path) -> None:
        signs = tuple(-1 if i in wiring.mounted_reversed else 1 for i in range(3))
        plant = PlantConfig(
            encoder=EncoderConfig(gear_ratio=wiring.gear_ratio),
            wheel_speed_noise_std=0.0,
            slip_std=0.0,
        )
        config = EmulatorConfig(
            BaseGeometry(wheel_signs=signs),
            plant,
            reversed_motors=wiring.reversed_motors,
            swapped_encoders=wiring.swapped_encoders,
        )
        self.emulator = BoardEmulator(config, link_path=str(tmp_path / "board"))
        self.port = self.emulator.port_path
        self.t_s = 0.0
        self._signs = signs

    def advance(self, dt_s: float) -> None:
        self.t_s += dt_s
        self.emulator.step(self.t_s)

    def rim_turn_rad(self, wheel: int) -> float:
        """How far the rim of ``wheel`` has turned forward (D_i) since power-up: the truth a
        person watching the wheel sees."""
        return self._signs[wheel] * self.emulator.plant.wheel_angles_rad[wheel]

    def close(self) -> None:
        self.emulator.close()


class FirmwareBoard:
    """The motor-board firmware in simavr, wired to the harness's motor model."""

    def __init__(self, wiring: Wiring, tmp_path: Path) -> None:
        from omni_base.drivers.firmware_files import SimavrUnavailableError
        from omni_base.drivers.simavr_harness import SimavrBoard

        if wiring.gear_ratio != 1.0:
            pytest.skip("the firmware's gear ratio is compiled in (GEAR_RATIO_MILLI)")
        signs = tuple(-1 if i in wiring.mounted_reversed else 1 for i in range(3))
        try:
            self.board = SimavrBoard(
                str(tmp_path / "fw-board"),
                BaseGeometry(wheel_signs=signs),
                reversed_motors=wiring.reversed_motors,
                swapped_encoders=wiring.swapped_encoders,
            )
        except SimavrUnavailableError as exc:
            pytest.skip(f"firmware board unavailable: {exc}")
        self.port = self.board.port_path
        self.t_s = 0.0
        self._signs = signs

    def advance(self, dt_s: float) -> None:
        self.t_s += dt_s
        self.board.step(self.t_s)

    def rim_turn_rad(self, wheel: int) -> float:
        return self._signs[wheel] * self.board.wheel_angles_rad[wheel]

    def close(self) -> None:
        self.board.close()


BOARDS = {"emulator": EmulatedBoard, "firmware": FirmwareBoard}


@pytest.fixture(params=list(BOARDS))
def make_board(request, tmp_path: Path):
    boards = []

    def make(wiring: Wiring = Wiring()):
        board = BOARDS[request.param](wiring, tmp_path)
        boards.append(board)
        return board

    yield make
    for board in boards:
        board.close()


class Watcher:
    """A person watching the wheels: answers from the board's true rim motion."""

    def __init__(self, board) -> None:
        self.board = board
        self.at_question: dict[int, float] = {}
        self.questions: list[str] = []

    def rim(self, wheel: int, question: str) -> Rim:
        self.questions.append(question)
        turned = self.board.rim_turn_rad(wheel)
        self.at_question[wheel] = turned
        if abs(turned) < 0.1:
            return Rim.UNKNOWN
        return Rim.FORWARD if turned > 0 else Rim.BACKWARD

    def one_turn(self, wheel: int, question: str) -> bool:
        self.questions.append(question)
        turned = abs(self.board.rim_turn_rad(wheel) - self.at_question[wheel])
        return abs(turned - 2 * math.pi) < 0.1 * 2 * math.pi


def check(board, watch: bool = True, turn: bool = False, host_gear: float = 1.0) -> CheckReport:
    backend = SerialBackend(cli.check_serial_config(board.port, 115200, 32))
    watcher = Watcher(board)
    try:
        return run_check(
            backend,
            EncoderConfig(gear_ratio=host_gear),
            clock=lambda: board.t_s,
            sleep=board.advance,
            config=CONFIG,
            rim_observer=watcher.rim if watch else None,
            turn_observer=watcher.one_turn if turn else None,
        )
    finally:
        backend.close()


def test_a_correctly_wired_base_passes(make_board) -> None:
    report = check(make_board())
    assert report.connected and report.ok, report.lines()
    assert report.wheel_signs == (1, 1, 1)
    for f in report.findings:
        assert f.moved_channel == f.wheel and f.encoder_sign == 1
        assert f.counts_per_rev == pytest.approx(1200, rel=0.02)  # 300 ppr × 4 × 1
        # Only the jogged wheel moved.
        assert all(abs(d) <= 1 for j, d in enumerate(f.deltas) if j != f.wheel)
    assert "wheel_signs: [1, 1, 1] (as configured)" in report.lines()


def test_a_reversed_motor_is_told_apart_from_a_reversed_encoder_by_watching(make_board) -> None:
    report = check(make_board(Wiring(reversed_motors=(1,), swapped_encoders=(2,))))
    first, motor, encoder = report.findings
    assert first.ok
    assert motor.encoder_sign == -1 and motor.rim is Rim.BACKWARD
    assert any("MOTOR_INVERT_MASK" in a and "bit 1" in a for a in motor.advice)
    assert encoder.encoder_sign == -1 and encoder.rim is Rim.FORWARD
    assert any("ENCODER_INVERT_MASK" in a and "bit 2" in a for a in encoder.advice)
    assert report.wheel_signs == (1, 1, 1)  # once those are fixed
    assert not report.ok


def test_without_watching_it_says_what_it_cannot_know(make_board) -> None:
    report = check(make_board(Wiring(reversed_motors=(0,))), watch=False)
    wheel = report.findings[0]
    assert wheel.encoder_sign == -1 and wheel.rim is Rim.UNKNOWN and wheel.wheel_sign is None
    assert any("which one the encoder cannot tell" in m for m in wheel.problems)
    assert report.wheel_signs is None
    assert any("wheel_signs: unknown" in line for line in report.lines())
    # The two healthy wheels: motor and encoder agree, but the rim direction is still unknown.
    assert report.findings[1].ok and report.findings[1].wheel_sign is None


def test_a_motor_mounted_the_other_way_round_needs_a_wheel_sign(make_board) -> None:
    report = check(make_board(Wiring(mounted_reversed=(2,))))
    assert report.ok, report.lines()
    assert report.wheel_signs == (1, 1, -1)
    assert "wheel_signs: [1, 1, -1] (configured: [1, 1, 1])" in report.lines()


def test_motor_and_encoder_both_reversed_agree_and_need_a_wheel_sign(make_board) -> None:
    report = check(make_board(Wiring(reversed_motors=(1,), swapped_encoders=(1,))))
    wheel = report.findings[1]
    assert wheel.encoder_sign == 1 and wheel.rim is Rim.BACKWARD and wheel.ok
    assert report.wheel_signs == (1, -1, 1)


def test_counts_per_revolution_and_the_board_constants_are_checked(make_board) -> None:
    report = check(make_board(Wiring(gear_ratio=2.0)))  # the host's parameters say 1
    assert any("gear ratio is 2 but parameter 'encoder_gear_ratio' is 1" in n for n in report.notes)
    for f in report.findings:
        assert f.counts_per_rev == pytest.approx(2400, rel=0.02)
        assert any("per wheel revolution, expected 1200" in m for m in f.problems)
    assert not report.ok


def test_the_one_turn_test_confirms_the_counts_per_revolution(make_board) -> None:
    report = check(make_board(), turn=True)
    assert report.ok and all(f.one_turn_ok for f in report.findings)


def test_the_one_turn_test_catches_parameters_wrong_for_the_mechanics(make_board) -> None:
    # The host believes a gear of 2: one "revolution" of counts is two real ones, which the
    # person watching sees (the jog's rate and the v1.1 board's gear ratio say so too).
    report = check(make_board(), turn=True, host_gear=2.0)
    assert [f.one_turn_ok for f in report.findings] == [False, False, False]
    assert all(any("did not make one turn" in m for m in f.problems) for f in report.findings)
    assert any("parameter 'encoder_gear_ratio' is 2" in n for n in report.notes)


def test_a_runaway_is_reported_as_a_loop_on_a_reversed_counter() -> None:
    # A board closing its velocity loop on a counter that counts against its drive runs away; the
    # emulator has no such loop, so this is the diagnosis alone.
    from omni_base.drivers.wiring_check import _diagnose

    finding = WheelFinding(0, (-5000, 0, 0), 0, -1, None, True, Rim.FORWARD)
    _diagnose(finding, CONFIG, 1200.0)
    assert any("ran away" in m for m in finding.problems)
    assert any("ENCODER_INVERT_MASK" in a for a in finding.advice)


def test_no_board_is_a_clear_message(tmp_path: Path) -> None:
    backend = SerialBackend(cli.check_serial_config(str(tmp_path / "none"), 115200, 32))
    t = [0.0]

    def sleep(dt: float) -> None:
        t[0] += dt

    report = run_check(backend, EncoderConfig(), lambda: t[0], sleep, CONFIG)
    assert not report.connected and "no handshake" in report.message
    assert "parameter 'serial.port'" in report.message


def test_command_line_against_the_real_time_emulator(tmp_path: Path) -> None:
    link = str(tmp_path / "board")
    config = EmulatorConfig(plant=PlantConfig(wheel_speed_noise_std=0.0, slip_std=0.0))
    with BoardEmulator(config, link_path=link) as emulator:
        emulator.start()
        # Real time: rates are timed by the board's clock, so a busy host that delays reports
        # cannot stretch the measured counts per revolution.
        argv = ["--port", link, "--hold", "0.8", "--coast", "0.1", "--rim", "f,f,?"]
        lines: list[str] = []
        code = cli.main(argv, emit=lines.append)
    assert code == 0, lines
    assert any(line.startswith("wheel 3: OK") and "rim unknown" in line for line in lines)
    assert any("wheel_signs: unknown" in line for line in lines)


def test_interactive_answers_are_parsed() -> None:
    answers = iter(["f", "b", "?"])
    rim, turn = cli.ask(lambda _q: next(answers))
    assert [rim(i, "q") for i in range(3)] == [Rim.FORWARD, Rim.BACKWARD, Rim.UNKNOWN]
    answers = iter(["y", "n", ""])
    assert [turn(i, "q") for i in range(3)] == [True, False, None]
    assert cli.parse_rim_answers("f, b ,?") == (Rim.FORWARD, Rim.BACKWARD, Rim.UNKNOWN)
    with pytest.raises(ValueError, match="three answers"):
        cli.parse_rim_answers("f,b")


def test_the_node_runs_the_check_with_the_drivers_parameters(tmp_path: Path) -> None:
    pytest.importorskip("rclpy")
    from omni_base.nodes import board_check as node

    values = {spec.name: spec.default for spec in node.NODE_PARAMS}
    link = str(tmp_path / "board")
    values.update({"serial.port": link, "board_check.hold_s": 0.8, "board_check.rim": "f,f,f"})
    lines: list[str] = []
    with BoardEmulator(link_path=link) as emulator:
        emulator.start()
        assert node.run_from_values(values, lines.append) == node.EXIT_OK, lines
    assert "wheel_signs: [1, 1, 1] (as configured)" in lines
    values["board_check.rim"] = "f,x"
    assert node.run_from_values(values, lines.append) == node.EXIT_NO_BOARD
    assert "three answers" in lines[-1]


def test_the_command_line_names_its_own_option_for_a_bad_port(tmp_path: Path) -> None:
    """The no-ROS tool given --port blamed "(parameter 'serial.port')"."""
    lines: list[str] = []
    code = cli.main(["--port", str(tmp_path / "none"), "--hold", "0.3"], emit=lines.append)
    assert code == 2
    text = "\n".join(lines)
    assert "(--port)" in text and "parameter 'serial.port'" not in text, text


def test_the_nodes_options_are_the_advice_s_and_set_the_same_parameters() -> None:
    """`ros2 run omni_base board_check --rim f,f,f` ignored --rim."""
    assert cli.node_options(["--rim", "f,f,f", "--interactive", "--port", "/dev/ttyACM0"]) == {
        "board_check.rim": "f,f,f",
        "board_check.interactive": True,
        "serial.port": "/dev/ttyACM0",
    }
    assert cli.node_options(["--hold", "0.8", "--speed", "2", "--turn-test"]) == {
        "board_check.hold_s": 0.8,
        "board_check.speed_rad_s": 2.0,
        "board_check.turn_test": True,
    }
    assert cli.node_options([]) == {}  # nothing given: the parameters decide
    with pytest.raises(SystemExit):
        cli.node_options(["--rim"])


def test_ros2_run_board_check_takes_rim_and_port_options(tmp_path: Path) -> None:
    """The ROS node run as `ros2 run` runs it: options, not only -p board_check.rim:=..."""
    pytest.importorskip("rclpy")
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])
    )
    link = str(tmp_path / "board")
    with BoardEmulator(link_path=link) as emulator:
        emulator.start()
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "omni_base.nodes.board_check",
                "--port",
                link,
                "--hold",
                "0.8",
                "--rim",
                "f,f,f",
            ],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
            stdin=subprocess.DEVNULL,
        )
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    assert "wheel_signs: [1, 1, 1] (as configured)" in out, out


def test_rates_are_timed_by_the_board_clock_not_by_when_reports_arrived() -> None:
    """Reports held up on a loaded host reach it in a burst: their host times are squeezed
    together, the board's latch times are not, and the rate must come from the latter."""
    from omni_base.drivers.backend import EncoderSample
    from omni_base.drivers.wiring_check import _Link, _rate

    link = _Link(None, 32, clock=lambda: 0.0, sleep=lambda _dt: None, period_s=0.01)
    for k in range(50):  # 100 counts/s on the board; the host stalls, then reads 40 in 50 ms
        host_t = 0.01 * k if k < 10 else 0.5 + 0.00125 * (k - 10)
        link._take(EncoderSample(host_t, (k, 0, 0), 0, board_time_us=5_000_000 + 10_000 * k))
    assert _rate(link.samples, 0.0, 0) == pytest.approx(100.0, rel=1e-9)
