"""Calibration of the wheel radius R and the centre-to-wheel distance L (and of reversed wheels).

Two ways, both ending in a params snippet to paste into the YAML's ``/**`` section:

1. **From a run with ground truth** (the simulator's ``~/ground_truth``, or an external tracker):
   samples of the true pose and of the wheel angles (``joint_states``, motor sign). Over each
   interval the rim travel of wheel i is row i of P(θ) (eq. 6) times the true displacement,

       s_i·R·Δφ_i = −sin(θ+α_i)·Δx + cos(θ+α_i)·Δy + L·Δθ,

   which is linear in a_i = s_i/R and b_i = s_i·L/R:  Δφ_i = a_i·d_i + b_i·Δθ, with d_i the
   displacement along the wheel's drive direction. A least-squares fit per wheel gives each
   wheel's sign (the sign of a_i: a wheel whose fitted sign differs from ``wheel_signs`` is
   reversed) and its own R and L; one fit over all wheels, signs fixed, gives the R and L to use.
   The run must both translate and rotate (the routine below does), else L or R is not
   identifiable and the fit says so.

   Slip makes the ground move less than the wheel turns, so the fitted R is the *effective*
   rolling radius, which is the one odometry needs; L is unaffected by slip that is equal on
   all wheels (it is a ratio of rim travels).

2. **With a tape measure** (no tracker): the routine spins N turns in place and drives 1 m along
   x and along y; the person measures how far it really turned and went. Distances scale with
   R, a turn with R/L:  R = R_cfg·measured/odometry (mean of the drives),
   L = L_cfg·(R/R_cfg)·(odometry turn / measured turn).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.odometry import WheelOdometry
from omni_base.sim.simulation import PlantConfig, make_plant

DEFAULT_WINDOW_S = 0.2  # intervals of the fit: long against encoder steps, short against turns
# A fit is refused when its regressors are this close to collinear (no rotation, no translation)
# or when the run moved too little for encoder steps and tracker noise to average out.
MAX_CONDITION = 1e4
MIN_TRANSLATION_M = 0.2
MIN_ROTATION_RAD = math.pi


class CalibrationError(ValueError):
    """The samples cannot determine R and L (no rotation, no translation, a dead encoder)."""


# --- samples ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CalibrationSamples:
    """Time (s), true pose (m, m, rad; N×3) and wheel angles (rad, motor sign; N×n_wheels)."""

    t_s: np.ndarray
    pose: np.ndarray
    wheel_angles_rad: np.ndarray

    def __post_init__(self) -> None:
        t, pose, wheels = (
            np.asarray(a, dtype=float) for a in (self.t_s, self.pose, self.wheel_angles_rad)
        )
        if t.ndim != 1 or pose.shape != (len(t), 3) or wheels.ndim != 2 or len(wheels) != len(t):
            raise ValueError(
                f"samples need N times, N×3 poses and N×n wheel angles, got {t.shape}, "
                f"{pose.shape}, {wheels.shape}"
            )
        if not (np.isfinite(t).all() and np.isfinite(pose).all() and np.isfinite(wheels).all()):
            raise ValueError("samples must be finite")
        if len(t) > 1 and np.any(np.diff(t) < 0.0):
            raise ValueError("sample times must not decrease")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "wheel_angles_rad", wheels)

    @property
    def n_wheels(self) -> int:
        return int(self.wheel_angles_rad.shape[1])


def samples_header(n_wheels: int) -> tuple[str, ...]:
    return ("t", "x", "y", "theta", *(f"phi_{i + 1}" for i in range(n_wheels)))


def write_samples_csv(path: str | Path, samples: CalibrationSamples) -> None:
    """t, x, y, theta (the ground truth), phi_1..phi_n (wheel angles, rad)."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(samples_header(samples.n_wheels))
        for t, pose, wheels in zip(samples.t_s, samples.pose, samples.wheel_angles_rad):
            writer.writerow(
                [f"{t:.6f}", *(f"{v:.9g}" for v in pose), *(f"{v:.9g}" for v in wheels)]
            )


