"""The pose loop on the coupled twin through the host's driver, in lock-step, and its figures.

The twin (the firmware ELF in simavr driving ``omni_base.sim.dynamics``, docs/firmware-sim.md)
behind ``SerialBackend`` and ``BaseDriver``, the package's ``PoseController`` on the driver's
odometry at the driver's 50 Hz, as the ROS nodes run them; the board runs 5 ms, then the host
polls. A goal's figures: when the base gets into 2 mm / 0.2° of it and stays, the peak-to-peak
motion over 5–10 s; a path's: the ground-truth tracking RMS over its second half. Used by
``bench/bench_tune.py`` (the long runs) and test/test_tune.py (one goal).
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.control import ControllerConfig, PoseController
from omni_base.drivers.base_driver import BaseDriver, DriverConfig
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.serial_config import SerialConfig
from omni_base.drivers.simavr_harness import SimavrBoard
from omni_base.drivers.tune_params import DEFAULT_MAX_WHEEL_SPEED_RAD_S
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.odometry import EncoderConfig
from omni_base.sim.battery import BatteryConfig
from omni_base.sim.dynamics import DynamicPlantConfig
from omni_base.sim.scenarios import SCENARIOS
from omni_base.velocity_loop import VelocityLoopGains

GOAL = Pose2D(1.0, 0.5, math.radians(90.0))
DT_S = 0.005  # lock-step chunk: the board runs 5 ms, then the host polls
RATE_HZ = 50.0  # the driver's (and so the controller's) rate
INSIDE_M, INSIDE_RAD = 0.002, math.radians(0.2)  # "at the goal"
# The board reports every 10 ms on a grid from its boot; the pose loop's 20 ms ticks meet it at
# one of two phases of the 5 ms chunks, and at the later one the newest report a tick sees is
# 5 ms older (16 ms against 11 ms from latch to use on the reference twin). The loop starts at a
# chunk of the phase asked for, whatever the handshake took.
REPORT_GRID_CHUNKS = 2  # 10 ms: the driver's report period over DT_S


class Twin:
    """A fresh twin board with the host's driver, in lock-step (``sleep`` steps the board)."""

    def __init__(
        self,
        config: DynamicPlantConfig,
        gains: VelocityLoopGains | None,
        max_wheel_speed_rad_s: float = DEFAULT_MAX_WHEEL_SPEED_RAD_S,
        geometry: BaseGeometry | None = None,
        battery: BatteryConfig | None = None,
        firmware: str | os.PathLike[str] | None = None,
    ) -> None:
        """``battery``: the supply is this battery (None: the model's fixed supply);
        ``firmware``: another ELF (None: the default build)."""
        self.geometry = geometry or BaseGeometry()
        self._dir = tempfile.TemporaryDirectory(prefix="omni_twin_")
        link = str(Path(self._dir.name) / "board")
        self.board = SimavrBoard(
            link,
            self.geometry,
            firmware=firmware,
            plant="dynamic",
            plant_config=config,
            battery=battery,
        )
        self.backend = SerialBackend(SerialConfig(port=self.board.port_path, velocity_gains=gains))
        driver_config = DriverConfig(max_wheel_speed_rad_s=max_wheel_speed_rad_s)
        self.driver = BaseDriver(self.backend, self.geometry, EncoderConfig(), driver_config)
        self.gains = gains
        self.t_s = 0.0

    def clock(self) -> float:
        return self.t_s

    def sleep(self, dt_s: float) -> None:
        self.t_s += dt_s
        self.board.step(self.t_s)

    def wait_ready(self, timeout_s: float = 3.0) -> None:
        """Until the driver has odometry (and the board confirmed the gains, if any)."""
        while self.driver.estimate is None or (
            self.gains is not None and not self.backend.gains_confirmed
        ):
            self.sleep(DT_S)
            self.driver.update(self.t_s)
            if self.t_s > timeout_s:
                raise RuntimeError(f"no link to the twin: {self.backend.status().details}")

    def close(self) -> None:
        try:
            self.driver.close()
            self.board.close()
        finally:
            self._dir.cleanup()


@dataclass
class Run:
    t_s: np.ndarray
    pose: np.ndarray  # true, N×3
    reference: np.ndarray  # N×3
    supply_v: np.ndarray  # the H-bridges' supply (a battery's terminal voltage), N

    @property
    def position_error_m(self) -> np.ndarray:
        return np.hypot(*(self.pose[:, :2] - self.reference[:, :2]).T)

    @property
    def heading_error_rad(self) -> np.ndarray:
        return np.abs(wrap_angles(self.pose[:, 2] - self.reference[:, 2]))


