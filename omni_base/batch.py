"""N closed-loop runs advanced together as numpy arrays: gain sweeps and Monte Carlo.

The same laws and plants as ``omni_base.closed_loop`` (``PoseController`` with law (15), (16) or
(18); the ideal, realistic and dynamic plants; odometry from the encoder counts for the latter
two), but one numpy operation per quantity and step for all runs, so a thousand runs cost little
more than one. Each run has its own gains (K_p, K_I per axis), goal and plant parameters; the
controller and the odometry keep the nominal geometry, so a perturbed plant is a base whose real
wheel radius or mass differs from what its software assumes.

With noise off a batch equals ``closed_loop.run_case`` run by run (to 1e-9, tested); with noise
(the realistic plant's ripple and slip) the batch draws its own random numbers, so runs agree in
distribution, not sample by sample (tested on the statistics of 200 seeds).

A batch keeps no time series: per run it accumulates the figures of ``CaseSummary`` (final
errors, time to enter and stay in the 1 % band, tracking RMS over the second half, odometry drift)
plus the overshoot, so memory stays O(runs) for any duration.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.closed_loop import BAND_FLOOR_M, BAND_FLOOR_RAD, BAND_FRACTION
from omni_base.control import ControllerConfig
from omni_base.dynamics import (
    PHYSICAL_PARAMETERS,
    ArrayVelocityLoop,
    DynamicPlantConfig,
    DynamicsCore,
)
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.scenarios import Scenario
from omni_base.simulation import PLANT_KINDS, REST_SPEED_RAD_S, PlantConfig
from omni_base.trajectory import Trajectory

_NOISE_BLOCK_STEPS = 256
_PI = math.pi
# Parameters --perturb varies, per plant kind (geometry of the plant only: the software keeps
# the nominal one).
GEOMETRY_PERTURBED = ("wheel_radius_m", "base_radius_m")
PERTURBED: dict[str, tuple[str, ...]] = {
    "ideal": GEOMETRY_PERTURBED,
    "realistic": (*GEOMETRY_PERTURBED, "motor_time_constant_s"),
    "dynamic": (*GEOMETRY_PERTURBED, *PHYSICAL_PARAMETERS),
}

ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class BatchResult:
    """Per-run figures (arrays of length runs), as ``CaseSummary`` plus overshoot."""

    final_position_error_m: np.ndarray
    final_heading_error_rad: np.ndarray
    initial_position_error_m: np.ndarray
    time_to_band_s: np.ndarray  # NaN: never stays inside the 1 % band
    tracking_rms_m: np.ndarray  # NaN for point goals
    odometry_drift_m: np.ndarray
    overshoot_fraction: np.ndarray  # furthest travel past the goal along the initial error / |e0|
    final_pose: np.ndarray  # true pose at the last sample, runs×3 (heading unwrapped)

    @property
    def runs(self) -> int:
        return len(self.final_position_error_m)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap into (−π, π] exactly as ``angles.wrap_angle`` does for values already inside."""
    out = np.remainder(a + _PI, 2.0 * _PI) - _PI
    out[out == -_PI] = _PI
    inside = (a > -_PI) & (a <= _PI)
    return np.where(inside, a, out)


