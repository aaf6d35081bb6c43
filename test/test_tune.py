"""tune against real boards: the firmware in simavr (its harness's first-order motors: 30 rad/s
at full duty, τ = 50 ms, no friction) and the Python emulator (a v1.0 board); the params merge.

Host and board run in lock-step on one fake clock: the procedure's ``sleep(dt)`` steps the board.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from omni_base.drivers import tune, tune_params, tune_steps
from omni_base.drivers.emulator_board import BoardEmulator
from omni_base.drivers.emulator_config import EmulatorConfig
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import EncoderConfig
from omni_base.velocity_loop import VelocityLoopGains

FAST = tune.TuneConfig(amplitudes=(0.2, 0.4), min_step_s=0.3, verify_s=0.8)
HARNESS_GAIN, HARNESS_TAU_S = 30.0, 0.05  # firmware/sim/sim_wheels.c's motor model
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
    from omni_base.drivers.firmware_files import SimavrUnavailableError
    from omni_base.drivers.simavr_harness import SimavrBoard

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


@pytest.mark.slow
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

    link = tune_steps.Link(None, 32, 1.0, clock=lambda: 0.0, sleep=lambda _dt: None, period_s=0.01)
    for k in range(50):  # 10 ms apart on the board; the host stalls, then reads 40 within 50 ms
        host_s = 0.01 * k + 0.002 if k < 10 else 0.5 + 0.00125 * (k - 10)
        link._take(EncoderSample(host_s, (k, 0, 0), 0, board_time_us=7_000_000 + 10_000 * k))
    t = link.times
    assert t[1:] - t[:-1] == pytest.approx([0.01] * 49, abs=1e-12)
    assert t[0] == pytest.approx(0.002, abs=1e-12)  # on the host clock, by the fastest report
    assert link.speed_over(0, 0.3) == pytest.approx(100.0, rel=1e-9)


# --- the speed limit, the weak wheel, a stalled partner ----------------------------------------
GEARED = (  # a 16 kg base on 50:1 gearboxes: its wheels top out at 12.46 rad/s at 12 V
    "mass_kg=16",
    "gear_ratio=50",
    "torque_constant_nm_per_a=0.019",
    "back_emf_v_s_per_rad=0.019",
    "armature_resistance_ohm=2.5",
)


def test_tune_refuses_naming_a_stalled_partner_wheel(tmp_path: Path) -> None:
    """On the floor wheel 1's step drives wheel 2 too: a stalled wheel 2 is named there (not
    passed over, not blamed on wheel 1), without waiting for wheel 2's own identification."""
    board = firmware_board(tmp_path)
    board.stall_wheel(1)
    try:
        report, _lines, gains_after = run(board, dataclasses.replace(FAST, wheels=(0,)))
    finally:
        board.close()
    assert not report.ok
    assert report.refused.startswith("wheel 2 did not turn in wheel 1's step (duty -0.200")
    assert "stalled" in report.refused
    assert gains_after is not None and gains_after.gains == (0.0333, 0.02, 0.5)  # restored


GEARED_GAINS = VelocityLoopGains(0.0794, 0.0483, 1.0945)


def synthetic_report(plants, gains: VelocityLoopGains = GEARED_GAINS) -> tune.TuneReport:
    """What run_tune leaves after identifying these plants (no board)."""
    from omni_base.wheel_limits import compare_wheels, place_on_wheels

    names = [f"wheel {i + 1}" for i in range(len(plants))]
    placement = place_on_wheels(plants, 12.0, 0.7, 5.0)
    return tune.TuneReport(
        connected=True,
        gains=gains,
        bandwidth_rad_s=placement.bandwidth_rad_s,
        wheels=[tune.WheelResult(i, plant=pl) for i, pl in enumerate(plants)],
        comparison=compare_wheels(plants, names),
    )


