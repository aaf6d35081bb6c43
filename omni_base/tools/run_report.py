"""Run reports: read a run CSV (simulated or recorded live), its metrics, figure and comparison.

The CSV is the one ``omni-base-sim run --csv`` writes (``omni_base.tools.sim_cli.CSV_HEADER``:
case, t, pose x, y, θ, reference x_d, y_d, θ_d, wheel commands ω_1..ω_3, odometry x_odom, y_odom,
θ_odom, SI units); ``record_run`` writes the same from a live base. The metrics are the
simulator's (``CaseResult.summary``), so a live exp-6.3 and its simulation are measured by one
rule. The pose is the one the evaluation trusts (the simulator's true pose, or a ground truth
when one was recorded); the odometry columns give the drift ``run`` and ``record_run`` print
(``nan`` where the run has none: a live run without ground truth). Files of the older format,
without the odometry columns, are read too (drift unknown, ``-``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.sim.closed_loop import CaseResult, CaseSummary

CSV_HEADER = (
    "case",
    "t",
    "x",
    "y",
    "theta",
    "x_d",
    "y_d",
    "theta_d",
    "omega_1",
    "omega_2",
    "omega_3",
    "x_odom",
    "y_odom",
    "theta_odom",
)
# The format before the odometry columns (older CSVs have no drift: shown as "-" only there).
LEGACY_CSV_HEADER = CSV_HEADER[:11]
CSV_WHEELS = 3  # the CSV's wheel columns (the paper's base); more wheels are cut to three
# A reference that moves less than this over a case is a point goal, not a trajectory.
STILL_REFERENCE_M = 1e-9


class RunFileError(ValueError):
    """A run CSV that cannot be read: wrong header, a bad number, time going backwards."""


@dataclass(frozen=True)
class Run:
    """One run: a label (the file name), its cases, and whether it tracked a trajectory."""

    label: str
    cases: tuple[CaseResult, ...]
    is_trajectory: bool

    def summaries(self) -> list[CaseSummary]:
        return [c.summary(self.is_trajectory) for c in self.cases]


def case_rows(case: CaseResult) -> list[list[str]]:
    """The CSV rows of one case (the format ``omni-base-sim run --csv`` writes)."""
    rows = []
    for i in range(len(case.t_s)):
        rows.append(
            [
                str(case.case),
                f"{case.t_s[i]:.6f}",
                *(f"{v:.9g}" for v in case.pose[i]),
                *(f"{v:.9g}" for v in case.reference[i]),
                *(f"{v:.9g}" for v in case.wheel_speeds_rad_s[i][:CSV_WHEELS]),
                *(f"{v:.9g}" for v in case.measured[i]),
            ]
        )
    return rows


def write_run_csv(path: str | Path, cases: Sequence[CaseResult]) -> None:
    """One row per sample, SI units, header ``CSV_HEADER``."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_HEADER)
        for case in cases:
            writer.writerows(case_rows(case))


def is_trajectory(cases: Sequence[CaseResult]) -> bool:
    """A run tracked a trajectory when some case's reference moved (a goal's stays put)."""
    return any(
        float(np.ptp(c.reference[:, :2], axis=0).max()) > STILL_REFERENCE_M
        or float(np.ptp(np.unwrap(c.reference[:, 2]))) > STILL_REFERENCE_M
        for c in cases
        if len(c.t_s)
    )