def read_samples_csv(path: str | Path) -> CalibrationSamples:
    """The file ``write_samples_csv`` writes (``record_run`` and ``calibrate`` write it live)."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = tuple(h.strip() for h in next(reader, ()))
        n = len(header) - 4
        if n < 3 or header != samples_header(n):
            raise CalibrationError(f"{path}: header is not t,x,y,theta,phi_1..phi_n (n >= 3)")
        rows = []
        for line_no, row in enumerate(reader, start=2):
            if not row:
                continue
            try:
                values = [float(v) for v in row]
            except ValueError:
                raise CalibrationError(f"{path}:{line_no}: not a number in {row}") from None
            if len(values) != len(header):
                raise CalibrationError(
                    f"{path}:{line_no}: {len(values)} fields, expected {len(header)}"
                )
            rows.append(values)
    if len(rows) < 2:
        raise CalibrationError(f"{path}: fewer than two samples")
    data = np.asarray(rows)
    try:
        return CalibrationSamples(data[:, 0], data[:, 1:4], data[:, 4:])
    except ValueError as exc:
        raise CalibrationError(f"{path}: {exc}") from None


def configured_geometry(params_path: str | None) -> BaseGeometry:
    """The geometry the nodes would use: a params file's ``/**`` section over the defaults."""
    # Imported here: the parameter table lives with the nodes; the fit itself needs only numbers.
    from omni_base.nodes.plumbing.parameter_spec import (
        SHARED_PARAMS,
        defaults,
        geometry_from_values,
    )
    from omni_base.nodes.plumbing.params_file import WILDCARD, load, node_parameters

    values = dict(defaults(SHARED_PARAMS))
    if params_path is not None:
        values.update(node_parameters(load(params_path), WILDCARD))
    return geometry_from_values(values)


# --- the least-squares fit ----------------------------------------------------------------------
@dataclass(frozen=True)
class Calibration:
    """Fitted geometry: the R and L to configure, the per-wheel values and the wheel signs."""

    wheel_radius_m: float
    base_radius_m: float
    wheel_signs: tuple[int, ...]
    reversed_wheels: tuple[int, ...]  # 0-based indices whose fitted sign differs from the config
    per_wheel_radius_m: tuple[float, ...]  # each wheel fitted alone (empty for the tape)
    per_wheel_base_radius_m: tuple[float, ...]  # a worn or odd wheel stands out here
    residual_rms_rad: float  # wheel-angle residual of the common fit, per interval; NaN: tape
    n_intervals: int  # intervals fitted (the tape: its three motions)
    method: str

    def geometry(self, configured: BaseGeometry) -> BaseGeometry:
        """The configured layout (wheel angles) with the fitted R, L and signs."""
        return replace(
            configured,
            wheel_radius_m=self.wheel_radius_m,
            base_radius_m=self.base_radius_m,
            wheel_signs=self.wheel_signs,
        )


def _window_indices(t_s: np.ndarray, window_s: float) -> np.ndarray:
    """Indices of samples at least ``window_s`` apart (the first and the last kept)."""
    keep = [0]
    for i in range(1, len(t_s)):
        if t_s[i] - t_s[keep[-1]] >= window_s:
            keep.append(i)
    if keep[-1] != len(t_s) - 1:
        keep.append(len(t_s) - 1)
    return np.asarray(keep)


