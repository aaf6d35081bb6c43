"""The coupled twin (issue 15): the firmware ELF in simavr driving ``omni_base.sim.dynamics``.

- the model's "voltage in" entry point is the very physics of ``DynamicPlant`` (same numbers);
- the model's end of the harness channel replays a step cut short by a duty change exactly;
- the harness turns a model's angles into exactly those edges and the pins into its inputs (on
  its own AVR test program, so the channel is checked without the firmware);
- the twin and ``--plant dynamic`` (the board loop in Python) on one scenario agree within the
  stated tolerances, for the default robot and for a heavier one given by parameters only;
- the real-time twin from the command line serves a serial host and stops on SIGTERM;
- plant parameters from YAML and options, with clear errors.

The simavr tests skip (with the reason) where simavr or avr-gcc is missing.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import struct
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from test_simavr_harness import LockStep

from omni_base.drivers import protocol as p
from omni_base.drivers.firmware_files import (
    REPO_ROOT,
    SimavrUnavailableError,
    locate_firmware,
    locate_firmware_variant,
    locate_harness,
)
from omni_base.drivers.simavr_harness import SimavrBoard
from omni_base.drivers.twin_plant import TwinPlant
from omni_base.kinematics import BaseGeometry
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig
from omni_base.sim.plant_params import (
    PLANT_PARAMETER_KEYS,
    PlantParameterError,
    load_plant_config,
    parse_plant_param,
    read_plant_parameters,
)
from omni_base.sim.terminal_driven import TerminalDrivenBase
from omni_base.tools import twin_compare

GEOMETRY = BaseGeometry()
TEST_PROGRAM = REPO_ROOT / "firmware" / "sim" / "build" / "test_board.elf"
EDGES_PER_RAD = 1200 / (2 * math.pi)
HEAVY = ("mass_kg=20", "viscous_friction_nm_s_per_rad=0.002", "coulomb_friction_nm=0.1")
HEAVY += ("static_friction_nm=0.16",)
WORN = ("coulomb_friction_nm=0.05,0.05,0.1", "static_friction_nm=0.08,0.08,0.16")
TWIN_COMMAND = (sys.executable, "-m", "omni_base.drivers.simavr_board", "--plant", "dynamic")

# Twin vs reference, over twin_compare.DEFAULT_SCENARIO (1.9 s: start, turn, reversal through
# zero, saturation at 30 rad/s, stop). What separates them is the board, not the model:
# - the firmware writes its duties 0.3-0.8 ms after the tick (its float work; the reference at
#   the tick) and the model sees them within one 100 us sample: at the ~70 rad/s² the wheels
#   reach, a lag of <= 0.9 ms per tick is <= 0.06 rad/s while accelerating;
# - one count more or less in a 16 ms speed window is 0.33 rad/s of measured speed, i.e.
#   kp·0.33 = 0.0065 duty for one tick (a few mrad/s of real speed), and float32 and the
#   OCR's 1/400 duty steps are smaller still.
# Seen here: 0.048 rad/s, 18 mrad (3.4 counts), 0.9 mm, 2.1 mrad of heading (both robots alike);
# the bounds are two to three times that, still far below what a wrong coupling gives (a tick
# of delay alone: 0.3 rad/s; a sign or gear error: whole rad/s).
SPEED_TOL_RAD_S = 0.15
ANGLE_TOL_RAD = 0.04  # 7.6 counts
POSITION_TOL_M = 0.002
HEADING_TOL_RAD = 0.006


def _simavr_or_skip() -> None:
    try:
        locate_harness()
        locate_firmware()
    except SimavrUnavailableError as exc:
        pytest.skip(str(exc))


# --- the model's entry point and its end of the channel -------------------------------------------
def test_terminal_driven_base_is_the_dynamic_plant_s_own_physics() -> None:
    """Duties held on ``DynamicPlant`` (its board loop overridden) and on the terminal-driven
    base give the same trajectory: one model, two entry points (equal to rounding: the two
    split their substeps at float times computed differently)."""
    duties = [(0.6, -0.2, 0.4), (1.0, 1.0, -1.0), (0.0, 0.05, 0.0), (-0.7, 0.3, 0.3)]
    plant = DynamicPlant(GEOMETRY)
    base = TerminalDrivenBase(GEOMETRY)
    for duty in duties:
        plant.set_duty_override(duty)
        for _ in range(50):  # 0.2 s each, 4 ms a step as a board would
            plant.step((1.0, 1.0, 1.0), 0.004)
            base.drive(duty, True, 0.004)
    assert base.wheel_angles_rad == pytest.approx(plant.wheel_angles_rad, rel=1e-10, abs=1e-12)
    assert base.wheel_speeds_rad_s == pytest.approx(plant.wheel_speeds_rad_s, rel=1e-10, abs=1e-12)
    assert tuple(base.pose) == pytest.approx(tuple(plant.pose), rel=1e-10, abs=1e-12)
    assert max(map(abs, base.wheel_speeds_rad_s)) > 1.0  # it did move


def test_a_disabled_driver_leaves_the_base_coasting() -> None:
    base = TerminalDrivenBase(GEOMETRY)
    assert not base.enabled  # a board at power-up holds its drivers off
    base.drive((1.0, 1.0, 1.0), False, 0.5)
    assert base.wheel_speeds_rad_s == (0.0, 0.0, 0.0)  # no current: no torque
    base.drive((0.8, -0.8, 0.0), True, 0.5)
    moving = base.wheel_speeds_rad_s
    coasting, braking = TerminalDrivenBase(GEOMETRY), TerminalDrivenBase(GEOMETRY)
    for b in (coasting, braking):
        b.restore(base.save())
    coasting.drive((0.0, 0.0, 0.0), False, 0.1)  # open terminals: friction only
    braking.drive((0.0, 0.0, 0.0), True, 0.1)  # 0 V across: back-EMF braking as well
    assert abs(braking.wheel_speeds_rad_s[0]) < abs(coasting.wheel_speeds_rad_s[0])
    assert abs(coasting.wheel_speeds_rad_s[0]) < abs(moving[0])


def test_at_rest_and_undriven_the_shortcut_is_what_the_physics_gives() -> None:
    quick, full = TerminalDrivenBase(GEOMETRY), TerminalDrivenBase(GEOMETRY)
    for duty, enabled in (((0.0, 0.0, 0.0), True), ((0.9, -0.5, 0.2), False)):
        quick.drive(duty, enabled, 0.5)  # takes the shortcut
        full.drive(duty, enabled, 0.0)
        full.core.advance_physics(0.5)  # the substeps themselves
        for a, b in zip(quick.save()[:7], full.save()[:7]):  # pose ... duty
            assert np.array_equal(a, b)
        assert quick.t_s == pytest.approx(full.t_s, rel=1e-12)
    assert quick.wheel_angles_rad == (0.0, 0.0, 0.0) and quick.core.stuck.all()


@given(
    cut_us=st.integers(1, 9).map(lambda k: 100 * k),
    first=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    second=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
)
def test_a_step_cut_short_replays_exactly_the_part_before_the_cut(cut_us, first, second) -> None:
    """A request inside the current step (the firmware changed its duties there) gives what a
    model driven with the old duties up to the cut and the new ones after it gives."""
    twin = TwinPlant(TerminalDrivenBase(GEOMETRY))

    def line(t_us: float, duty: tuple[float, ...]) -> str:
        return "plant {:.3f} 1000.000 {!r} {!r} {!r} 1".format(t_us, *duty)

    twin.answer(line(0.0, first))
    answer = twin.answer(line(float(cut_us), second)).split()
    assert answer[0] == "angles" and twin.cuts == 1
    straight = TerminalDrivenBase(GEOMETRY)
    straight.drive(first, True, cut_us * 1e-6)
    at_cut = straight.wheel_angles_rad
    straight.drive(second, True, 1e-3)
    # (to rounding: the time comes through the line as decimal microseconds)
    assert [float(v) for v in answer[1:4]] == pytest.approx(at_cut, rel=1e-12, abs=1e-15)
    end = straight.wheel_angles_rad
    assert [float(v) for v in answer[4:7]] == pytest.approx(end, rel=1e-12, abs=1e-15)


def test_the_plant_channel_refuses_what_it_cannot_answer() -> None:
    twin = TwinPlant(TerminalDrivenBase(GEOMETRY))
    with pytest.raises(ValueError, match="not a plant request"):
        twin.answer("state t_us=0")
    twin.answer("plant 5000.000 1000.000 0 0 0 1")
    with pytest.raises(ValueError, match="before the current step"):
        twin.answer("plant 1000.000 1000.000 0 0 0 1")


def test_the_twin_s_time_is_exact_however_long_it_runs() -> None:
    """A 10-minute soak once stopped at 519.3 s: the model's time, summed in floats, had drifted
    1 ns past a request. Now both ends count whole nanoseconds. Here the model's clock starts
    at 5.8 days (where a float's resolution is 1e-10 s: the float bookkeeping failed this very
    sequence at its 42nd tick) and the firmware's pattern is replayed: a 4 ms step per control
    tick, cut 0.3-0.8 ms into it by the tick's new duties (on the 100 us grid), the driver
    switched off and on now and then. Every request meets the model's time exactly."""
    offset_ns = 500_000 * 10**9
    base = TerminalDrivenBase(GEOMETRY)
    base.core.t_ns = offset_ns
    twin = TwinPlant(base)
    rng = np.random.default_rng(7)
    duty = (0.5, -0.3, 0.2)
    t_us = offset_ns // 1000
    fastest = 0.0
    for tick in range(300):
        enabled = tick % 50 < 45
        twin.answer("plant {}.0000 4000.0000 {!r} {!r} {!r} {:d}".format(t_us, *duty, enabled))
        assert base.t_ns == (t_us + 4000) * 1000 and twin.step_start_ns == t_us * 1000
        cut_us = t_us + 100 * int(rng.integers(3, 9))
        duty = tuple(float(v) for v in rng.uniform(-1.0, 1.0, 3))
        twin.answer("plant {}.0000 4000.0000 {!r} {!r} {!r} {:d}".format(cut_us, *duty, enabled))
        assert base.t_ns == (cut_us + 4000) * 1000 and twin.step_start_ns == cut_us * 1000
        t_us = cut_us + 4000  # the next step starts where this one ends
        fastest = max(fastest, *map(abs, base.wheel_speeds_rad_s))
    assert twin.cuts == 300 and fastest > 1.0  # the wheels turned
    with pytest.raises(ValueError, match="not a whole number of nanoseconds"):
        twin.answer(f"plant {t_us}.0625 4000.0000 0 0 0 1")