class _Controller:
    """``PoseController.step`` for many runs: per-run gains and goals, one trajectory or none."""

    def __init__(
        self,
        geometry: BaseGeometry,
        config: ControllerConfig,
        kp: np.ndarray,
        ki: np.ndarray,
        goals: np.ndarray | None,
        trajectory: Trajectory | None,
    ) -> None:
        runs = kp.shape[0]
        self.rows = [tuple(float(v) for v in r) for r in geometry._motor_rows]
        self.kp = [kp[:, k].copy() for k in range(3)]
        self.ki = [ki[:, k].copy() for k in range(3)]
        self.limits = config.integral_limit
        self.saturation = config.saturation
        self.max_speed = config.max_wheel_speed_rad_s
        self.saturated_law = config.law == "saturated" and trajectory is None
        self.goals = None if goals is None else [goals[:, k].copy() for k in range(3)]
        self.trajectory = trajectory
        self.integral = [np.zeros(runs) for _ in range(3)]
        self.last_error = [np.zeros(runs) for _ in range(3)]
        self.limited = np.zeros(runs, dtype=bool)
        self.last_t: float | None = None

    def _speeds(
        self, heading: np.ndarray, ux: np.ndarray, uy: np.ndarray, ut: np.ndarray
    ) -> list[np.ndarray]:
        c, s = np.cos(heading), np.sin(heading)
        vx = c * ux + s * uy
        vy = c * uy - s * ux
        return [a * vx + b * vy + w * ut for a, b, w in self.rows]

    def step(
        self, x: np.ndarray, y: np.ndarray, theta: np.ndarray, t_s: float, hold_s: float
    ) -> tuple[list[np.ndarray], tuple]:
        if self.trajectory is not None:
            (xd, yd, thd), (ffx, ffy, fft) = self.trajectory.sample(t_s)
        else:
            xd, yd, thd = self.goals
            ffx = ffy = fft = 0.0
        dt = 0.0 if self.last_t is None else t_s - self.last_t
        self.last_t = t_s
        ex, ey, et = x - xd, y - yd, _wrap(theta - thd)
        if dt > 0.0 and not self.saturated_law:
            keep = ~self.limited
            half_dt = 0.5 * dt
            for k, e in enumerate((ex, ey, et)):
                lim = self.limits[k]
                updated = np.clip(self.integral[k] + (self.last_error[k] + e) * half_dt, -lim, lim)
                self.integral[k] = np.where(keep, updated, self.integral[k])
        self.last_error = [ex, ey, et]
        if self.saturated_law:
            sx, sy, st = self.saturation
            ux = -self.kp[0] * np.clip(ex, -sx, sx)
            uy = -self.kp[1] * np.clip(ey, -sy, sy)
            ut = -self.kp[2] * np.clip(et, -st, st)
        else:
            ux = ffx - self.kp[0] * ex - self.ki[0] * self.integral[0]
            uy = ffy - self.kp[1] * ey - self.ki[1] * self.integral[1]
            ut = fft - self.kp[2] * et - self.ki[2] * self.integral[2]
        half_hold = 0.5 * hold_s
        speeds = self._speeds(theta + ut * half_hold, ux, uy, ut)
        max_speed = self.max_speed
        if max_speed != math.inf:
            peak = np.maximum.reduce([np.abs(w) for w in speeds])
            over = peak > max_speed
            if over.any():
                factor = np.where(over, max_speed / np.where(over, peak, 1.0), 1.0)
                again = self._speeds(theta + factor * ut * half_hold, ux, uy, ut)
                peak2 = np.maximum.reduce([np.abs(w) for w in again])
                scale = np.where(over & (peak2 > max_speed), max_speed / peak2, 1.0)
                speeds = [np.where(over, w2 * scale, w) for w, w2 in zip(speeds, again)]
                self.limited = scale < 1.0
            else:
                self.limited = np.zeros_like(over)
        return speeds, (xd, yd, thd)


