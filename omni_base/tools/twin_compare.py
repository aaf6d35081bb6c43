"""The coupled twin against ``--plant dynamic``: one scenario through both, driven the same way.

(a) The twin: the firmware ELF in simavr closes its velocity loop on ``omni_base.sim.dynamics``
driven at its motor terminals (``SimavrBoard(plant="dynamic")``); the host's wheel targets reach
it as SET_WHEEL_VELOCITIES frames on its UART. (b) ``DynamicPlant``: the same model with the
board's loop in Python (``omni_base.velocity_loop``, equal to the firmware's on the shared
vectors). A *commander* gives the targets per control tick from the encoder counts: a fixed
schedule of wheel speeds (``ScheduleCommander``), or the paper's pose controller closing the loop
on the wheel odometry towards a goal (``GoalCommander``); each side gets its own, fed its own
counts (the firmware's live counters; ``DynamicPlant.encoder_counts``).

Both start at rest and every target takes effect at the same control tick in both: the
reference's tick 0 is put at the firmware's first drive (the first non-zero duty the model
sees); each later frame is placed against the firmware's own tick grid (its tick 0: the first
drive less the drive's usual delay) so that its last byte arrives half-way between two of the
firmware's 1 ms passes, between the two ticks, its counts read when it is sent on both sides,
and it is given to the reference between the same two ticks. No microsecond phase of the
firmware's grid against power-up (its start-up's length) moves a frame to another tick. The
firmware opens its drivers (EN low) while every target is zero, where ``DynamicPlant``'s board
keeps them on (0 V across the motors: braking, docs/design.md
assumption 5); the reference here follows the firmware's rule through ``set_driver_enabled`` from
the tick that takes the zero targets. What is left between the two is the board's own
quantisation and timing (docs/firmware-sim.md, "The coupled twin"): OCR steps of 1/400 duty,
float32, the counts latched at the tick ISR, the duty written ~0.3–0.8 ms after it, the model's
inputs sampled every 100 µs.

    python -m omni_base.tools.twin_compare [--goal X Y THETA] [--plant-params FILE]
                                           [--plant-param KEY=VALUE ...]

prints the largest differences over the default schedule (or towards the goal).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from omni_base.control import ControllerConfig, PoseController
from omni_base.drivers import protocol as p
from omni_base.drivers.firmware_files import SimavrUnavailableError
from omni_base.drivers.simavr_harness import SimavrBoard
from omni_base.drivers.twin_plant import DEFAULT_PLANT_STEP_US
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.odometry import WheelOdometry
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig
from omni_base.sim.plant_params import PlantParameterError, load_plant_config

TICK_S = 0.004  # the board's control tick (250 Hz)
REFERENCE_CHANGE_AFTER_TICK_S = 0.002  # any time between two ticks: the next one takes it
DEFAULT_GOAL = Pose2D(0.3, 0.2, 0.5)  # m, m, rad: a short move with a turn
PASS_S = 0.001  # the firmware's 1 ms pass, on the tick's timer grid: a tick is every 4th
# The drive of a tick comes 0.3 ... 0.8 ms after it (the loop's float work): the first drive
# less this is the firmware's tick 0 to +-0.25 ms.
DRIVE_AFTER_TICK_S = 0.00055
# A frame's last byte arrives half-way between the passes 1 and 2 ms after a tick (taken by the
# second, by the next tick): 0.5 ms from either, so the few microseconds by which the firmware's
# start-up (its RAM clearing) shifts its grid against power-up, or the tick-0 estimate's
# +-0.25 ms, never move a frame to another pass.
ARRIVE_AFTER_TICK_S = 0.0015
BYTE_S = 10 * 8 * 17 / 16e6  # 115200 Bd as the board makes it (UBRR0 = 16, U2X0): 85 us
POLL_S = 1e-4
SAMPLE_TICKS = 5  # compare every 20 ms

# (ticks, wheel targets rad/s): start, a turn, a reversal through zero, saturation, a stop.
DEFAULT_SCENARIO: tuple[tuple[int, tuple[float, float, float]], ...] = (
    (100, (5.0, -5.0, 0.0)),
    (100, (8.0, 8.0, 8.0)),
    (100, (-10.0, 4.0, 6.0)),
    (75, (30.0, -30.0, 30.0)),
    (100, (0.0, 0.0, 0.0)),
)


@dataclass(frozen=True)
class Trace:
    """Samples every ``SAMPLE_TICKS`` ticks from the first drive: time, wheels, pose."""

    t_s: np.ndarray  # (K,)
    wheel_speeds_rad_s: np.ndarray  # (K, 3)
    wheel_angles_rad: np.ndarray  # (K, 3)
    pose: np.ndarray  # (K, 3) x, y, theta
    latency_s: float = 0.0  # host to board, as measured on the first frame (the twin)
    # tick -> when its counts were read and its frame sent, from tick 0 (the twin's)
    read_at_s: dict[int, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Comparison:
    twin: Trace
    reference: Trace

    @property
    def max_speed_error_rad_s(self) -> float:
        return float(np.abs(self.twin.wheel_speeds_rad_s - self.reference.wheel_speeds_rad_s).max())

    @property
    def max_angle_error_rad(self) -> float:
        return float(np.abs(self.twin.wheel_angles_rad - self.reference.wheel_angles_rad).max())

    @property
    def max_position_error_m(self) -> float:
        d = self.twin.pose[:, :2] - self.reference.pose[:, :2]
        return float(np.hypot(d[:, 0], d[:, 1]).max())

    @property
    def max_heading_error_rad(self) -> float:
        return float(np.abs(self.twin.pose[:, 2] - self.reference.pose[:, 2]).max())

    @property
    def travel_m(self) -> float:
        """Path length of the reference's samples (the scale the position error compares with)."""
        d = np.diff(self.reference.pose[:, :2], axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())