def test_finish_warns_about_each_limit_above_the_safe_one_and_saves_it_in_both_sections(
    tmp_path: Path,
) -> None:
    """The 16 kg 50:1 base (K 12.60, Coulomb 1.1 % duty: 12.46 rad/s at full duty) with the
    shipped params file (both limits 30 rad/s): two warnings, and 9.9 rad/s (80 %) saved into
    the driver: and controller: sections, the rest of the file kept."""
    from omni_base.wheel_plant import WheelPlant

    plant = WheelPlant(12.597, 0.095, 0.01096, 0.035)
    report = synthetic_report([plant] * 3)
    path = tmp_path / "my.yaml"
    shipped = (REPO / "config" / "omni_base.yaml").read_text(encoding="utf-8")
    path.write_text(shipped, encoding="utf-8")
    limits = tune.speed_limits_in_effect(str(path))
    assert limits == {
        f"{path} driver: max_wheel_speed_rad_s": 30.0,
        f"{path} controller: max_wheel_speed_rad_s": 30.0,
    }
    lines: list[str] = []
    assert tune.finish(report, lines.append, str(path), None, limits) == tune.EXIT_OK
    warnings = [line for line in lines if line.startswith("tune: warning: ")]
    assert len(warnings) == 2
    assert f"{path} driver: max_wheel_speed_rad_s = 30 rad/s is above" in warnings[0]
    assert "set it to 9.9" in warnings[0]
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert data["driver"]["ros__parameters"]["max_wheel_speed_rad_s"] == 9.9
    assert data["controller"]["ros__parameters"]["max_wheel_speed_rad_s"] == 9.9
    assert data["controller"]["ros__parameters"]["wheel_loop_bandwidth_rad_s"] == round(
        report.bandwidth_rad_s, 1
    )
    assert data["driver"]["ros__parameters"]["serial.velocity_loop.kff"] == 0.0794
    assert data["controller"]["ros__parameters"]["kp"] == [5.0, 5.0, 5.0]
    text = path.read_text(encoding="utf-8")
    assert "must equal controller's max_wheel_speed_rad_s" in text  # the comment kept
    assert any("max_wheel_speed_rad_s: 9.9" in line for line in lines)  # in the snippet
    # Saved once, nothing more to warn about.
    lines.clear()
    tune.finish(report, lines.append, str(path), None, tune.speed_limits_in_effect(str(path)))
    assert not [line for line in lines if "warning" in line]
    assert path.read_text(encoding="utf-8") == text


def test_save_keeps_a_lower_limit_the_file_has_in_both_sections(tmp_path: Path) -> None:
    from omni_base.wheel_plant import WheelPlant

    report = synthetic_report([WheelPlant(12.597, 0.095, 0.01096, 0.035)] * 3)
    path = tmp_path / "my.yaml"
    path.write_text("controller:\n  ros__parameters:\n    max_wheel_speed_rad_s: 8.0\n")
    lines: list[str] = []
    limits = tune.speed_limits_in_effect(str(path))
    assert limits[f"{path} driver: max_wheel_speed_rad_s (not set: the default)"] == 30.0
    assert tune.finish(report, lines.append, str(path), None, limits) == tune.EXIT_OK
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert data["driver"]["ros__parameters"]["max_wheel_speed_rad_s"] == 8.0
    assert data["controller"]["ros__parameters"]["max_wheel_speed_rad_s"] == 8.0
    assert any("the file's lower 8 kept" in line for line in lines)
    assert sum("warning" in line for line in lines) == 1  # the driver's default 30


def test_the_weak_wheel_and_a_cascade_it_cannot_meet_are_reported(tmp_path: Path) -> None:
    from omni_base.wheel_plant import WheelPlant

    good = WheelPlant(30.65, 0.53, 0.0437, 0.070)
    worn = WheelPlant(30.60, 0.53, 0.0875, 0.140)
    report = synthetic_report([good, good, worn])
    assert report.comparison.weak == 2 and report.safe_max_wheel_speed_rad_s == 22.3
    assert "wheel 3 is the weak one" in report.comparison.lines()[1]
    report.warnings.append("cannot meet the cascade rule: wheel 3's loop ...")
    lines: list[str] = []
    assert tune.finish(report, lines.append, None, None, {"x": 22.3}) == tune.EXIT_OK
    assert lines[0] == "tune: warning: cannot meet the cascade rule: wheel 3's loop ..."


def test_kp_for_the_cascade_rule_comes_from_the_option_the_save_file_or_the_default(
    tmp_path: Path,
) -> None:
    path = tmp_path / "my.yaml"
    path.write_text("controller:\n  ros__parameters:\n    kp: [3.0, 3.0, 4.0]\n")
    parse = tune.build_parser().parse_args
    assert tune.config_from_args(parse(["--port", "x", "--save", str(path)])).cascade_kp == 4.0
    assert (
        tune.config_from_args(parse(["--port", "x", "--save", str(path), "--kp", "6"])).cascade_kp
        == 6.0
    )
    assert tune.config_from_args(parse(["--port", "x"])).cascade_kp == 5.0
    (tmp_path / "bad.yaml").write_text("- a list\n")
    with pytest.raises(ValueError, match="a params file maps node names"):
        tune.config_from_args(parse(["--port", "x", "--save", str(tmp_path / "bad.yaml")]))


