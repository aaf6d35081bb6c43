"""The coupled twin against ``--plant dynamic``: one wheel-speed scenario through both.

(a) The twin: the firmware ELF in simavr closes its velocity loop on ``omni_base.sim.dynamics``
driven at its motor terminals (``SimavrBoard(plant="dynamic")``); the host's wheel targets reach
it as SET_WHEEL_VELOCITIES frames on its UART. (b) ``DynamicPlant``: the same model with the
board's loop in Python (``omni_base.velocity_loop``, equal to the firmware's on the shared
vectors). Both start at rest; each target takes effect at the same control tick in both: the
reference's tick 0 is put at the firmware's first drive (the first non-zero duty the model
sees), and every later target is sent to the firmware right after its previous tick's drive (the
frame is on the line for ~1.9 ms, the tick's work takes up to ~0.8 ms) and to the reference
between the same two ticks, so both boards take it at the same tick. The firmware opens its
drivers (EN low) while every target is zero, where ``DynamicPlant``'s board keeps them on (0 V
across the motors: braking, docs/design.md assumption 5); the reference here follows the
firmware's rule through ``set_driver_enabled`` from the tick that takes the zero targets.
What is left between the two is the board's own quantisation and timing (docs/firmware-sim.md,
"The coupled twin"): OCR steps of 1/400 duty, float32, the counts latched at the tick ISR, the
duty written ~0.3–0.8 ms after it, the model's inputs sampled every 100 µs.

    python -m omni_base.tools.twin_compare [--plant-params FILE] [--plant-param KEY=VALUE ...]

prints the largest differences over the default scenario.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from omni_base.drivers import protocol as p
from omni_base.drivers.simavr_board import SimavrBoard, SimavrUnavailableError
from omni_base.kinematics import BaseGeometry
from omni_base.sim.dynamics import DynamicPlant, DynamicPlantConfig
from omni_base.sim.plant_params import PlantParameterError, load_plant_config

TICK_S = 0.004  # the board's control tick (250 Hz)
REFERENCE_CHANGE_AFTER_TICK_S = 0.002  # any time between two ticks: the next one takes it
MID_TICK_S = 0.0016  # the firmware's tick is ~0.4 ms before its drive; + 2 ms is mid-way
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


class _Host:
    """Frames to the firmware's UART in lock-step (no pty: ``SimavrBoard.feed``)."""

    def __init__(self, board: SimavrBoard) -> None:
        self.board = board
        self.seq = 0

    def send(self, message: p.Message) -> None:
        self.board.feed(p.encode_message(message, self.seq))
        self.seq = (self.seq + 1) % 256


def run_twin(
    scenario: Sequence[tuple[int, Sequence[float]]],
    config: DynamicPlantConfig,
    geometry: BaseGeometry | None = None,
    plant_step_us: int = 1000,
    board: SimavrBoard | None = None,
) -> Trace:
    """The scenario through the firmware in simavr coupled to the dynamic model."""
    geometry = geometry or BaseGeometry()
    own = board is None
    if board is None:
        board = SimavrBoard(
            geometry=geometry, plant="dynamic", plant_config=config, plant_step_us=plant_step_us
        )
    try:
        assert board.plant is not None
        host = _Host(board)
        board.step(0.0)
        board.step(0.010)  # boot (4.5 ms)
        host.send(p.Hello(watchdog_ms=2000, report_period_ms=20))
        board.step(0.030)
        changes = _changes(scenario)
        if not any(changes[0]):
            raise ValueError("the scenario must start with a non-zero target (its first drive)")
        # The first target: how long a frame takes from the host to the board's state (the
        # line and the firmware's handling, seen in omni_diag, which the 1 ms pass refreshes),
        # then the first drive, the tick the reference's tick 0 is put at.
        t_s = 0.030
        host.send(p.SetWheelVelocities.from_rad_s(changes[0]))
        wanted = tuple(p.rad_s_to_mrad_s(v) for v in changes[0])
        while board.diag()["target_mrad_s"] != wanted:
            t_s = _poll_step(board, t_s)
        latency_s = t_s - 0.030
        while not any(board.plant.duty):
            t_s = _poll_step(board, t_s)
        t0_s = board.twin_step_start_s
        events = [(t0_s + k * TICK_S, 1, k) for k in range(0, max(changes) + 1, SAMPLE_TICKS)]
        for k in changes:
            if k > 0:
                # received mid-way between ticks k-1 and k (the drive comes up to ~0.8 ms
                # after its tick, the diag up to 1 ms after the frame): ~2 ms margin each side
                events.append((t0_s + (k - 1) * TICK_S + MID_TICK_S - latency_s, 0, k))
        samples = []
        for when, kind, k in sorted(events):
            board.step(when)
            if kind == 0:
                host.send(p.SetWheelVelocities.from_rad_s(changes[k]))
            else:
                speeds, angles = board.wheel_speeds_rad_s, board.wheel_angles_rad
                samples.append((k * TICK_S, speeds, angles, tuple(board.pose)))
        return _trace(samples)
    finally:
        if own:
            board.close()