def fit_geometry(
    samples: CalibrationSamples,
    configured: BaseGeometry,
    window_s: float = DEFAULT_WINDOW_S,
) -> Calibration:
    """Least-squares R, L and wheel signs from true poses and wheel angles (module docstring)."""
    if samples.n_wheels != configured.n_wheels:
        raise CalibrationError(
            f"samples have {samples.n_wheels} wheels, the configuration {configured.n_wheels}"
        )
    if not (math.isfinite(window_s) and window_s >= 0.0):
        raise ValueError(f"window_s must be finite and >= 0, got {window_s!r}")
    idx = _window_indices(samples.t_s, window_s)
    pose, phi = samples.pose[idx], samples.wheel_angles_rad[idx]
    if len(idx) < 3:
        raise CalibrationError(f"{len(idx)} samples {window_s} s apart; need a longer run")
    dx, dy = np.diff(pose[:, 0]), np.diff(pose[:, 1])
    dtheta = wrap_angles(np.diff(pose[:, 2]))
    mid = pose[:-1, 2] + 0.5 * dtheta
    travelled, turned = float(np.hypot(dx, dy).sum()), float(np.abs(dtheta).sum())
    if travelled < MIN_TRANSLATION_M:
        raise CalibrationError(
            f"the base translated {travelled:.3f} m < {MIN_TRANSLATION_M} m: drive along x and y"
        )
    if turned < MIN_ROTATION_RAD:
        raise CalibrationError(
            f"the base turned {math.degrees(turned):.0f}° < {math.degrees(MIN_ROTATION_RAD):.0f}°:"
            " L needs a spin in place"
        )
    dphi = np.diff(phi, axis=0)
    n = configured.n_wheels
    along = []  # d_i: displacement along wheel i's drive direction D_i(θ), eq. (6)
    signs, radii, bases = [], [], []
    for i, alpha in enumerate(configured.wheel_angles_rad):
        d = -np.sin(mid + alpha) * dx + np.cos(mid + alpha) * dy
        along.append(d)
        if not np.any(dphi[:, i]):
            raise CalibrationError(f"wheel {i + 1} never turned (encoder or motor dead?)")
        a, b = _solve(np.column_stack((d, dtheta)), dphi[:, i], f"wheel {i + 1}")
        if a == 0.0:
            raise CalibrationError(f"wheel {i + 1}: its angle does not follow the motion")
        signs.append(1 if a > 0.0 else -1)
        radii.append(1.0 / abs(a))
        bases.append(b / a)
    # One fit for all wheels, signs fixed: s_i·Δφ_i = (1/R)·d_i + (L/R)·Δθ.
    matrix = np.column_stack((np.concatenate(along), np.tile(dtheta, n)))
    target = np.concatenate([signs[i] * dphi[:, i] for i in range(n)])
    u, v = _solve(matrix, target, "all wheels")
    if u <= 0.0 or v <= 0.0:
        raise CalibrationError(f"the common fit gives 1/R = {u:.4g}, L/R = {v:.4g}: not a base")
    residual = target - matrix @ np.array([u, v])
    reversed_wheels = tuple(i for i in range(n) if signs[i] != configured.wheel_signs[i])
    return Calibration(
        wheel_radius_m=float(1.0 / u),
        base_radius_m=float(v / u),
        wheel_signs=tuple(signs),
        reversed_wheels=reversed_wheels,
        per_wheel_radius_m=tuple(float(r) for r in radii),
        per_wheel_base_radius_m=tuple(float(b) for b in bases),
        residual_rms_rad=float(np.sqrt(np.mean(residual**2))),
        n_intervals=len(dtheta),
        method=f"least squares on ground truth, {len(dtheta)} intervals of {window_s:g} s",
    )


def _solve(matrix: np.ndarray, target: np.ndarray, what: str) -> tuple[float, float]:
    norms = np.linalg.norm(matrix, axis=0)
    if norms[0] == 0.0:
        raise CalibrationError(f"{what}: the base never translated; drive along x and y")
    if norms[1] == 0.0:
        raise CalibrationError(f"{what}: the base never rotated; L needs a spin in place")
    scaled = matrix / norms
    condition = np.linalg.cond(scaled)
    if not condition < MAX_CONDITION:
        raise CalibrationError(
            f"{what}: rotation and translation always came together (condition {condition:.3g});"
            " spin in place and drive straight, separately"
        )
    solution = np.linalg.lstsq(scaled, target, rcond=None)[0] / norms
    return float(solution[0]), float(solution[1])


# --- the guided routine and the tape measure ----------------------------------------------------
class RoutineSegment(NamedTuple):
    """Hold a body twist (m/s, m/s, rad/s) for a duration (s); ``name`` says what to measure."""

    name: str
    body_twist: Velocity2D
    duration_s: float