def pose_loop(
    config: DynamicPlantConfig,
    gains: VelocityLoopGains | None,
    duration_s: float,
    goal: Pose2D | None = None,
    scenario: str | None = None,
    max_wheel_speed_rad_s: float = DEFAULT_MAX_WHEEL_SPEED_RAD_S,
    geometry: BaseGeometry | None = None,
    battery: BatteryConfig | None = None,
    firmware: str | os.PathLike[str] | None = None,
    report_phase: int = 0,
) -> Run:
    """The pose loop (the paper's gains) towards ``goal`` or along ``scenario``'s path;
    ``max_wheel_speed_rad_s`` is the controller's and the driver's limit (the params file's two
    ``max_wheel_speed_rad_s``); ``gains`` the driver sends (None: the firmware's own);
    ``battery`` and ``firmware`` as for ``Twin``. The run's supply is in ``Run.supply_v``.
    ``report_phase`` 0 or 1: the loop's ticks at the first or the second 5 ms of the board's
    10 ms report grid (``REPORT_GRID_CHUNKS``; 1 sees each report 5 ms sooner)."""
    if report_phase not in range(REPORT_GRID_CHUNKS):
        raise ValueError(f"report_phase must be 0 or 1, got {report_phase!r}")
    if (goal is None) == (scenario is None):
        raise ValueError("a goal or a scenario")
    twin = Twin(config, gains, max_wheel_speed_rad_s, geometry, battery, firmware)
    try:
        twin.wait_ready()
        while round(twin.t_s / DT_S) % REPORT_GRID_CHUNKS != report_phase:
            twin.sleep(DT_S)
            twin.driver.update(twin.t_s)
        limit = ControllerConfig(max_wheel_speed_rad_s=max_wheel_speed_rad_s)
        controller = PoseController(twin.geometry, limit)
        if goal is not None:
            controller.set_goal(goal)
        else:
            controller.set_trajectory(SCENARIOS[scenario].trajectory)
        start = twin.t_s
        per_tick = round(1.0 / RATE_HZ / DT_S)
        rows_t, rows_pose, rows_ref, rows_v = [], [], [], []
        k = 0
        while twin.t_s - start < duration_s:
            if k % per_tick == 0:
                estimate = twin.driver.estimate
                out = controller.step(estimate.pose, twin.t_s - start, 1.0 / RATE_HZ)
                twin.driver.set_wheel_command(out.wheel_speeds_rad_s, twin.t_s)
                rows_t.append(twin.t_s - start)
                rows_pose.append(tuple(twin.board.pose))
                rows_ref.append(tuple(out.reference))
                rows_v.append(twin.board.supply_v)
            twin.sleep(DT_S)
            twin.driver.update(twin.t_s)
            k += 1
    finally:
        twin.close()
    return Run(np.array(rows_t), np.array(rows_pose), np.array(rows_ref), np.array(rows_v))


@dataclass(frozen=True)
class GoalFigures:
    final_position_m: float
    final_heading_rad: float
    time_inside_s: float  # into 2 mm / 0.2° and staying to the end (inf: never)
    peak_to_peak_5_10_m: float  # the motion over 5–10 s (nan: the run is shorter)
    peak_to_peak_after_entering_m: float  # over the 5 s after entering (nan: never entered)

    def line(self) -> str:
        into = f"{self.time_inside_s:.2f} s" if math.isfinite(self.time_inside_s) else "never"
        text = (
            f"final {self.final_position_m * 1000:.2f} mm / "
            f"{math.degrees(self.final_heading_rad):.3f}°; into 2 mm / 0.2° and staying: {into}"
        )
        if math.isfinite(self.peak_to_peak_5_10_m):
            text += f"; peak-to-peak 5-10 s {self.peak_to_peak_5_10_m * 1000:.2f} mm"
        if math.isfinite(self.peak_to_peak_after_entering_m):
            text += (
                f" (over the 5 s after entering: "
                f"{self.peak_to_peak_after_entering_m * 1000:.2f} mm)"
            )
        return text


def goal_figures(run: Run) -> GoalFigures:
    pos, head = run.position_error_m, run.heading_error_rad
    inside = (pos <= INSIDE_M) & (head <= INSIDE_RAD)
    outside = np.nonzero(~inside)[0]
    if outside.size == 0:
        t_in = 0.0
    elif outside[-1] == len(pos) - 1:
        t_in = math.inf
    else:
        t_in = float(run.t_s[outside[-1] + 1])

    def p2p_m(t0: float, t1: float) -> float:
        if run.t_s[-1] < t1 - 0.05:
            return math.nan
        window = (run.t_s >= t0) & (run.t_s <= t1)
        return float(np.hypot(*np.ptp(run.pose[window, :2], axis=0)))

    after = p2p_m(t_in, t_in + 5.0) if math.isfinite(t_in) else math.nan
    return GoalFigures(float(pos[-1]), float(head[-1]), t_in, p2p_m(5.0, 10.0), after)


def tracking_rms_m(run: Run) -> float:
    """Ground-truth position error RMS over the second half of a path."""
    pos = run.position_error_m
    return float(np.sqrt(np.mean(pos[len(pos) // 2 :] ** 2)))