def _changes(scenario: Sequence[tuple[int, Sequence[float]]]) -> dict[int, tuple[float, ...]]:
    """Tick index -> the targets that start there; the last key is the scenario's end."""
    changes: dict[int, tuple[float, ...]] = {}
    tick = 0
    for ticks, target in scenario:
        if ticks < 1 or len(target) != 3:
            raise ValueError(f"a segment is (ticks >= 1, three targets), got {(ticks, target)}")
        changes[tick] = tuple(float(v) for v in target)
        tick += ticks
    changes.setdefault(tick, changes[max(changes)])
    return changes


def _poll_step(board: SimavrBoard, t_s: float, limit_s: float = 0.2) -> float:
    t_s += POLL_S
    if t_s > limit_s:
        raise RuntimeError(f"the firmware did not take the first target: {board.diag()}")
    board.step(t_s)
    return t_s


def run_reference(
    scenario: Sequence[tuple[int, Sequence[float]]],
    config: DynamicPlantConfig,
    geometry: BaseGeometry | None = None,
) -> Trace:
    """The scenario through ``DynamicPlant`` (the model with the board loop in Python)."""
    plant = DynamicPlant(geometry or BaseGeometry(), config)
    changes = _changes(scenario)
    tick = max(changes)
    command = changes[0]
    plant.step(command, 0.0)
    t_s = 0.0
    samples = []

    def advance_to(t_next: float) -> None:
        nonlocal t_s
        plant.step(command, t_next - t_s)
        t_s = t_next

    for k in range(tick + 1):
        if k in changes and k > 0:
            advance_to((k - 1) * TICK_S + REFERENCE_CHANGE_AFTER_TICK_S)
            command = changes[k]
            plant.step(command, 0.0)
        if k in changes:
            # the firmware's enable: EN low from the tick that takes all-zero targets
            advance_to(k * TICK_S)
            plant.set_driver_enabled(any(command))
        if k % SAMPLE_TICKS == 0:
            advance_to(k * TICK_S)
            samples.append(
                (k * TICK_S, plant.wheel_speeds_rad_s, plant.wheel_angles_rad, tuple(plant.pose))
            )
    return _trace(samples)


def _trace(samples: list) -> Trace:
    t, w, a, pose = zip(*samples)
    return Trace(np.array(t), np.array(w), np.array(a), np.array(pose))


def compare(
    scenario: Sequence[tuple[int, Sequence[float]]] = DEFAULT_SCENARIO,
    config: DynamicPlantConfig | None = None,
    geometry: BaseGeometry | None = None,
    plant_step_us: int = 1000,
) -> Comparison:
    """(a) the twin and (b) ``DynamicPlant`` on the same scenario (see the module docstring)."""
    config = DynamicPlantConfig() if config is None else config
    return Comparison(
        run_twin(scenario, config, geometry, plant_step_us),
        run_reference(scenario, config, geometry),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m omni_base.tools.twin_compare", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--plant-params", metavar="FILE")
    parser.add_argument("--plant-param", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--plant-step-us", type=int, default=1000)
    args = parser.parse_args(argv)
    try:
        config = load_plant_config(args.plant_params, args.plant_param)
        result = compare(config=config, plant_step_us=args.plant_step_us)
    except (PlantParameterError, SimavrUnavailableError) as exc:
        print(f"twin_compare: {exc}", file=sys.stderr)
        return 2
    print(f"scenario: {len(DEFAULT_SCENARIO)} segments, {result.twin.t_s[-1]:.2f} s")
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