def test_the_dynamic_plant_s_clock_sums_its_steps_exactly() -> None:
    plant = DynamicPlant(GEOMETRY)
    for _ in range(3000):
        plant.step((1.0, -1.0, 0.0), 0.001)  # 0.001 is no binary fraction: a float sum drifts
    assert plant.t_ns == 3 * 10**9 and plant.t_s == 3.0


# --- the harness's external-plant channel, on its own test program ------------------------------
class ScriptedPlant(LockStep):
    """The harness in --lockstep --external-plant on test_board.elf; the 'model' turns each
    wheel at a fixed speed whatever the duty, so the edges it must produce are known."""

    SPEEDS = (10.0, -5.0, 2.5)

    def __init__(self, tmp_path: Path) -> None:
        self.requests: list[list[str]] = []
        super().__init__(tmp_path, "--external-plant", "--plant-step-us", "500")

    def angle(self, i: int, t_us: float) -> float:
        return self.SPEEDS[i] * t_us * 1e-6

    def command(self, line: str) -> str:
        """A lock-step command, answering every plant request the harness makes meanwhile."""
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        while (answer := self.proc.stdout.readline().strip()).startswith("plant "):
            t_us, h_us = (float(v) for v in answer.split()[1:3])
            self.requests.append(answer.split()[1:])
            start = [self.angle(i, t_us) for i in range(3)]
            end = [self.angle(i, t_us + h_us) for i in range(3)]
            self.proc.stdin.write("angles " + " ".join(map(repr, start + end)) + "\n")
            self.proc.stdin.flush()
        assert not answer.startswith("error"), answer
        return answer