def read_run_csv(path: str | Path) -> Run:
    """Read a run CSV into its cases; a malformed file raises ``RunFileError`` naming the line."""
    path = Path(path)
    by_case: dict[int, list[list[float]]] = {}
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        columns = None if header is None else tuple(h.strip() for h in header)
        if columns not in (CSV_HEADER, LEGACY_CSV_HEADER):
            raise RunFileError(f"{path}: header is not {','.join(CSV_HEADER)}")
        # Every column but the odometry must be a finite number; the odometry may be nan.
        n_required = len(LEGACY_CSV_HEADER) - 1
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(columns):
                raise RunFileError(f"{path}:{line_no}: {len(row)} fields, expected {len(columns)}")
            try:
                case = int(row[0])
                values = [float(v) for v in row[1:]]
            except ValueError:
                raise RunFileError(f"{path}:{line_no}: not a number in {row}") from None
            if not all(math.isfinite(v) for v in values[:n_required]) or any(
                math.isinf(v) for v in values[n_required:]
            ):
                raise RunFileError(f"{path}:{line_no}: non-finite value in {row}")
            samples = by_case.setdefault(case, [])
            if samples and values[0] < samples[-1][0]:
                raise RunFileError(f"{path}:{line_no}: time goes backwards in case {case}")
            samples.append(values)
    if not by_case:
        raise RunFileError(f"{path}: no samples")
    cases = []
    for case, samples in sorted(by_case.items()):
        data = np.asarray(samples, dtype=float)
        pose, reference = data[:, 1:4].copy(), data[:, 4:7].copy()
        pose[:, 2], reference[:, 2] = wrap_angles(pose[:, 2]), wrap_angles(reference[:, 2])
        # The older format holds no odometry: drift unknown.
        has_odometry = data.shape[1] > 10
        odometry = data[:, 10:13].copy() if has_odometry else np.full_like(pose, np.nan)
        cases.append(
            CaseResult(
                case,
                data[:, 0].copy(),
                pose,
                odometry,
                reference,
                data[:, 7:10].copy(),
            )
        )
    return Run(path.name, tuple(cases), is_trajectory(cases))


def format_summary(title: str, summaries: Sequence[CaseSummary]) -> str:
    """The simulator's table of case summaries (``omni-base-sim run``, ``report``)."""
    lines = [
        title,
        f"{'case':>4}  {'final pos err [m]':>17}  {'final head err [deg]':>20}  "
        f"{'1% band [s]':>11}  {'track RMS [m]':>13}  {'odom drift [m]':>14}",
    ]
    for s in summaries:
        band = "never" if math.isnan(s.time_to_band_s) else f"{s.time_to_band_s:.3f}"
        rms = "-" if math.isnan(s.tracking_rms_m) else f"{s.tracking_rms_m:.3g}"
        drift = "-" if math.isnan(s.odometry_drift_m) else f"{s.odometry_drift_m:.3g}"
        lines.append(
            f"{s.case:>4}  {s.final_position_error_m:>17.3g}  "
            f"{math.degrees(s.final_heading_error_rad):>20.3g}  {band:>11}  {rms:>13}  "
            f"{drift:>14}"
        )
    return "\n".join(lines)


def format_run(run: Run) -> str:
    """The simulator's summary table for a run."""
    kind = "trajectory (law 18)" if run.is_trajectory else "point goal(s)"
    return format_summary(f"{run.label}: {len(run.cases)} case(s), {kind}", run.summaries())


def comparison_lines(run: Run, other: Run) -> list[str]:
    """Side-by-side figures of two single-case runs: the other's metric over this run's."""
    if len(run.cases) != 1 or len(other.cases) != 1:
        return [f"(ratios need one case each: {len(run.cases)} and {len(other.cases)} cases)"]
    a, b = run.summaries()[0], other.summaries()[0]
    lines = [f"{other.label} / {run.label}:"]
    # In the units of the table above them (heading in degrees).
    pairs = [
        ("final position err [m]", a.final_position_error_m, b.final_position_error_m),
        (
            "final head err [deg]",
            math.degrees(a.final_heading_error_rad),
            math.degrees(b.final_heading_error_rad),
        ),
    ]
    if run.is_trajectory and other.is_trajectory:
        pairs.append(("track RMS [m]", a.tracking_rms_m, b.tracking_rms_m))
    for name, x, y in pairs:
        ratio = y / x if x > 0.0 else math.inf if y > 0.0 else 1.0
        lines.append(f"  {name:>22}: {y:.3g} / {x:.3g} = {ratio:.3g}")
    return lines


def plot_report(path: str | Path, runs: Sequence[Run]) -> None:
    """A paper-style figure, one row per run: path vs reference, errors, wheel speeds."""
    from omni_base.tools.plotting import plot_runs

    plot_runs(
        str(path),
        [(r.label, r.cases, not r.is_trajectory) for r in runs],
        " vs ".join(r.label for r in runs),
    )