def test_the_defaults_tune_judges_are_the_parameters_defaults() -> None:
    from omni_base.drivers import tune_params
    from omni_base.nodes.plumbing.driver_parameters import DRIVER_PARAMS
    from omni_base.nodes.plumbing.parameter_spec import CONTROLLER_PARAMS, defaults

    speed = tune_params.DEFAULT_MAX_WHEEL_SPEED_RAD_S
    assert defaults(DRIVER_PARAMS)["max_wheel_speed_rad_s"] == speed
    assert defaults(CONTROLLER_PARAMS)["max_wheel_speed_rad_s"] == speed
    assert defaults(CONTROLLER_PARAMS)["kp"] == (tune_params.DEFAULT_CONTROLLER_KP,) * 3


@pytest.mark.slow
def test_tune_on_a_16_kg_50_to_1_base_saves_a_limit_its_wheels_reach_and_meets_the_goal(
    tmp_path: Path,
) -> None:
    """The twin (lock-step) of a base whose wheels top out at 12.46 rad/s: tune finds that
    within 2 %, warns that the shipped limits (30 rad/s) are above it and saves 80 % of it;
    with the saved params the goal (1.0 m, 0.5 m, 90°) is inside 2 mm / 0.2° within 5 s and
    stays (with 30 rad/s it never got there in 15 s). Wheel 1 alone is identified, to keep the
    test short (the three wheels are alike); bench/bench_tune.py runs all three, the 15 s goal,
    its peak-to-peak and exp-6.3."""
    from omni_base.sim.plant_params import load_plant_config
    from omni_base.tools.twin_runs import GOAL, goal_figures, pose_loop

    config = load_plant_config(options=GEARED)
    top_true = config.steady_wheel_speed_rad_s(config.supply_voltage_v)
    board = firmware_board(tmp_path, plant="dynamic", plant_config=config)
    try:
        report, _lines, _gains = run(board, dataclasses.replace(FAST, wheels=(0,)))
    finally:
        board.close()
    assert report.ok, report.refused
    assert report.wheels[0].plant.top_speed_rad_s() == pytest.approx(top_true, rel=0.02)
    path = tmp_path / "my.yaml"
    path.write_text((REPO / "config" / "omni_base.yaml").read_text(encoding="utf-8"))
    lines: list[str] = []
    limits = tune.speed_limits_in_effect(str(path))
    assert tune.finish(report, lines.append, str(path), None, limits) == tune.EXIT_OK
    assert sum("max_wheel_speed_rad_s = 30 rad/s is above" in line for line in lines) == 2
    params = yaml.safe_load(path.read_text(encoding="utf-8"))
    driver = params["driver"]["ros__parameters"]
    limit = driver["max_wheel_speed_rad_s"]
    assert params["controller"]["ros__parameters"]["max_wheel_speed_rad_s"] == limit
    assert 0.78 * top_true <= limit <= 0.8 * top_true
    gains = VelocityLoopGains(*(driver[k] for k in tune_params.GAIN_KEYS))
    figures = goal_figures(pose_loop(config, gains, 6.0, goal=GOAL, max_wheel_speed_rad_s=limit))
    assert figures.time_inside_s <= 5.0, figures.line()


def test_the_node_judges_the_driver_s_parameter_where_the_save_file_differs(tmp_path: Path) -> None:
    path = tmp_path / "my.yaml"
    path.write_text("driver:\n  ros__parameters:\n    max_wheel_speed_rad_s: 12.0\n")
    same = tune.speed_limits_in_effect(str(path), 12.0)
    assert list(same) == [
        f"{path} driver: max_wheel_speed_rad_s",
        f"{path} controller: max_wheel_speed_rad_s (not set: the default)",
    ]
    other = tune.speed_limits_in_effect(str(path), 30.0)
    assert other["the driver's parameter max_wheel_speed_rad_s"] == 30.0
    assert tune.speed_limits_in_effect(None, 20.0) == {
        "the driver's parameter max_wheel_speed_rad_s": 20.0
    }
    assert tune.speed_limits_in_effect(None) == {
        "max_wheel_speed_rad_s (the driver's and controller's default)": 30.0
    }


WORN = ("coulomb_friction_nm=0.05,0.05,0.1", "static_friction_nm=0.08,0.08,0.16")