@dataclass(frozen=True)
class Routine:
    """Spin ``turns`` in place, drive ``distance_m`` along body x, then along body y; pauses
    between, so each motion ends at rest (motor lag) before it is measured."""

    turns: float = 2.0
    distance_m: float = 1.0
    speed_m_s: float = 0.2
    spin_rate_rad_s: float = 1.0
    pause_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("turns", "distance_m", "speed_m_s", "spin_rate_rad_s", "pause_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")

    def segments(self) -> tuple[RoutineSegment, ...]:
        still = Velocity2D(0.0, 0.0, 0.0)
        pause = RoutineSegment("pause", still, self.pause_s)
        return (
            pause,
            RoutineSegment(
                "spin",
                Velocity2D(0.0, 0.0, self.spin_rate_rad_s),
                2.0 * math.pi * self.turns / self.spin_rate_rad_s,
            ),
            pause,
            RoutineSegment(
                "x", Velocity2D(self.speed_m_s, 0.0, 0.0), self.distance_m / self.speed_m_s
            ),
            pause,
            RoutineSegment(
                "y", Velocity2D(0.0, self.speed_m_s, 0.0), self.distance_m / self.speed_m_s
            ),
            pause,
        )


@dataclass(frozen=True)
class TapeMeasurements:
    """What odometry reported and what the person measured, per motion of the routine.

    spin: heading change (rad, unwrapped: 2 turns = 4π); x, y: distance driven (m).
    """

    spin_odometry_rad: float
    spin_measured_rad: float
    x_odometry_m: float
    x_measured_m: float
    y_odometry_m: float
    y_measured_m: float


def estimate_from_tape(configured: BaseGeometry, tape: TapeMeasurements) -> Calibration:
    """R from the two drives, L from the spin (module docstring); signs are kept as configured."""
    for name, value in asdict(tape).items():
        if not (math.isfinite(value) and value > 0.0):
            raise CalibrationError(f"{name} must be a finite number > 0, got {value!r}")
    scale_x = tape.x_measured_m / tape.x_odometry_m
    scale_y = tape.y_measured_m / tape.y_odometry_m
    scale = 0.5 * (scale_x + scale_y)
    radius = configured.wheel_radius_m * scale
    base = configured.base_radius_m * scale * tape.spin_odometry_rad / tape.spin_measured_rad
    return Calibration(
        wheel_radius_m=radius,
        base_radius_m=base,
        wheel_signs=configured.wheel_signs,
        reversed_wheels=(),
        per_wheel_radius_m=(),
        per_wheel_base_radius_m=(),
        residual_rms_rad=math.nan,
        n_intervals=3,
        method=f"tape measure (R {configured.wheel_radius_m * scale_x:.6g} m from the x drive, "
        f"{configured.wheel_radius_m * scale_y:.6g} m from the y drive)",
    )


def params_snippet(calibration: Calibration, configured: BaseGeometry) -> str:
    """YAML to paste into the params file's ``/**`` section, with what changed as comments."""
    lines = [
        f"# omni_base calibration: {calibration.method}",
        f"# was R = {configured.wheel_radius_m:.6g} m, L = {configured.base_radius_m:.6g} m, "
        f"wheel_signs = {list(configured.wheel_signs)}",
    ]
    if calibration.per_wheel_base_radius_m:
        for i, (r, b) in enumerate(
            zip(calibration.per_wheel_radius_m, calibration.per_wheel_base_radius_m)
        ):
            lines.append(f"# wheel {i + 1} alone: R = {r:.6g} m, L = {b:.6g} m")
    if not math.isnan(calibration.residual_rms_rad):
        lines.append(f"# residual {calibration.residual_rms_rad:.3g} rad per interval")
    for i in calibration.reversed_wheels:
        lines.append(
            f"# WHEEL {i + 1} IS REVERSED: its encoder turns against wheel_signs[{i}] = "
            f"{configured.wheel_signs[i]}; fix the wiring or keep the sign below"
        )
    lines += [
        "/**:",
        "  ros__parameters:",
        f"    wheel_radius_m: {calibration.wheel_radius_m:.6g}",
        f"    base_radius_m: {calibration.base_radius_m:.6g}",
        f"    wheel_signs: [{', '.join(str(s) for s in calibration.wheel_signs)}]",
    ]
    return "\n".join(lines) + "\n"


# --- the routine in the simulator ---------------------------------------------------------------
@dataclass(frozen=True)
class RoutineRun:
    """A simulated routine: ground-truth samples, and per measured motion the odometry and the
    true change (what a tape measure would give)."""

    samples: CalibrationSamples
    tape: TapeMeasurements


