"""tune against real boards: the firmware in simavr (its harness's first-order motors: 30 rad/s
at full duty, τ = 50 ms, no friction) and the Python emulator (a v1.0 board); the params merge.

Host and board run in lock-step on one fake clock: the procedure's ``sleep(dt)`` steps the board.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from omni_base.drivers import tune
from omni_base.drivers.emulator import BoardEmulator, EmulatorConfig
from omni_base.drivers.serial_backend import SerialBackend, SerialConfig
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import EncoderConfig
from omni_base.velocity_loop import VelocityLoopGains

FAST = tune.TuneConfig(amplitudes=(0.2, 0.4), min_step_s=0.3, verify_s=0.8)
HARNESS_GAIN, HARNESS_TAU_S = 30.0, 0.05  # firmware/sim/omni_base_sim.c's motor model
REPO = Path(__file__).resolve().parents[1]


class LockStep:
    """A board and a clock its ``sleep`` advances."""

    def __init__(self, board) -> None:
        self.board = board
        self.t_s = 0.0

    def clock(self) -> float:
        return self.t_s

    def sleep(self, dt_s: float) -> None:
        self.t_s += dt_s
        self.board.step(self.t_s)


def firmware_board(tmp_path: Path, **kwargs):
    from omni_base.drivers.simavr_board import SimavrBoard, SimavrUnavailableError

    try:
        return SimavrBoard(str(tmp_path / "fw-board"), **kwargs)
    except SimavrUnavailableError as exc:
        pytest.skip(f"firmware board unavailable: {exc}")


def run(board, config: tune.TuneConfig = FAST, check_kp: float | None = None):
    lock = LockStep(board)
    backend = SerialBackend(SerialConfig(port=board.port_path))
    lines: list[str] = []
    try:
        report = tune.run_tune(
            backend,
            BaseGeometry(),
            EncoderConfig(),
            lock.clock,
            lock.sleep,
            config,
            lines.append,
            check_kp,
        )
        gains_after = backend.board_gains
    finally:
        backend.close()
    return report, lines, gains_after


def test_tune_identifies_the_firmware_boards_motors_and_applies_the_gains(tmp_path: Path) -> None:
    board = firmware_board(tmp_path)
    try:
        report, lines, gains_after = run(board)
    finally:
        board.close()
    assert report.ok, report.refused
    for wheel in report.wheels:
        assert wheel.plant is not None and wheel.verify is not None
        assert wheel.plant.gain_rad_s_per_duty == pytest.approx(HARNESS_GAIN, rel=0.03)
        assert wheel.plant.time_constant_s == pytest.approx(HARNESS_TAU_S, rel=0.1)
        assert wheel.plant.coulomb_duty < 0.01  # the harness's motors have no friction
        assert wheel.verify.rise_time_s < 0.15 and wheel.verify.settling_time_s < 0.6
    gains = report.gains
    assert gains is not None
    assert gains_after is not None and gains_after.gains == pytest.approx(
        (gains.kff, gains.kp, gains.ki), abs=1e-9
    )  # left applied, confirmed by the board's GAINS
    assert gains.kff == pytest.approx(1 / HARNESS_GAIN, abs=2e-4)
    assert any(line.startswith("wheel 3: closed loop") for line in lines)
    snippet = yaml.safe_load(tune.params_snippet(gains, report.bandwidth_rad_s))
    assert snippet["driver"]["ros__parameters"]["serial.velocity_loop.ki"] == round(gains.ki, 4)


def test_tune_refuses_a_stalled_wheel_and_restores_the_gains(tmp_path: Path) -> None:
    board = firmware_board(tmp_path)
    board.stall_wheel(0)
    try:
        report, _lines, gains_after = run(board)
    finally:
        board.close()
    assert not report.ok
    assert "wheel 1 did not turn" in report.refused
    assert gains_after is not None and gains_after.gains == (0.0333, 0.02, 0.5)


def test_tune_refuses_an_encoder_counting_against_its_motor(tmp_path: Path) -> None:
    board = firmware_board(tmp_path, swapped_encoders=(0,))
    try:
        report, _lines, _gains = run(board)
    finally:
        board.close()
    assert "wheel 1's encoder counts against its drive" in report.refused


def test_check_measures_the_loop_in_effect_and_judges_kp(tmp_path: Path) -> None:
    board = firmware_board(tmp_path)
    try:
        report, lines, gains_after = run(board, check_kp=100.0)
    finally:
        board.close()
    assert report.connected and report.gains == VelocityLoopGains(0.0333, 0.02, 0.5)
    assert "K_p 100 above" in report.refused
    assert any("is NOT safe" in line for line in lines)
    assert gains_after is not None and gains_after.gains == (0.0333, 0.02, 0.5)  # unchanged


def test_a_v1_0_board_is_refused_with_the_reason(tmp_path: Path) -> None:
    board = BoardEmulator(EmulatorConfig(minor_version=0), link_path=str(tmp_path / "board"))
    try:
        report, _lines, _gains = run(board)
    finally:
        board.close()
    assert report.connected and "v1.0" in report.refused and report.gains is None


def test_save_merges_into_the_driver_and_controller_sections_keeping_the_rest(
    tmp_path: Path,
) -> None:
    shipped = (REPO / "config" / "omni_base.yaml").read_text(encoding="utf-8")
    path = tmp_path / "my.yaml"
    path.write_text(shipped, encoding="utf-8")
    gains = VelocityLoopGains(0.0318, 0.2575, 2.4871)
    tune.save_params(path, gains, 24.6)
    text = path.read_text(encoding="utf-8")
    data = yaml.safe_load(text)
    driver = data["driver"]["ros__parameters"]
    assert driver["serial.velocity_loop.kff"] == 0.0318
    assert driver["serial.velocity_loop.kp"] == 0.2575
    assert driver["serial.velocity_loop.ki"] == 2.4871
    assert data["controller"]["ros__parameters"]["wheel_loop_bandwidth_rad_s"] == 24.6
    assert data["controller"]["ros__parameters"]["kp"] == [5.0, 5.0, 5.0]  # the rest kept
    original = yaml.safe_load(shipped)
    assert data["sim_driver"] == original["sim_driver"] and data["/**"] == original["/**"]
    assert "# board wheel loop" in text  # comments of replaced lines kept
    tune.save_params(path, gains, 24.6)  # saving twice changes nothing
    assert path.read_text(encoding="utf-8") == text

    fresh = tmp_path / "new.yaml"  # a file that does not exist yet
    tune.save_params(fresh, gains, 24.6)
    assert yaml.safe_load(fresh.read_text())["driver"]["ros__parameters"][
        "serial.velocity_loop.set_gains"
    ]


def test_save_refuses_a_layout_it_cannot_merge(tmp_path: Path) -> None:
    path = tmp_path / "nested.yaml"
    path.write_text(
        "driver:\n  ros__parameters:\n    serial:\n      velocity_loop:\n        kff: 0.1\n"
    )
    with pytest.raises(ValueError, match="add the printed snippet by hand"):
        tune.save_params(path, VelocityLoopGains(0.03, 0.2, 2.0), 20.0)


def test_cli_and_node_refuse_a_v1_0_board_in_real_time(tmp_path: Path) -> None:
    """The two entry points (no ROS: drivers/tune.py main; ROS: the node's run_from_values with
    the driver's parameters) against a board running in real time."""
    from omni_base.nodes import tune as node_tune
    from omni_base.nodes.plumbing.driver_parameters import DRIVER_NODE_PARAMS
    from omni_base.nodes.plumbing.parameter_spec import defaults

    board = BoardEmulator(EmulatorConfig(minor_version=0), link_path=str(tmp_path / "board"))
    board.start()
    try:
        lines: list[str] = []
        assert tune.main(["--port", board.port_path], emit=lines.append) == tune.EXIT_NO_BOARD
        assert any("v1.0" in line and "cannot take gains" in line for line in lines)
        values = {**defaults(DRIVER_NODE_PARAMS), "serial.port": board.port_path}
        options = node_tune.build_parser().parse_args(["--save", str(tmp_path / "x.yaml")])
        lines.clear()
        assert node_tune.run_from_values(values, options, lines.append) == tune.EXIT_NO_BOARD
        assert any("v1.0" in line for line in lines)
        assert not (tmp_path / "x.yaml").exists()  # nothing saved
    finally:
        board.close()


def test_tune_on_the_coupled_twin_finds_the_models_gain_and_time_constant(tmp_path: Path) -> None:
    """The firmware driving the dynamic model (10 kg base, on the floor): wheel 1's fitted K
    and τ within 10 % of the model's (K = N·k_t·V/R_a over the wheel's damping, τ = the
    translation's wheel-space inertia over it), friction within 1 % duty."""
    import numpy as np

    from omni_base.sim.dynamics import DynamicPlantConfig, DynamicsCore

    config = DynamicPlantConfig()
    board = firmware_board(tmp_path, plant="dynamic", plant_config=config)
    core = DynamicsCore(BaseGeometry(), config, np.zeros((1, 3)), lambda t, m: np.zeros_like(t))
    g_inv = np.linalg.pinv(core.G[0])
    inertia = float(np.linalg.eigvalsh(g_inv.T @ core.M[0] @ g_inv).max())
    damping = config.back_emf_damping_nm_s_per_rad + config.viscous_friction_nm_s_per_rad
    try:
        report, _lines, _gains = run(
            board, tune.TuneConfig(amplitudes=(0.2, 0.4), wheels=(0,), verify_s=1.0)
        )
    finally:
        board.close()
    assert report.ok, report.refused
    plant = report.wheels[0].plant
    assert plant.gain_rad_s_per_duty == pytest.approx(config.stall_torque_nm / damping, rel=0.1)
    assert plant.time_constant_s == pytest.approx(inertia / damping, rel=0.1)
    coulomb = config.coulomb_friction_nm / config.stall_torque_nm
    assert plant.coulomb_duty == pytest.approx(coulomb, abs=0.01)
    assert report.wheels[0].verify.overshoot < 0.15


def test_a_late_burst_of_reports_does_not_squeeze_the_time_axis() -> None:
    """Reports a loaded host reads late arrive in a burst: mapped one by one onto the host clock
    they would crowd together (a shorter τ); latch times on the board's clock keep their spacing."""
    from omni_base.drivers.backend import EncoderSample

    link = tune._Link(None, 32, 1.0, clock=lambda: 0.0, sleep=lambda _dt: None, period_s=0.01)
    for k in range(50):  # 10 ms apart on the board; the host stalls, then reads 40 within 50 ms
        host_s = 0.01 * k + 0.002 if k < 10 else 0.5 + 0.00125 * (k - 10)
        link._take(EncoderSample(host_s, (k, 0, 0), 0, board_time_us=7_000_000 + 10_000 * k))
    t = link.times
    assert t[1:] - t[:-1] == pytest.approx([0.01] * 49, abs=1e-12)
    assert t[0] == pytest.approx(0.002, abs=1e-12)  # on the host clock, by the fastest report
    assert link.speed_over(0, 0.3) == pytest.approx(100.0, rel=1e-9)
