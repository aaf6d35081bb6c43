"""Recording a live run: time-stamped messages in, the simulator's CaseResult and files out.

Pure logic of ``ros2 run omni_base record_run`` (its rclpy part only subscribes and forwards
here). Series arrive as they are published:

- the reference q_d (``controller/reference``, stamped with the odometry time it was computed
  for): one row of the run per reference, as the simulator writes one row per control step;
- the odometry pose (``odom``) and, when a sim driver or a tracker publishes one, the ground truth;
- wheel commands (``wheel_commands``, unstamped: timed on arrival by the node clock);
- wheel angles (``joint_states``), for calibration.

Each row's pose is the ground truth (else the odometry) interpolated at the reference stamp, its
wheel command the last one that arrived before the next reference (the answer to this step).
With a ground truth the odometry is kept as the "measured" pose, so the summary's odometry drift
is the real one; without one the drift is unknown. The run is one case, its time starts at 0.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.kinematics import Pose2D
from omni_base.sim.closed_loop import CaseResult
from omni_base.tools.calibration import CalibrationSamples, write_samples_csv


class RecordingError(ValueError):
    """Nothing to report: no reference or no pose was recorded."""


@dataclass
class _PoseSeries:
    t_s: list[float] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)

    def add(self, t_s: float, pose: Pose2D) -> bool:
        values = (float(t_s), *(float(v) for v in pose))
        if not all(math.isfinite(v) for v in values):
            return False
        if self.t_s and t_s <= self.t_s[-1]:
            return False  # a stamp that does not move forward is a duplicate or a reorder
        self.t_s.append(values[0])
        self.poses.append(values[1:])
        return True

    def __len__(self) -> int:
        return len(self.t_s)

    def at(self, times_s: np.ndarray) -> np.ndarray:
        """Poses interpolated at ``times_s`` (heading unwrapped first), held beyond the ends."""
        t = np.asarray(self.t_s)
        data = np.asarray(self.poses)
        heading = np.unwrap(data[:, 2])
        return np.column_stack(
            [
                np.interp(times_s, t, data[:, 0]),
                np.interp(times_s, t, data[:, 1]),
                np.interp(times_s, t, heading),
            ]
        )


class RunRecorder:
    """Collects one live run; ``case()`` turns it into the simulator's ``CaseResult``."""

    def __init__(self, n_wheels: int) -> None:
        if n_wheels < 1:
            raise ValueError(f"n_wheels must be >= 1, got {n_wheels}")
        self.n_wheels = n_wheels
        self._reference = _PoseSeries()
        self._odometry = _PoseSeries()
        self._truth = _PoseSeries()
        self._command_t: list[float] = []
        self._commands: list[tuple[float, ...]] = []
        self._joint_t: list[float] = []
        self._joints: list[tuple[float, ...]] = []
        self.rejected = 0  # messages dropped: non-finite, wrong size, stamp not moving forward

    # --- inputs --------------------------------------------------------------------------------
    def on_reference(self, t_s: float, pose: Pose2D) -> None:
        self._count(self._reference.add(t_s, pose))

    def on_odometry(self, t_s: float, pose: Pose2D) -> None:
        self._count(self._odometry.add(t_s, pose))

    def on_ground_truth(self, t_s: float, pose: Pose2D) -> None:
        self._count(self._truth.add(t_s, pose))

    def on_wheel_commands(self, received_s: float, speeds_rad_s: Sequence[float]) -> None:
        speeds = tuple(float(v) for v in speeds_rad_s)
        ok = (
            len(speeds) == self.n_wheels
            and all(math.isfinite(v) for v in speeds)
            and math.isfinite(received_s)
            and (not self._command_t or received_s >= self._command_t[-1])
        )
        if ok:
            self._command_t.append(float(received_s))
            self._commands.append(speeds)
        self._count(ok)

    def on_joint_state(self, t_s: float, angles_rad: Sequence[float]) -> None:
        angles = tuple(float(v) for v in angles_rad)
        ok = (
            len(angles) == self.n_wheels
            and all(math.isfinite(v) for v in angles)
            and math.isfinite(t_s)
            and (not self._joint_t or t_s > self._joint_t[-1])
        )
        if ok:
            self._joint_t.append(float(t_s))
            self._joints.append(angles)
        self._count(ok)

    def _count(self, ok: bool) -> None:
        if not ok:
            self.rejected += 1

    # --- what was recorded ---------------------------------------------------------------------
    @property
    def has_ground_truth(self) -> bool:
        return len(self._truth) > 0

    def counts(self) -> dict[str, int]:
        return {
            "reference": len(self._reference),
            "odom": len(self._odometry),
            "ground_truth": len(self._truth),
            "wheel_commands": len(self._commands),
            "joint_states": len(self._joints),
            "rejected": self.rejected,
        }

    def case(self) -> CaseResult:
        """One row per reference: pose (truth, else odometry), odometry, reference, command."""
        if not len(self._reference):
            raise RecordingError(
                "no reference recorded: was a goal or trajectory active (controller/reference)?"
            )
        source = self._truth if self.has_ground_truth else self._odometry
        if not len(source):
            raise RecordingError("no pose recorded: neither odom nor a ground truth arrived")
        t = np.asarray(self._reference.t_s)
        reference = np.asarray(self._reference.poses)
        pose = source.at(t)
        if self.has_ground_truth and len(self._odometry):
            measured = self._odometry.at(t)
        else:
            measured = np.full_like(pose, np.nan)
        wheels = np.zeros((len(t), self.n_wheels))
        for k in range(len(t)):
            # The command answering step k arrives after its reference and before the next one.
            until = t[k + 1] if k + 1 < len(t) else math.inf
            j = bisect.bisect_left(self._command_t, until) - 1
            if j >= 0:
                wheels[k] = self._commands[j]
        for series in (pose, measured, reference):
            series[:, 2] = wrap_angles(series[:, 2])
        return CaseResult(0, t - t[0], pose, measured, reference, wheels)

    def calibration_samples(self) -> CalibrationSamples | None:
        """Ground truth at each joint_states stamp, with the wheel angles; None without both."""
        if not self.has_ground_truth or len(self._joints) < 2:
            return None
        t = np.asarray(self._joint_t)
        inside = (t >= self._truth.t_s[0]) & (t <= self._truth.t_s[-1])
        if inside.sum() < 2:
            return None
        t = t[inside]
        return CalibrationSamples(
            t - t[0], self._truth.at(t), np.asarray(self._joints, dtype=float)[inside]
        )