def simulate_routine(
    routine: Routine,
    true_geometry: BaseGeometry,
    configured: BaseGeometry,
    plant: str = "realistic",
    plant_config: PlantConfig | None = None,
    rate_hz: float = 50.0,
) -> RoutineRun:
    """Drive the routine open loop, as ``calibrate`` does through cmd_vel: wheel speeds from the
    configured geometry, a plant built to ``true_geometry``, odometry at the configured one."""
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate must be a positive number of Hz, got {rate_hz!r}")
    sim = make_plant(plant, true_geometry, Pose2D(0.0, 0.0, 0.0), plant_config)
    encoder = sim.config.encoder if plant != "ideal" else sim.encoder
    odometry = WheelOdometry(configured, encoder)
    dt = 1.0 / rate_hz
    t = 0.0
    times, poses, angles = [], [], []

    def record() -> None:
        estimate = odometry.update(t, sim.encoder_counts)
        times.append(t)
        poses.append(tuple(sim.pose))
        angles.append(estimate.wheel_angles_rad)

    record()
    segments = routine.segments()
    # (odometry, true) pose at the start of every segment, and at the end.
    snapshots = [(odometry.pose_unwrapped, sim.pose)]
    for segment in segments:
        speeds = configured.wheel_speeds_from_body(*segment.body_twist)
        for _ in range(round(segment.duration_s * rate_hz)):
            sim.step(speeds, dt)
            t += dt
            record()
        snapshots.append((odometry.pose_unwrapped, sim.pose))

    def change(name: str) -> tuple[float, float, float, float]:
        """Distance and turn of a motion, odometry and true, measured after the next pause."""
        k = next(i for i, s in enumerate(segments) if s.name == name)
        (o0, t0), (o1, t1) = snapshots[k], snapshots[min(k + 2, len(segments))]
        return (
            math.hypot(o1.x - o0.x, o1.y - o0.y),
            math.hypot(t1.x - t0.x, t1.y - t0.y),
            o1.theta - o0.theta,
            t1.theta - t0.theta,
        )

    spin, along_x, along_y = change("spin"), change("x"), change("y")
    tape = TapeMeasurements(
        spin_odometry_rad=spin[2],
        spin_measured_rad=spin[3],
        x_odometry_m=along_x[0],
        x_measured_m=along_x[1],
        y_odometry_m=along_y[0],
        y_measured_m=along_y[1],
    )
    samples = CalibrationSamples(np.asarray(times), np.asarray(poses), np.asarray(angles))
    return RoutineRun(samples, tape)


@dataclass(frozen=True)
class StudyResult:
    """The simulated check of the calibration: estimates and tracking before and after."""

    true_geometry: BaseGeometry
    configured: BaseGeometry
    fit: Calibration
    tape: Calibration
    rms_before_m: float
    rms_after_m: float
    scenario: str
    mean_slip: float  # E[slip] of the plant: the fitted R is the rolling radius R·(1 − E[slip])

    @property
    def effective_radius_m(self) -> float:
        return self.true_geometry.wheel_radius_m * (1.0 - self.mean_slip)

    @property
    def rms_ratio(self) -> float:
        return self.rms_before_m / self.rms_after_m

    def lines(self) -> list[str]:
        g, c = self.true_geometry, self.configured

        def pct(value: float, true: float) -> str:
            return f"{100.0 * (value - true) / true:+.2f} %"

        return [
            f"plant R = {g.wheel_radius_m:.6g} m, L = {g.base_radius_m:.6g} m; configured "
            f"R = {c.wheel_radius_m:.6g} m, L = {c.base_radius_m:.6g} m",
            f"ground-truth fit: R = {self.fit.wheel_radius_m:.6g} m "
            f"({pct(self.fit.wheel_radius_m, g.wheel_radius_m)}), "
            f"L = {self.fit.base_radius_m:.6g} m ({pct(self.fit.base_radius_m, g.base_radius_m)}),"
            f" reversed wheels: {[i + 1 for i in self.fit.reversed_wheels] or 'none'}",
            f"tape measure:     R = {self.tape.wheel_radius_m:.6g} m "
            f"({pct(self.tape.wheel_radius_m, g.wheel_radius_m)}), "
            f"L = {self.tape.base_radius_m:.6g} m "
            f"({pct(self.tape.base_radius_m, g.base_radius_m)})",
            f"effective rolling radius R·(1 − E[slip]) = {self.effective_radius_m:.6g} m: fit "
            f"{pct(self.fit.wheel_radius_m, self.effective_radius_m)}, tape "
            f"{pct(self.tape.wheel_radius_m, self.effective_radius_m)}",
            f"{self.scenario} ground-truth tracking RMS: {1e3 * self.rms_before_m:.3f} mm before, "
            f"{1e3 * self.rms_after_m:.3f} mm after the ground-truth fit: "
            f"{self.rms_ratio:.2f}x better",
        ]