class Commander(Protocol):
    """Wheel targets per control tick: ``ticks`` are the ones it acts at (0 first; then none
    before 2, as a frame cannot be timed for tick 1 before the first drive is seen), ``end`` the
    last tick, and ``command(k, counts)`` the targets tick k takes, from the raw counts read
    half a tick before it."""

    end: int

    def ticks(self) -> Iterable[int]: ...

    def command(self, tick: int, counts: Sequence[int]) -> tuple[float, ...]: ...


class ScheduleCommander:
    """A fixed schedule: (ticks, wheel targets rad/s) segments, one after the other."""

    def __init__(self, scenario: Sequence[tuple[int, Sequence[float]]]) -> None:
        self.changes: dict[int, tuple[float, ...]] = {}
        tick = 0
        for ticks, target in scenario:
            if ticks < 2 or len(target) != 3:
                raise ValueError(f"a segment is (ticks >= 2, three targets), got {(ticks, target)}")
            self.changes[tick] = tuple(float(v) for v in target)
            tick += ticks
        if not self.changes:
            raise ValueError("an empty schedule")
        self.end = tick

    def ticks(self) -> Iterable[int]:
        return sorted(self.changes)

    def command(self, tick: int, counts: Sequence[int]) -> tuple[float, ...]:
        return self.changes[tick]


class GoalCommander:
    """The paper's pose controller (15) on the wheel odometry (12), one command per tick."""

    def __init__(
        self,
        geometry: BaseGeometry,
        config: DynamicPlantConfig,
        goal: Pose2D,
        duration_s: float,
        controller_config: ControllerConfig | None = None,
    ) -> None:
        controller_config = controller_config or ControllerConfig()
        if math.isinf(controller_config.max_wheel_speed_rad_s):
            # as run_case does: the common scale factor acts before a motor clips one wheel
            limit = config.max_wheel_speed_rad_s
            controller_config = replace(controller_config, max_wheel_speed_rad_s=limit)
        self.controller = PoseController(geometry, controller_config)
        self.controller.set_goal(goal)
        self.odometry = WheelOdometry(geometry, config.encoder)
        self.end = round(duration_s / TICK_S)

    def ticks(self) -> Iterable[int]:
        return [0, *range(2, self.end + 1)]

    def command(self, tick: int, counts: Sequence[int]) -> tuple[float, ...]:
        t_s = tick * TICK_S
        pose = self.odometry.update(t_s, counts).pose
        return tuple(self.controller.step(pose, t_s, TICK_S)[0])


class _Host:
    """Frames to the firmware's UART in lock-step (no pty: ``SimavrBoard.feed``)."""

    def __init__(self, board: SimavrBoard) -> None:
        self.board = board
        self.seq = 0

    def send(self, message: p.Message) -> None:
        self.board.feed(p.encode_message(message, self.seq))
        self.seq = (self.seq + 1) % 256