def _arc(
    x: np.ndarray, y: np.ndarray, theta: np.ndarray, dx: np.ndarray, dy: np.ndarray, dth: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``integrate_body_twist`` for a body displacement (a twist held for 1 s), on arrays."""
    half = 0.5 * dth
    small = np.abs(half) < 1e-4
    safe = np.where(small, 1.0, half)
    scale = np.where(small, 1.0 - half * half / 6.0, np.sin(safe) / safe)
    heading = theta + half
    c, s = np.cos(heading), np.sin(heading)
    dx_b, dy_b = dx * scale, dy * scale
    return x + c * dx_b - s * dy_b, y + s * dx_b + c * dy_b, theta + dth


def _columns(geometries: Sequence[BaseGeometry]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per wheel j: the body twist of 1 rad/s on wheel j alone, one value per run."""
    n = geometries[0].n_wheels
    per_run = []
    for g in geometries:
        cols = []
        for j in range(n):
            unit = [0.0] * n
            unit[j] = 1.0
            cols.append(tuple(float(v) for v in g.body_twist_from_wheels(unit)))
        per_run.append(cols)
    return [tuple(np.array([r[j][k] for r in per_run]) for k in range(3)) for j in range(n)]


class _KinematicPlants:
    """``IdealPlant`` (noisy=False, no lag) and ``RealisticPlant`` on arrays, per-run parameters."""

    def __init__(
        self,
        kind: str,
        geometries: Sequence[BaseGeometry],
        config: PlantConfig,
        tau: np.ndarray,
        start: np.ndarray,
        rng: np.random.Generator,
    ) -> None:
        self.kind = kind
        self.runs, self.n = len(geometries), geometries[0].n_wheels
        self.columns = _columns(geometries)
        self.x, self.y, self.theta = (start[:, k].copy() for k in range(3))
        self.angles = [np.zeros(self.runs) for _ in range(self.n)]
        self.lag = [np.zeros(self.runs) for _ in range(self.n)]
        self.limit = config.max_wheel_speed_rad_s
        self.tau = tau
        self.config = config
        self.rng = rng
        self.noisy = kind == "realistic" and (
            config.wheel_speed_noise_std > 0.0 or config.slip_std > 0.0
        )
        self._block: np.ndarray | None = None
        self._block_index = _NOISE_BLOCK_STEPS
        self._cached_dt = math.nan
        self.k = config.encoder.counts_per_wheel_rev / (2.0 * math.pi)

    def counts(self) -> list[np.ndarray]:
        offset = self.config.initial_encoder_count
        return [np.floor(a * self.k) + offset for a in self.angles]

    def _noise(self) -> np.ndarray:
        if self._block_index >= _NOISE_BLOCK_STEPS:
            cfg, shape = self.config, (_NOISE_BLOCK_STEPS, 2, self.n, self.runs)
            block = self.rng.standard_normal(shape)
            block[:, 0] *= cfg.wheel_speed_noise_std
            block[:, 1] = 1.0 - np.minimum(np.abs(block[:, 1]) * cfg.slip_std, 1.0)
            self._block, self._block_index = block, 0
        row = self._block[self._block_index]
        self._block_index += 1
        return row

    def step(self, commands: list[np.ndarray], dt: float) -> None:
        if self.kind == "ideal":
            vx = vy = wz = 0.0
            for (cx, cy, cw), w, i in zip(self.columns, commands, range(self.n)):
                vx = vx + cx * w
                vy = vy + cy * w
                wz = wz + cw * w
                self.angles[i] = self.angles[i] + w * dt
            self.x, self.y, self.theta = _arc(self.x, self.y, self.theta, vx * dt, vy * dt, wz * dt)
            return
        if dt != self._cached_dt:
            positive = self.tau > 0.0
            safe = np.where(positive, self.tau, 1.0)
            self.decay = np.where(positive, np.exp(-dt / safe), 0.0)
            self.mean_factor = np.where(positive, safe * (1.0 - self.decay) / dt, 0.0)
            self._cached_dt = dt
        noise = self._noise() if self.noisy else None
        limit = self.limit
        vx = vy = wz = 0.0
        for i in range(self.n):
            c = np.clip(commands[i], -limit, limit)
            offset = self.lag[i] - c
            mean = c + offset * self.mean_factor
            speed = c + offset * self.decay
            zero = c == 0.0
            speed = np.where(zero & (np.abs(speed) < REST_SPEED_RAD_S), 0.0, speed)
            self.lag[i] = speed
            if noise is not None:
                ripple = np.where(zero, 0.0, noise[0, i])
                mean = mean + ripple
                fraction = noise[1, i]
            else:
                fraction = 1.0
            turn = np.clip(mean, -limit, limit) * dt
            self.angles[i] = self.angles[i] + turn
            ground = turn * fraction
            cx, cy, cw = self.columns[i]
            vx = vx + cx * ground
            vy = vy + cy * ground
            wz = wz + cw * ground
        self.x, self.y, self.theta = _arc(self.x, self.y, self.theta, vx, vy, wz)


class _DynamicPlants:
    """``DynamicPlant`` on arrays: ``DynamicsCore``, the board's loop as ``ArrayVelocityLoop``."""

    def __init__(
        self,
        geometries: Sequence[BaseGeometry],
        config: DynamicPlantConfig,
        parameters: dict[str, np.ndarray],
        start: np.ndarray,
    ) -> None:
        runs, n = len(geometries), geometries[0].n_wheels
        rows = np.array([[list(r) for r in g._motor_rows] for g in geometries])
        loop = ArrayVelocityLoop((runs, n), config.velocity_gains, 1.0 / config.loop_rate_hz)
        self.core = DynamicsCore(
            geometries[0], config, start, lambda t, m: loop.step(t, m)[0], parameters, rows
        )
        self.n = n
        self._k = config.encoder.counts_per_wheel_rev / (2.0 * math.pi)

    @property
    def x(self) -> np.ndarray:
        return self.core.pose[:, 0]

    @property
    def y(self) -> np.ndarray:
        return self.core.pose[:, 1]

    @property
    def theta(self) -> np.ndarray:
        return self.core.pose[:, 2]

    def counts(self) -> list[np.ndarray]:
        counts = self.core.counts()
        return [counts[:, i] for i in range(self.n)]

    def step(self, commands: list[np.ndarray], dt: float) -> None:
        self.core.set_targets(np.stack(commands, axis=1))
        self.core.advance(dt)


class _Odometry:
    """``WheelOdometry.update`` on arrays (pose only: the controller needs nothing else)."""

    def __init__(self, geometry: BaseGeometry, config_encoder, start: np.ndarray) -> None:
        self.columns = _columns([geometry])
        self.per_count = config_encoder.radians_per_count
        self.x, self.y, self.theta = (start[:, k].copy() for k in range(3))
        self.last: list[np.ndarray] | None = None

    def update(self, counts: list[np.ndarray]) -> None:
        if self.last is not None:
            dx = dy = dth = 0.0
            for (cx, cy, cw), c, p in zip(self.columns, counts, self.last):
                d = (c - p) * self.per_count
                dx = dx + cx[0] * d
                dy = dy + cy[0] * d
                dth = dth + cw[0] * d
            self.x, self.y, self.theta = _arc(self.x, self.y, self.theta, dx, dy, dth)
        self.last = counts


def perturbation_values(
    kind: str,
    geometry: BaseGeometry,
    plant_config: PlantConfig | DynamicPlantConfig,
    runs: int,
    fraction: float,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Each perturbed parameter × (1 + U(−fraction, fraction)), independently per run."""
    if not (math.isfinite(fraction) and 0.0 <= fraction < 1.0):
        raise ValueError(f"perturbation fraction must be in [0, 1), got {fraction!r}")
    values = {}
    for name in PERTURBED[kind]:
        source = geometry if name in GEOMETRY_PERTURBED else plant_config
        nominal = float(getattr(source, name))
        values[name] = nominal * (1.0 + rng.uniform(-fraction, fraction, runs))
    if kind == "dynamic":  # breakaway never below the Coulomb level
        values["static_friction_nm"] = np.maximum(
            values["static_friction_nm"], values["coulomb_friction_nm"]
        )
    return values


def run_batch(
    geometry: BaseGeometry,
    controller_config: ControllerConfig,
    start: Pose2D,
    *,
    kp: np.ndarray,
    ki: np.ndarray,
    goals: np.ndarray | None = None,
    trajectory: Trajectory | None = None,
    plant: str = "ideal",
    plant_config: PlantConfig | DynamicPlantConfig | None = None,
    parameters: dict[str, np.ndarray] | None = None,
    seed: int | None = 0,
    rate_hz: float = 1000.0,
    duration_s: float = 10.0,
    progress: ProgressCallback | None = None,
) -> BatchResult:
    """Advance len(kp) closed loops together from ``start``; per-run ``kp``/``ki`` (runs×3).

    ``goals`` (runs×3) for point stabilization or one ``trajectory`` for all; ``parameters``: per
    run values of the names in ``PERTURBED[plant]`` (see ``perturbation_values``); ``seed`` seeds
    the realistic plant's noise for the whole batch. ``progress(step, n_steps)`` is called every
    few hundred steps.
    """
    if (goals is None) == (trajectory is None):
        raise ValueError("give exactly one of goals or trajectory")
    if plant not in PLANT_KINDS:
        raise ValueError(f"unknown plant kind {plant!r}; allowed kinds: {', '.join(PLANT_KINDS)}")
    if not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f"rate must be a positive number of Hz, got {rate_hz!r}")
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration_s!r}")
    kp, ki = np.array(kp, dtype=float, ndmin=2), np.array(ki, dtype=float, ndmin=2)
    runs = kp.shape[0]
    if kp.shape != (runs, 3) or ki.shape != (runs, 3):
        raise ValueError(f"kp and ki must be runs×3, got {kp.shape} and {ki.shape}")
    if not (np.all(np.isfinite(kp)) and np.all(kp > 0) and np.all(np.isfinite(ki))):
        raise ValueError("kp must be finite and > 0, ki finite (>= 0)")
    if np.any(ki < 0):
        raise ValueError("ki must be >= 0")
    if goals is not None:
        goals = np.array(goals, dtype=float, ndmin=2)
        if goals.shape != (runs, 3) or not np.all(np.isfinite(goals)):
            raise ValueError(f"goals must be finite runs×3, got shape {goals.shape}")
    if plant == "dynamic":
        plant_config = DynamicPlantConfig() if plant_config is None else plant_config
        if not isinstance(plant_config, DynamicPlantConfig):
            raise TypeError("the dynamic plant takes a DynamicPlantConfig")
    else:
        plant_config = PlantConfig() if plant_config is None else plant_config
        if not isinstance(plant_config, PlantConfig):
            raise TypeError(f"the {plant} plant takes a PlantConfig")
    parameters = dict(parameters or {})
    unknown = set(parameters) - set(PERTURBED[plant])
    if unknown:
        raise ValueError(f"cannot vary {sorted(unknown)} on the {plant} plant")
    if plant != "ideal" and math.isinf(controller_config.max_wheel_speed_rad_s):
        controller_config = replace(
            controller_config, max_wheel_speed_rad_s=plant_config.max_wheel_speed_rad_s
        )
    geometry_values = {
        name: np.broadcast_to(parameters.pop(name, getattr(geometry, name)), (runs,))
        for name in GEOMETRY_PERTURBED
    }
    if all(np.all(v == getattr(geometry, k)) for k, v in geometry_values.items()):
        geometries = [geometry] * runs
    else:
        geometries = [
            replace(
                geometry,
                wheel_radius_m=float(geometry_values["wheel_radius_m"][r]),
                base_radius_m=float(geometry_values["base_radius_m"][r]),
            )
            for r in range(runs)
        ]
    start_array = np.tile(np.array([float(v) for v in start]), (runs, 1))
    rng = np.random.default_rng(seed)
    if plant == "dynamic":
        sim = _DynamicPlants(geometries, plant_config, parameters, start_array)
    else:
        tau_value = parameters.pop("motor_time_constant_s", plant_config.motor_time_constant_s)
        tau = np.broadcast_to(np.asarray(tau_value, dtype=float), (runs,)).copy()
        sim = _KinematicPlants(plant, geometries, plant_config, tau, start_array, rng)
    controller = _Controller(geometry, controller_config, kp, ki, goals, trajectory)
    odometry = None if plant == "ideal" else _Odometry(geometry, plant_config.encoder, start_array)

    dt = 1.0 / rate_hz
    n_steps = round(duration_s * rate_hz) + 1
    half = n_steps // 2
    sum_sq = np.zeros(runs)
    last_outside = np.full(runs, -1)
    overshoot = np.zeros(runs)
    band_pos = band_head = initial = direction = None
    for k in range(n_steps):
        t = k * dt
        x, y, theta = sim.x.copy(), sim.y.copy(), sim.theta.copy()
        if odometry is None:
            mx, my, mth = x, y, theta
        else:
            odometry.update(sim.counts())
            mx, my, mth = odometry.x, odometry.y, odometry.theta
        wheels, (xd, yd, thd) = controller.step(mx, my, mth, t, dt)
        sim.step(wheels, dt)
        ex, ey = x - xd, y - yd
        pos = np.hypot(ex, ey)
        # As CaseResult: both headings wrapped, then their difference.
        thd_runs = np.broadcast_to(np.asarray(thd, dtype=float), (runs,))
        head = np.abs(wrap_angles(wrap_angles(theta) - wrap_angles(thd_runs)))
        if k == 0:
            initial = pos.copy()
            band_pos = np.maximum(BAND_FRACTION * pos, BAND_FLOOR_M)
            band_head = np.maximum(BAND_FRACTION * head, BAND_FLOOR_RAD)
            safe = np.where(pos > 0.0, pos, 1.0)
            direction = (ex / safe, ey / safe, safe)
        last_outside[(pos > band_pos) | (head > band_head)] = k
        past = -(ex * direction[0] + ey * direction[1]) / direction[2]
        np.maximum(overshoot, past, out=overshoot)
        if k >= half:
            sum_sq += pos * pos
        if progress is not None and (k % 500 == 0 or k == n_steps - 1):
            progress(k + 1, n_steps)
    t_band = np.where(last_outside < 0, 0.0, (last_outside + 1) * dt)
    t_band = np.where(last_outside == n_steps - 1, np.nan, t_band)
    rms = np.sqrt(sum_sq / (n_steps - half)) if trajectory is not None else np.full(runs, np.nan)
    drift = (
        np.zeros(runs) if odometry is None else np.hypot(x - mx, y - my)
    )  # the last sample's true and measured poses
    return BatchResult(
        pos,
        head,
        initial,
        t_band,
        rms,
        drift,
        np.where(initial > 0.0, overshoot, 0.0),
        np.column_stack([x, y, theta]),
    )


def scenario_batch(
    scenario: Scenario,
    geometry: BaseGeometry,
    controller_config: ControllerConfig,
    kp: np.ndarray,
    ki: np.ndarray,
    *,
    cases: np.ndarray | None = None,
    **kwargs,
) -> BatchResult:
    """``run_batch`` on a paper scenario; run r uses goal ``cases[r]`` of a point scenario."""
    duration = kwargs.pop("duration_s", None) or scenario.duration_s
    if scenario.goals:
        runs = np.array(kp, ndmin=2).shape[0]
        index = np.arange(runs) % len(scenario.goals) if cases is None else np.asarray(cases)
        goals = np.array([tuple(scenario.goals[i]) for i in index])
        return run_batch(
            geometry,
            controller_config,
            scenario.start,
            kp=kp,
            ki=ki,
            goals=goals,
            duration_s=duration,
            **kwargs,
        )
    return run_batch(
        geometry,
        controller_config,
        scenario.start,
        kp=kp,
        ki=ki,
        trajectory=scenario.trajectory,
        duration_s=duration,
        **kwargs,
    )


class ProgressBar:
    """A one-line progress bar on a stream, shown only once a run has taken ``after_s``."""

    def __init__(self, stream, label: str, after_s: float = 2.0, width: int = 30) -> None:
        self.stream, self.label, self.after_s, self.width = stream, label, after_s, width
        self.start = time.perf_counter()
        self.shown = False

    def __call__(self, done: int, total: int) -> None:
        elapsed = time.perf_counter() - self.start
        if elapsed < self.after_s and done < total:
            return
        if not self.shown and done >= total:
            return  # finished before it was worth showing
        self.shown = True
        filled = round(self.width * done / total)
        eta = elapsed * (total - done) / max(done, 1)
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
            f"{100 * done / total:5.1f} %  {elapsed:6.1f} s, {eta:5.1f} s left"
        )
        if done >= total:
            self.stream.write("\n")
        self.stream.flush()


SWEEP_METRICS: dict[str, str] = {
    "tracking_rms_m": "tracking RMS [m]",
    "final_position_error_m": "final position error [m]",
    "time_to_band_s": "time into the 1 % band [s]",
    "overshoot_fraction": "overshoot [fraction of |e0|]",
}


@dataclass(frozen=True)
class SweepResult:
    """A K_p × K_I grid (same gain on x, y and θ): each metric as a len(kp) × len(ki) array.

    Over the cases and seeds of one pair, ``time_to_band_s`` is the worst (NaN if any run never
    stays in the band) and the others are the mean.
    """

    kp_values: np.ndarray
    ki_values: np.ndarray
    metrics: dict[str, np.ndarray]
    runs: int

    def best(self, metric: str) -> tuple[float, float, tuple[int, int]]:
        """The pair with the smallest ``metric`` (a NaN cell never wins): (kp, ki, (i, j))."""
        grid = self.metrics[metric]
        if np.all(np.isnan(grid)):
            raise ValueError(f"{metric} is undefined for every pair (NaN)")
        i, j = np.unravel_index(np.nanargmin(grid), grid.shape)
        return float(self.kp_values[i]), float(self.ki_values[j]), (int(i), int(j))


def sweep(
    scenario: Scenario,
    geometry: BaseGeometry,
    controller_config: ControllerConfig,
    kp_values: Sequence[float],
    ki_values: Sequence[float],
    *,
    seeds: int = 1,
    **kwargs,
) -> SweepResult:
    """Every (kp, ki) pair × every case of ``scenario`` × ``seeds`` noise draws, as one batch."""
    kp_values, ki_values = np.asarray(kp_values, float), np.asarray(ki_values, float)
    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds!r}")
    cases = scenario.n_cases
    grid_kp, grid_ki = np.meshgrid(kp_values, ki_values, indexing="ij")
    pairs = np.column_stack([grid_kp.ravel(), grid_ki.ravel()])
    per_pair = cases * seeds
    repeated = np.repeat(pairs, per_pair, axis=0)
    case_index = np.tile(np.arange(cases), len(pairs) * seeds)
    result = scenario_batch(
        scenario,
        geometry,
        controller_config,
        np.repeat(repeated[:, :1], 3, axis=1),
        np.repeat(repeated[:, 1:], 3, axis=1),
        cases=case_index if scenario.goals else None,
        **kwargs,
    )
    shape = (len(kp_values), len(ki_values))
    metrics = {}
    for name in SWEEP_METRICS:
        values = getattr(result, name).reshape(len(pairs), per_pair)
        if name == "time_to_band_s":
            metrics[name] = np.where(
                np.isnan(values).any(axis=1), np.nan, np.nanmax(values, axis=1, initial=0.0)
            ).reshape(shape)
        else:
            metrics[name] = values.mean(axis=1).reshape(shape)
    return SweepResult(kp_values, ki_values, metrics, result.runs)


def montecarlo(
    scenario: Scenario,
    geometry: BaseGeometry,
    controller_config: ControllerConfig,
    *,
    runs: int,
    perturb: float,
    plant: str = "realistic",
    plant_config: PlantConfig | DynamicPlantConfig | None = None,
    seed: int = 0,
    **kwargs,
) -> BatchResult:
    """``runs`` runs of ``scenario`` (cases in turn) with the config's gains, the plant's
    parameters each × (1 + U(−perturb, perturb)) per run (``PERTURBED[plant]``) and, on the
    realistic plant, its own noise."""
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs!r}")
    if plant_config is None:
        plant_config = DynamicPlantConfig() if plant == "dynamic" else PlantConfig()
    rng = np.random.default_rng(seed)
    values = perturbation_values(plant, geometry, plant_config, runs, perturb, rng)
    return scenario_batch(
        scenario,
        geometry,
        controller_config,
        np.tile(controller_config.kp, (runs, 1)),
        np.tile(controller_config.ki, (runs, 1)),
        plant=plant,
        plant_config=plant_config,
        parameters=values,
        seed=seed + 1,
        **kwargs,
    )