@dataclass(frozen=True)
class ReportFiles:
    csv: Path
    summary: Path
    figure: Path | None
    calibration_samples: Path | None
    # What could not be written and how to get it (never skipped silently).
    not_written: tuple[str, ...] = ()


def write_report(recorder: RunRecorder, directory: str | Path, label: str = "run") -> ReportFiles:
    """run.csv (the simulator's format), summary.txt, run.png (when matplotlib is installed)
    and, with ground truth and joint_states, calibration_samples.csv for ``calibrate``."""
    from omni_base.tools.run_report import (
        Run,
        format_run,
        is_trajectory,
        plot_report,
        write_run_csv,
    )

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    case = recorder.case()
    csv_path = directory / f"{label}.csv"
    write_run_csv(csv_path, [case])
    run = Run(csv_path.name, (case,), is_trajectory([case]))
    source = "ground truth" if recorder.has_ground_truth else "odometry (no ground truth)"
    counts = ", ".join(f"{k} {v}" for k, v in recorder.counts().items())
    text = f"{format_run(run)}\npose from {source}; messages: {counts}\n"
    summary_path = directory / "summary.txt"
    summary_path.write_text(text, encoding="utf-8")
    figure = None
    not_written: tuple[str, ...] = ()
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        not_written = (
            f"{label}.png (path vs reference, errors, wheel speeds): needs matplotlib "
            "(apt install python3-matplotlib, or pip install matplotlib); "
            f"then `omni-base-sim report {csv_path} --plot {label}.png` draws it from the CSV",
        )
    else:
        figure = directory / f"{label}.png"
        plot_report(figure, [run])
    samples_path = None
    samples = recorder.calibration_samples()
    if samples is not None:
        samples_path = directory / "calibration_samples.csv"
        write_samples_csv(samples_path, samples)
    return ReportFiles(csv_path, summary_path, figure, samples_path, not_written)