def _read_before(tick: int, frame_bytes: int = 20) -> float:  # SET_WHEEL_VELOCITIES: 20 B
    """When tick's counts are read and its frame (``frame_bytes`` long) sent, from the first
    drive: its last byte arrives ``ARRIVE_AFTER_TICK_S`` after the firmware's tick tick-1, so
    the frame is taken between ticks tick-1 and tick, 0.5 ms from either pass boundary."""
    tick_before_s = (tick - 1) * TICK_S - DRIVE_AFTER_TICK_S
    return tick_before_s + ARRIVE_AFTER_TICK_S - frame_bytes * BYTE_S


def run_twin(
    commander: Commander,
    config: DynamicPlantConfig,
    geometry: BaseGeometry | None = None,
    plant_step_us: int = DEFAULT_PLANT_STEP_US,
    firmware: Path | None = None,
) -> Trace:
    """The commander through the firmware in simavr coupled to the dynamic model (``firmware``:
    another ELF than the default build)."""
    geometry = geometry or BaseGeometry()
    with SimavrBoard(
        geometry=geometry,
        plant="dynamic",
        plant_config=config,
        plant_step_us=plant_step_us,
        firmware=firmware,
    ) as board:
        assert board.plant is not None
        host = _Host(board)
        board.step(0.0)
        board.step(0.010)  # boot (4.5 ms)
        host.send(p.Hello(watchdog_ms=2000, report_period_ms=20))
        board.step(0.030)
        first = commander.command(0, board.encoder_counts)
        if not any(first):
            raise ValueError("the first targets must not all be zero (the first drive is tick 0)")
        # The first frame: how long from the host to the board's state (the line and the
        # firmware's handling, seen in omni_diag, which the 1 ms pass refreshes), then the first
        # drive, where the reference's tick 0 goes.
        t_s = first_sent_s = 0.030
        host.send(p.SetWheelVelocities.from_rad_s(first))
        wanted = tuple(p.rad_s_to_mrad_s(v) for v in first)
        while board.diag()["target_mrad_s"] != wanted:
            t_s = _poll_step(board, t_s)
        latency_s = t_s - first_sent_s
        while not any(board.plant.duty):
            t_s = _poll_step(board, t_s)
        t0_s = board.twin_step_start_s
        events = [(t0_s + k * TICK_S, 1, k) for k in range(0, commander.end + 1, SAMPLE_TICKS)]
        read_at: dict[int, float] = {}
        for k in commander.ticks():
            if k > 0:
                # Placed against the firmware's own tick grid (from its first drive), not the
                # host's: the firmware takes received bytes in its 1 ms pass.
                when = t0_s + _read_before(k)
                if when < t_s:
                    raise ValueError(f"tick {k} is too early for a frame after the first drive")
                events.append((when, 0, k))
                read_at[k] = when - t0_s
        samples = []
        for when, kind, k in sorted(events):
            board.step(when)
            if kind == 0:
                targets = commander.command(k, board.encoder_counts)
                host.send(p.SetWheelVelocities.from_rad_s(targets))
            else:
                speeds, angles = board.wheel_speeds_rad_s, board.wheel_angles_rad
                samples.append((k * TICK_S, speeds, angles, tuple(board.pose)))
        return _trace(samples, latency_s, read_at)


def _poll_step(board: SimavrBoard, t_s: float, limit_s: float = 0.2) -> float:
    t_s += POLL_S
    if t_s > limit_s:
        raise RuntimeError(f"the firmware did not take the first target: {board.diag()}")
    board.step(t_s)
    return t_s