def test_the_harness_turns_model_angles_into_edges_and_pins_into_model_inputs(
    tmp_path: Path,
) -> None:
    try:
        sim = ScriptedPlant(tmp_path)
    except SimavrUnavailableError as exc:
        pytest.skip(str(exc))
    try:
        sim.run(0.01)
        sim.send(b"P" + struct.pack("3b", 50, 100, -30))
        sim.run(0.3)
        # the duties as the model sees them: OCR/ICR with the DIR sign, the driver enabled
        duty = [float(v) for v in sim.requests[-1][2:5]]
        assert duty == pytest.approx([0.5, 1.0, -0.3], abs=0.01)
        assert sim.requests[-1][5] == "1"
        # the change of duty was asked for inside a 500 us step, not at its end
        times = [float(r[0]) for r in sim.requests]
        assert any(b - a < 500.0 - 1e-6 for a, b in itertools.pairwise(times))
        counts, errors = sim.counts()
        state = sim.command("state")
        t_s = float(state.split()[1].split("=")[1]) * 1e-6
        # every edge of the model's line, and no other: floor(angle / edge) at the time the
        # program latched its counters, which is 1.5 to 3 ms before the state line's time
        for i, count in enumerate(counts):
            speed = sim.SPEEDS[i]
            late = math.floor(speed * (t_s - 0.0015) * EDGES_PER_RAD)
            early = math.floor(speed * (t_s - 0.003) * EDGES_PER_RAD)
            assert min(early, late) <= count <= max(early, late), (i, count, early, late)
        assert errors == 0
        assert "plant_requests=" in state
        with pytest.raises(AssertionError, match="stall"):
            sim.command("stall 1 1")
    finally:
        sim.close()