def simulated_study(
    true_geometry: BaseGeometry,
    configured: BaseGeometry,
    plant_config: PlantConfig | None = None,
    rate_hz: float = 50.0,
    scenario: str = "exp-6.3",
    routine: Routine | None = None,
) -> StudyResult:
    """Calibrate a mis-configured simulated base, then run ``scenario`` before and after."""
    from omni_base.sim.closed_loop import run_scenario
    from omni_base.sim.scenarios import SCENARIOS

    run = simulate_routine(
        routine or Routine(), true_geometry, configured, "realistic", plant_config, rate_hz
    )
    fit = fit_geometry(run.samples, configured)
    tape = estimate_from_tape(configured, run.tape)
    common = dict(plant="realistic", plant_config=plant_config, rate_hz=rate_hz)
    before, after = (
        run_scenario(SCENARIOS[scenario], geometry, plant_geometry=true_geometry, **common)[0]
        for geometry in (configured, fit.geometry(configured))
    )
    return StudyResult(
        true_geometry,
        configured,
        fit,
        tape,
        before.summary(True).tracking_rms_m,
        after.summary(True).tracking_rms_m,
        scenario,
        mean_slip(plant_config or PlantConfig()),
    )


def mean_slip(config: PlantConfig) -> float:
    """E[slip] of ``RealisticPlant``: the mean of ``|N(0, slip_std)|``, slip_std·√(2/π)."""
    return config.slip_std * math.sqrt(2.0 / math.pi)


# --- the guided routine on a live base (``ros2 run omni_base calibrate``) -----------------------
_DISTANCE_UNITS = {"": 1.0, "m": 1.0, "cm": 0.01, "mm": 0.001}
_TURN_UNITS = {"": 2.0 * math.pi, "turn": 2.0 * math.pi, "turns": 2.0 * math.pi}
_TURN_UNITS |= {"deg": math.pi / 180.0, "°": math.pi / 180.0, "rad": 1.0}


def parse_measurement(text: str, kind: str) -> float:
    """What a person types: a distance ("1.03", "103 cm", "1030 mm"; metres by default) or a
    turn ("1.95", "1.95 turns", "702 deg", "12.25 rad"; turns by default), in SI (m or rad)."""
    units = {"distance": _DISTANCE_UNITS, "turn": _TURN_UNITS}.get(kind)
    if units is None:
        raise ValueError(f"kind must be distance or turn, got {kind!r}")
    stripped = text.strip().lower()
    number = stripped.rstrip("abcdefghijklmnopqrstuvwxyz°").strip()
    unit = stripped[len(number) :].strip()
    if unit not in units:
        raise ValueError(f"unknown unit {unit!r} for a {kind}; use one of {sorted(units)}")
    try:
        value = float(number)
    except ValueError:
        raise ValueError(f"not a number: {text.strip()!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"a measured {kind} must be > 0, got {text.strip()!r}")
    return value * units[unit]


def motion_change(
    times_s: Sequence[float], poses: Sequence[Pose2D], start_s: float, end_s: float
) -> tuple[float, float]:
    """(straight-line distance m, heading change rad, unwrapped) of a pose series between two
    times, from the last samples at or before each (the odometry's view of one motion)."""
    t = np.asarray(times_s, dtype=float)
    if len(t) == 0:
        raise CalibrationError("no odometry recorded")
    data = np.asarray(poses, dtype=float)
    i0 = max(int(np.searchsorted(t, start_s, side="right")) - 1, 0)
    i1 = max(int(np.searchsorted(t, end_s, side="right")) - 1, 0)
    heading = np.unwrap(data[i0 : i1 + 1, 2]) if i1 >= i0 else np.zeros(1)
    distance = math.hypot(data[i1, 0] - data[i0, 0], data[i1, 1] - data[i0, 1])
    return distance, float(heading[-1] - heading[0])