@pytest.mark.slow
def test_tune_names_a_worn_wheel_on_the_twin_and_its_saved_params_meet_the_goal(
    tmp_path: Path,
) -> None:
    """The reference base with wheel 3's Coulomb and static friction doubled (per-wheel plant
    values): tune names wheel 3 the weak one (its friction, its top speed: 27.97 rad/s against
    29.31), the limit saved is 80 % of wheel 3's top speed and the bandwidth saved its loop's;
    with the saved params the goal is inside 2 mm / 0.2° within 5 s. Wheels 1 and 3 only, to
    keep it short (wheel 2's step drives wheel 3 too); bench/bench_tune.py runs all three."""
    from omni_base.sim.plant_params import load_plant_config
    from omni_base.tools.twin_runs import GOAL, goal_figures, pose_loop
    from omni_base.wheel_plant import closed_loop_bandwidth

    config = load_plant_config(options=WORN)
    tops = [config.for_wheel(i).steady_wheel_speed_rad_s(12.0) for i in range(3)]
    assert tops[2] == pytest.approx(27.97, abs=0.01) and tops[0] == pytest.approx(29.31, abs=0.01)
    board = firmware_board(tmp_path, plant="dynamic", plant_config=config)
    try:
        report, lines, _gains = run(board, dataclasses.replace(FAST, wheels=(0, 2)))
    finally:
        board.close()
    assert report.ok, report.refused
    worn = report.wheels[1]
    assert worn.wheel == 2 and report.comparison.weak == 1 and report.comparison.slowest == 1
    assert worn.plant.top_speed_rad_s() == pytest.approx(tops[2], rel=0.03)
    assert any(line.startswith("wheel 3 is the weak one: ") for line in lines)
    assert any("Coulomb friction" in d for d in report.comparison.differences)
    assert report.bandwidth_rad_s == pytest.approx(
        closed_loop_bandwidth(worn.plant, report.gains), rel=1e-9
    )
    path = tmp_path / "my.yaml"
    assert tune.finish(report, lines.append, str(path), None, {}) == tune.EXIT_OK
    params = yaml.safe_load(path.read_text(encoding="utf-8"))
    driver = params["driver"]["ros__parameters"]
    limit = driver["max_wheel_speed_rad_s"]
    assert limit == report.safe_max_wheel_speed_rad_s
    assert 0.78 * tops[2] <= limit <= 0.8 * worn.plant.top_speed_rad_s()
    controller = params["controller"]["ros__parameters"]
    assert controller["max_wheel_speed_rad_s"] == limit
    assert controller["wheel_loop_bandwidth_rad_s"] == round(report.bandwidth_rad_s, 1)
    gains = VelocityLoopGains(*(driver[k] for k in tune_params.GAIN_KEYS))
    figures = goal_figures(pose_loop(config, gains, 6.0, goal=GOAL, max_wheel_speed_rad_s=limit))
    assert figures.time_inside_s <= 5.0, figures.line()


def test_tune_on_the_twin_refuses_naming_a_stalled_wheel(tmp_path: Path) -> None:
    """A stalled wheel 2 on the twin (held at rest: a jammed gearbox) blocks the translation of
    wheel 1's step on the floor; tune names wheel 2 and puts the board's gains back."""
    from omni_base.sim.dynamics import DynamicPlantConfig

    board = firmware_board(tmp_path, plant="dynamic", plant_config=DynamicPlantConfig())
    board.stall_wheel(1)
    try:
        report, _lines, gains_after = run(board, dataclasses.replace(FAST, wheels=(0,)))
    finally:
        board.close()
    assert not report.ok
    assert report.refused.startswith("wheel 2 did not turn in wheel 1's step (duty -0.200")
    assert gains_after is not None and gains_after.gains == (0.0333, 0.02, 0.5)


@pytest.mark.slow
def test_the_top_speed_is_at_the_supply_the_board_measures(tmp_path: Path) -> None:
    """The twin on a battery at 60 % (11.4 V): the firmware scales its duty to 12 V, so the
    fitted K is the one at 12 V and the PWM is full at a loop duty of 11.4/12; tune's top speed
    is the model's at the measured supply within 1.5 % (K·(1 − u_c) alone would be 6 % high)."""
    from omni_base.sim.battery import BatteryConfig
    from omni_base.sim.dynamics import DynamicPlantConfig

    config = DynamicPlantConfig()
    battery = BatteryConfig(initial_charge=0.6)
    board = firmware_board(tmp_path, plant="dynamic", plant_config=config, battery=battery)
    try:
        report, lines, _gains = run(board, dataclasses.replace(FAST, wheels=(0,)))
    finally:
        board.close()
    assert report.ok, report.refused
    assert report.supply_v == pytest.approx(11.4, abs=0.1)
    top = report.comparison.top_speeds_rad_s[0]
    assert report.comparison.max_duty == pytest.approx(report.supply_v / 12.0, abs=1e-9)
    assert top == pytest.approx(config.steady_wheel_speed_rad_s(report.supply_v), rel=0.015)
    assert any(
        line.startswith("supply 11.") and "full PWM at a loop duty of 0.95" in line
        for line in lines
    )