def test_the_harness_refuses_a_plant_step_that_is_not_whole_samples() -> None:
    try:
        harness = locate_harness()
    except SimavrUnavailableError as exc:
        pytest.skip(str(exc))
    result = subprocess.run(
        [str(harness), "--external-plant", "--plant-step-us", "150", str(TEST_PROGRAM)],
        capture_output=True,
        text=True,
        timeout=10,
    )
    assert result.returncode == 2 and "multiple of 100" in result.stderr


# --- twin vs --plant dynamic --------------------------------------------------------------------
def _assert_close(result: twin_compare.Comparison) -> None:
    assert result.max_speed_error_rad_s <= SPEED_TOL_RAD_S
    assert result.max_angle_error_rad <= ANGLE_TOL_RAD
    assert result.max_position_error_m <= POSITION_TOL_M
    assert result.max_heading_error_rad <= HEADING_TOL_RAD
    # and the scenario exercised something: decimetres of travel, over 10 rad/s
    assert result.travel_m > 0.3
    assert np.abs(result.reference.wheel_speeds_rad_s).max() > 10.0


def test_the_lock_step_twin_equals_the_dynamic_plant_within_the_board_s_quantisation() -> None:
    _simavr_or_skip()
    _assert_close(twin_compare.compare())


def test_the_same_for_a_heavier_robot_given_by_parameters_only() -> None:
    _simavr_or_skip()
    heavy = load_plant_config(options=HEAVY)
    assert heavy.mass_kg == 20.0 and heavy.static_friction_nm == 0.16
    result = twin_compare.compare(config=heavy)
    _assert_close(result)
    # and it is another robot: the default one ends elsewhere on the same scenario
    schedule = twin_compare.ScheduleCommander(twin_compare.DEFAULT_SCENARIO)
    light = twin_compare.run_reference(schedule, DynamicPlantConfig())
    assert np.abs(light.pose - result.reference.pose).max() > 0.05


def test_the_same_for_a_base_with_a_worn_wheel_given_per_wheel() -> None:
    """Wheel 3 with twice the Coulomb and static friction (options only, a list of three):
    the twin follows the reference within the same bounds, and it is another robot."""
    _simavr_or_skip()
    worn = load_plant_config(options=WORN)
    assert worn.coulomb_friction_nm == (0.05, 0.05, 0.1)
    result = twin_compare.compare(config=worn)
    _assert_close(result)
    schedule = twin_compare.ScheduleCommander(twin_compare.DEFAULT_SCENARIO)
    even = twin_compare.run_reference(schedule, DynamicPlantConfig())
    assert np.abs(even.pose - result.reference.pose).max() > 0.01  # seen: 16 mm, 70 mrad