def run_reference(
    commander: Commander,
    config: DynamicPlantConfig,
    geometry: BaseGeometry | None = None,
    read_at_s: dict[int, float] | None = None,
) -> Trace:
    """The commander through ``DynamicPlant`` (the model with the board loop in Python), its
    counts read when the twin's were (``read_at_s``, from the twin's trace; default: as
    ``run_twin`` places them)."""
    plant = DynamicPlant(geometry or BaseGeometry(), config)
    targets = commander.command(0, plant.encoder_counts)
    plant.step(targets, 0.0)
    events = [(k * TICK_S, 3, k) for k in range(0, commander.end + 1, SAMPLE_TICKS)]
    for k in commander.ticks():
        if k > 0:
            read = _read_before(k) if read_at_s is None else read_at_s[k]
            events.append((max(read, 0.0), 0, k))
            events.append(((k - 1) * TICK_S + REFERENCE_CHANGE_AFTER_TICK_S, 1, k))
            events.append((k * TICK_S, 2, k))
    pending: dict[int, tuple[float, ...]] = {}
    samples = []
    for when, kind, k in sorted(events):
        plant.step(targets, max(when - plant.t_s, 0.0))
        if kind == 0:  # read and decide
            pending[k] = commander.command(k, plant.encoder_counts)
        elif kind == 1:  # the board receives it: its next tick takes it
            targets = pending.pop(k)
            plant.step(targets, 0.0)
        elif kind == 2:  # the firmware's enable: EN low from the tick that takes all-zero targets
            plant.set_driver_enabled(any(targets))
        else:
            speeds, angles = plant.wheel_speeds_rad_s, plant.wheel_angles_rad
            samples.append((k * TICK_S, speeds, angles, tuple(plant.pose)))
    return _trace(samples)


def _trace(
    samples: list, latency_s: float = 0.0, read_at_s: dict[int, float] | None = None
) -> Trace:
    t, w, a, pose = zip(*samples)
    return Trace(np.array(t), np.array(w), np.array(a), np.array(pose), latency_s, read_at_s or {})


def compare(
    scenario: Sequence[tuple[int, Sequence[float]]] = DEFAULT_SCENARIO,
    config: DynamicPlantConfig | None = None,
    geometry: BaseGeometry | None = None,
    plant_step_us: int = DEFAULT_PLANT_STEP_US,
) -> Comparison:
    """(a) the twin and (b) ``DynamicPlant`` on one schedule of wheel targets."""
    config = DynamicPlantConfig() if config is None else config
    twin = run_twin(ScheduleCommander(scenario), config, geometry, plant_step_us)
    reference = run_reference(ScheduleCommander(scenario), config, geometry, twin.read_at_s)
    return Comparison(twin, reference)


def compare_goal(
    goal: Pose2D = DEFAULT_GOAL,
    duration_s: float = 2.0,
    config: DynamicPlantConfig | None = None,
    geometry: BaseGeometry | None = None,
    plant_step_us: int = DEFAULT_PLANT_STEP_US,
    firmware: Path | None = None,
) -> Comparison:
    """(a) the twin and (b) ``DynamicPlant`` under the paper's controller towards ``goal``."""
    config = DynamicPlantConfig() if config is None else config
    geometry = geometry or BaseGeometry()

    def commander() -> GoalCommander:
        return GoalCommander(geometry, config, goal, duration_s)

    twin = run_twin(commander(), config, geometry, plant_step_us, firmware)
    return Comparison(twin, run_reference(commander(), config, geometry, twin.read_at_s))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m omni_base.tools.twin_compare", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--plant-params", metavar="FILE")
    parser.add_argument("--plant-param", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--plant-step-us", type=int, default=DEFAULT_PLANT_STEP_US)
    parser.add_argument(
        "--goal", nargs=3, type=float, metavar=("X", "Y", "THETA"), help="closed loop, 2 s"
    )
    args = parser.parse_args(argv)
    try:
        config = load_plant_config(args.plant_params, args.plant_param)
        if args.goal:
            result = compare_goal(
                Pose2D(*args.goal), config=config, plant_step_us=args.plant_step_us
            )
        else:
            result = compare(config=config, plant_step_us=args.plant_step_us)
    except (PlantParameterError, SimavrUnavailableError) as exc:
        print(f"twin_compare: {exc}", file=sys.stderr)
        return 2
    what = f"goal {tuple(args.goal)}" if args.goal else f"{len(DEFAULT_SCENARIO)} segments"
    print(f"scenario: {what}, {result.twin.t_s[-1]:.2f} s")
    print(f"wheel speed, max |twin - reference|: {result.max_speed_error_rad_s:.3f} rad/s")
    print(f"wheel angle, max |twin - reference|: {result.max_angle_error_rad * 1e3:.1f} mrad")
    print(
        f"position,    max |twin - reference|: {result.max_position_error_m * 1e3:.1f} mm "
        f"(over {result.travel_m:.2f} m of travel)"
    )
    print(
        f"heading,     max |twin - reference|: {math.degrees(result.max_heading_error_rad):.2f} deg"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