def test_closed_loop_towards_a_goal_the_twin_equals_the_dynamic_plant() -> None:
    """The paper's controller on each side's own wheel odometry (their own counts), towards a
    goal: the same within the board's quantisation. The pose loop feeds a position difference
    back into the targets (kp = 5/s) and the base swings about the goal through the wheels'
    stiction, so its bounds are wider: seen 0.133 rad/s, 9.6 mrad, 0.4 mm, 1.0 mrad (and up to
    0.153 rad/s, 31 mrad at other start-up phases, the test below)."""
    _simavr_or_skip()
    result = twin_compare.compare_goal()
    assert result.max_speed_error_rad_s <= 0.5
    assert result.max_angle_error_rad <= 0.1
    assert result.max_position_error_m <= 0.003
    assert result.max_heading_error_rad <= HEADING_TOL_RAD
    goal = twin_compare.DEFAULT_GOAL
    final = result.reference.pose[-1]
    assert math.hypot(final[0] - goal.x, final[1] - goal.y) < 0.1  # it did go there
    assert result.travel_m > 0.3


@pytest.mark.parametrize("pad_bytes", [40, 88])
def test_the_closed_loop_comparison_does_not_depend_on_the_firmware_s_start_up_phase(
    pad_bytes: int,
) -> None:
    """A firmware with more zeroed RAM (BOOT_PAD_BYTES, a test build) clears it longer at
    start-up: its 1 ms grid and ticks shift against power-up by microseconds (~5 cycles a
    byte). The frames are placed against the firmware's own tick grid, so no frame moves to
    another tick and the comparison stays inside its bounds (it failed at 40 and 88 bytes while
    they were placed on the host's grid: 1.1 ... 2 rad/s, 234 mrad). Seen: 0.146 and 0.148
    rad/s, 28 and 30 mrad against the default build's 0.133 rad/s and 9.6 mrad (the closed
    loop's own sensitivity to the read times, docs/firmware-sim.md)."""
    _simavr_or_skip()
    padded = locate_firmware_variant(f"pad{pad_bytes}", f"-DBOOT_PAD_BYTES={pad_bytes}")
    base = twin_compare.compare_goal()
    result = twin_compare.compare_goal(firmware=padded)
    assert result.max_speed_error_rad_s <= 0.5
    assert result.max_angle_error_rad <= 0.1
    assert result.max_position_error_m <= 0.003
    assert result.max_heading_error_rad <= HEADING_TOL_RAD
    # and near the default build's figures (seen within 0.02 rad/s and 21 mrad)
    assert result.max_speed_error_rad_s == pytest.approx(base.max_speed_error_rad_s, abs=0.05)
    assert result.max_angle_error_rad == pytest.approx(base.max_angle_error_rad, abs=0.03)


def test_the_twin_s_board_surface_reports_the_model_and_a_reset_keeps_it(tmp_path: Path) -> None:
    _simavr_or_skip()
    with SimavrBoard(str(tmp_path / "board"), plant="dynamic") as board:
        assert board.plant is not None
        board.step(0.0)
        board.step(0.02)
        assert board.pose == board.plant.pose  # at rest: nothing moved
        host = twin_compare._Host(board)
        host.send(p.Hello(watchdog_ms=1000, report_period_ms=20))
        board.step(0.04)
        host.send(p.SetWheelVelocities.from_rad_s((8.0, 8.0, 8.0)))  # a turn on the spot
        board.step(0.5)
        turning = board.wheel_speeds_rad_s
        assert min(turning) > 4.0 and board.pose.theta > 0.05
        assert board.encoder_counts[0] == pytest.approx(board.model_edges[0], abs=1)
        # A reset: the firmware starts again (drivers off), the base it drove coasts on.
        heading = board.pose.theta
        board.reboot()
        board.step(0.6)
        assert board.encoder_counts[0] < 200  # counting from 0 again
        assert board.plant.t_s >= 0.6 - 1e-9 and board.pose.theta > heading  # still turning
        assert not board.plant.enabled and 0.0 < max(board.wheel_speeds_rad_s) < max(turning)


# --- a stalled wheel on the twin ------------------------------------------------------------------
def test_a_wheel_stalled_during_a_goal_raises_stall_in_the_documented_time_and_the_driver_shows_it(
    tmp_path: Path,
) -> None:
    """The firmware in simavr, the model, the real host stack (SerialBackend + BaseDriver on the
    pty, the driver's default gains) and the paper's controller on the driver's odometry towards
    a goal; wheel 2 stalls 1 s in. The model holds it at rest while the base moves on under that
    constraint; the firmware raises STALL after the 0.3 s of docs/firmware.md (75 ticks below
    10 % of the target, plus up to a 16 ms speed window still holding counts from before the
    stall and the model's step); the driver shows it (WARN, "board fault: STALL") and keeps
    commanding, as does the controller: neither drops the target. Released, it turns again and
    STALL clears."""
    _simavr_or_skip()
    from omni_base.control import ControllerConfig, PoseController
    from omni_base.drivers.base_driver import WARN, BaseDriver
    from omni_base.drivers.serial_backend import SerialBackend
    from omni_base.drivers.serial_config import SerialConfig
    from omni_base.kinematics import Pose2D
    from omni_base.sim.dynamics import tuned_velocity_gains

    link = str(tmp_path / "board")
    board = SimavrBoard(link, GEOMETRY, plant="dynamic")
    gains = tuned_velocity_gains(GEOMETRY, DynamicPlantConfig())
    backend = SerialBackend(SerialConfig(port=link, velocity_gains=gains))
    driver = BaseDriver(backend, GEOMETRY)
    controller = PoseController(GEOMETRY, ControllerConfig(max_wheel_speed_rad_s=20.0))
    controller.set_goal(Pose2D(1.0, 0.5, 0.5))
    dt, stall_at, release_at = 0.005, 1.0, 1.6
    t, raised, seen, cleared = 0.0, None, None, None
    held: list[float] = []
    try:
        for k in range(1, round(2.0 / dt) + 1):
            t = k * dt
            estimate = driver.estimate
            if estimate is not None and driver.connected:
                wheels = controller.step(estimate.pose, t, dt)[0]
                driver.set_wheel_command(wheels, t)
            board.step(t)
            driver.update(t)
            if k == round(stall_at / dt):
                speed = board.wheel_speeds_rad_s[1]
                assert abs(board.targets_rad_s[1]) > 0.5 and abs(speed) > 1.0
                board.stall_wheel(1)
                angle = board.plant.wheel_angles_rad[1]
            stalled = p.Fault.STALL in board.fault_flags
            if stall_at < t < release_at:
                if raised is None and stalled:
                    raised = t
                    pose = board.pose
                if seen is None and "STALL" in backend.status().board_faults:
                    seen = t
                    diagnostics = driver.diagnostics(t)
                    output = driver.output_wheel_speeds
                if t > stall_at + 0.005:
                    held.append(board.plant.wheel_angles_rad[1] - angle)
            if k == round(release_at / dt):
                assert stalled and abs(board.targets_rad_s[1]) > 0.5  # still commanded
                moved = math.dist(board.pose[:2], pose[:2])
                board.stall_wheel(1, False)
            if t > release_at and cleared is None and not stalled:
                cleared = t
        speeds_after = board.wheel_speeds_rad_s
    finally:
        driver.close()
        board.close()
    assert raised is not None and seen is not None and cleared is not None
    # the firmware: STALL 0.3 s after the wheel stopped counting, within a window and a step
    # (seen: 0.315 s; the host 5 ms later, its next poll; 31 mm of motion while stalled)
    assert 0.30 <= raised - stall_at <= 0.34, raised - stall_at
    # the host sees it in the fault-change STATUS frame, the driver in its diagnostics
    assert seen - raised <= 0.02
    assert diagnostics.level == WARN and "board fault: STALL" in diagnostics.message
    assert "STALL" in diagnostics.values["board_faults_now"].split()
    assert abs(output[1]) > 0.5  # the driver keeps sending the controller's command
    # the model: wheel 2 held exactly where it stalled, the base moving on with the others
    assert held and max(map(abs, held)) < abs(speed) * 0.0045  # the model takes it within a step
    assert held[-1] == held[len(held) // 2] and moved > 0.02
    # released: it turns again, STALL clears
    assert cleared - release_at < 0.1 and abs(speeds_after[1]) > 0.5


# --- the real-time twin from the command line -----------------------------------------------------
def test_the_real_time_twin_serves_a_serial_host_and_stops_on_sigterm(tmp_path: Path) -> None:
    _simavr_or_skip()
    serial = pytest.importorskip("serial")
    link = tmp_path / "board"
    params = tmp_path / "robot.yaml"
    params.write_text("mass_kg: 12.0\n")
    proc = subprocess.Popen(
        [*TWIN_COMMAND, "--link", str(link), "--plant-params", str(params)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        pty = proc.stdout.readline().strip()
        assert os.readlink(link) == pty
        port = serial.Serial(str(link), 115200, timeout=0)
        frames = p.FrameParser()
        counts: list[tuple[int, ...]] = []
        seq = 0
        deadline = time.monotonic() + 30.0  # generous: two busy cores
        port.write(p.encode_message(p.Hello(watchdog_ms=1000, report_period_ms=20), seq))
        while time.monotonic() < deadline and (len(counts) < 2 or counts[-1][0] < 200):
            seq = (seq + 1) % 256
            command = p.SetWheelVelocities.from_rad_s((10.0, 0.0, -10.0))
            port.write(p.encode_message(command, seq))
            time.sleep(0.05)
            for frame in frames.feed(port.read(4096)):
                message = p.decode_message(frame)
                if isinstance(message, p.EncoderReport):
                    counts.append(message.counts)
        port.close()
        assert counts and counts[-1][0] >= 200, counts[-1:]  # wheel 1 turned forwards
        assert (counts[-1][2] - 2**32) <= -200  # wheel 3 backwards (u32 counter)
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "twin:" in err and not link.exists()


def test_the_real_time_twin_with_a_stalled_wheel_reports_stall(tmp_path: Path) -> None:
    """``--stall-wheel 0`` (as the harness's own option): the model holds wheel 1 at rest from
    the start; a host commanding it gets STALL in a STATUS frame while wheel 3 turns."""
    _simavr_or_skip()
    serial = pytest.importorskip("serial")
    link = tmp_path / "board"
    proc = subprocess.Popen(
        [*TWIN_COMMAND, "--link", str(link), "--stall-wheel", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip()
        port = serial.Serial(str(link), 115200, timeout=0)
        frames = p.FrameParser()
        stall, counts, seq = False, None, 0
        deadline = time.monotonic() + 30.0  # generous: two busy cores
        port.write(p.encode_message(p.Hello(watchdog_ms=1000, report_period_ms=20), seq))
        while time.monotonic() < deadline and not (stall and counts and counts[2] > 2**31):
            seq = (seq + 1) % 256
            port.write(p.encode_message(p.SetWheelVelocities.from_rad_s((10.0, 0.0, -10.0)), seq))
            time.sleep(0.05)
            for frame in frames.feed(port.read(4096)):
                message = p.decode_message(frame)
                if isinstance(message, p.Status):
                    stall = stall or bool(message.fault_flags & p.Fault.STALL)
                elif isinstance(message, p.EncoderReport):
                    counts = message.counts
        port.close()
        assert stall and counts is not None
        assert counts[0] == 0 and counts[2] > 2**31  # wheel 1 held, wheel 3 turning backwards
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err


def test_bad_plant_parameters_stop_the_command_line_twin_with_the_reason() -> None:
    result = subprocess.run(
        [*TWIN_COMMAND, "--plant-param", "mass_kg=-3"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "mass_kg must be a finite number > 0" in result.stderr


def test_a_stall_option_out_of_range_stops_the_command_line_twin() -> None:
    result = subprocess.run(
        [*TWIN_COMMAND, "--stall-wheel", "3"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2 and "--stall-wheel: a wheel index 0..2" in result.stderr


# --- plant parameters ---------------------------------------------------------------------------
def test_the_example_parameter_file_lists_every_key_at_its_default() -> None:
    values = read_plant_parameters(REPO_ROOT / "config" / "dynamic_plant.yaml")
    assert tuple(values) == PLANT_PARAMETER_KEYS
    default = DynamicPlantConfig()
    assert values == {key: getattr(default, key) for key in PLANT_PARAMETER_KEYS}
    assert load_plant_config(REPO_ROOT / "config" / "dynamic_plant.yaml") == default
    config_fields = {f.name for f in fields(DynamicPlantConfig)}
    assert set(PLANT_PARAMETER_KEYS) <= config_fields


def test_a_file_then_options_override_the_defaults(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text("mass_kg: 20\ngear_ratio: 19.2\n")
    config = load_plant_config(path, ["mass_kg=25", " coulomb_friction_nm = 0.06 "])
    assert (config.mass_kg, config.gear_ratio, config.coulomb_friction_nm) == (25.0, 19.2, 0.06)
    assert config.yaw_inertia_kg_m2 == DynamicPlantConfig().yaw_inertia_kg_m2
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_plant_config(empty) == DynamicPlantConfig()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("masss_kg: 20\n", "unknown plant parameter 'masss_kg'"),
        ("loop_rate_hz: 500\n", "is the motor board's setting"),
        ("mass_kg: heavy\n", "mass_kg: expected a number"),
        ("mass_kg: true\n", "mass_kg: expected a number"),
        ("mass_kg: .nan\n", "expected a finite number"),
        ("mass_kg: 0\n", "mass_kg must be a finite number > 0"),
        ("static_friction_nm: 0.01\n", "must be >= coulomb_friction_nm"),
        ("- mass_kg\n", "expected a mapping"),
        ("mass_kg: [1\n", "not valid YAML"),
    ],
)
def test_a_bad_parameter_file_is_refused_with_the_reason(tmp_path: Path, text, message) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    with pytest.raises(PlantParameterError, match=message) as info:
        load_plant_config(path)
    assert str(path) in str(info.value)


def test_bad_options_are_refused_with_the_reason(tmp_path: Path) -> None:
    with pytest.raises(PlantParameterError, match="expected KEY=VALUE"):
        parse_plant_param("mass_kg")
    with pytest.raises(PlantParameterError, match="unknown plant parameter 'mass'"):
        parse_plant_param("mass=3")
    with pytest.raises(PlantParameterError, match="cannot read"):
        load_plant_config(tmp_path / "missing.yaml")


def test_omni_base_sim_takes_the_same_parameters_for_its_dynamic_plant(capsys) -> None:
    from omni_base.tools import sim_cli

    goal = ["goal", "0.5", "0", "0", "--duration", "1.5", "--plant"]
    assert sim_cli.main([*goal, "dynamic"]) == 0
    light = capsys.readouterr().out
    assert sim_cli.main([*goal, "dynamic", *(f"--plant-param={o}" for o in HEAVY)]) == 0
    heavy = capsys.readouterr().out
    assert "dynamic plant" in heavy and heavy != light  # another robot, another run
    with pytest.raises(SystemExit):
        sim_cli.main([*goal, "ideal", "--plant-param", "mass_kg=20"])
    assert "need --plant dynamic" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sim_cli.main([*goal, "dynamic", "--plant-param", "loop_rate_hz=500"])
    assert "the motor board's setting" in capsys.readouterr().err


def test_the_ros_driver_runs_the_real_time_twin_as_its_hardware(rclpy, tmp_path: Path) -> None:
    """driver:=hardware's node on the twin's port: wheel commands in, the base moves in odom."""
    _simavr_or_skip()
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy_support import spin_until
    from std_msgs.msg import Float64MultiArray

    from omni_base.nodes.driver import DriverNode

    link = tmp_path / "board"
    twin = subprocess.Popen(
        [*TWIN_COMMAND, "--link", str(link)], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        assert twin.stdout.readline() and link.exists()
        node = DriverNode(parameter_overrides=[Parameter("serial.port", value=str(link))])
        probe = rclpy.create_node("twin_probe")
        odom: list[Odometry] = []
        probe.create_subscription(Odometry, "odom", odom.append, 10)
        commands = probe.create_publisher(Float64MultiArray, "wheel_commands", 1)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.add_node(probe)

        def moved() -> bool:
            commands.publish(Float64MultiArray(data=[5.0, -5.0, 0.0]))
            position = odom[-1].pose.pose.position if odom else None
            return position is not None and math.hypot(position.x, position.y) > 0.05

        try:
            assert spin_until(executor, moved, 60.0), f"{len(odom)} odometry messages"
        finally:
            executor.shutdown()
            node.destroy_node()
            probe.destroy_node()
    finally:
        twin.send_signal(signal.SIGTERM)
        twin.communicate(timeout=20)
    assert twin.returncode == 0
