"""N closed-loop runs advanced together as numpy arrays (the runs of ``batch_studies``: gain
sweeps, Monte Carlo, the plant comparison).

The same laws and plants as ``omni_base.sim.closed_loop`` (``PoseController`` with law (15), (16) or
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from omni_base.angles import wrap_angles
from omni_base.control import ControllerConfig
from omni_base.kinematics import BaseGeometry, Pose2D
from omni_base.odometry import EncoderConfig
from omni_base.sim.batch_controller import BatchController, wrap_like_the_controller
from omni_base.sim.closed_loop import BAND_FLOOR_M, BAND_FLOOR_RAD, BAND_FRACTION
from omni_base.sim.dynamics import (
    PHYSICAL_PARAMETERS,
    DynamicPlantConfig,
    DynamicsCore,
    body_matrix,
    motor_matrix,
)
from omni_base.sim.scenarios import Scenario
from omni_base.sim.simulation import PLANT_KINDS, REST_SPEED_RAD_S, PlantConfig
from omni_base.trajectory import Trajectory
from omni_base.velocity_loop import ArrayVelocityLoop

_NOISE_BLOCK_STEPS = 256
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
    pwm_saturated_fraction: np.ndarray  # dynamic plant: share of board ticks with a wheel at ±1

    @property
    def runs(self) -> int:
        return len(self.final_position_error_m)


class _Arc:
    """``integrate_body_twist`` for body displacements (3×runs, a twist held for 1 s), applied
    in place to a 3×runs pose, with buffers allocated once."""

    def __init__(self, runs: int) -> None:
        self.half, self.abs, self.scale = np.zeros(runs), np.zeros(runs), np.zeros(runs)
        self.heading, self.c, self.s = np.zeros(runs), np.zeros(runs), np.zeros(runs)
        self.dx, self.dy, self.t1, self.t2 = (np.zeros(runs) for _ in range(4))
        self.small = np.zeros(runs, dtype=bool)

    def __call__(self, pose: np.ndarray, displacement: np.ndarray) -> None:
        dth = displacement[2]
        half, scale = self.half, self.scale
        np.multiply(dth, 0.5, out=half)
        np.less(np.abs(half, out=self.abs), 1e-4, out=self.small)
        np.multiply(half, half, out=scale)
        scale /= 6.0
        np.subtract(1.0, scale, out=scale)
        if not self.small.all():
            safe = np.where(self.small, 1.0, half)
            np.copyto(scale, np.sin(safe) / safe, where=~self.small)
        np.add(pose[2], half, out=self.heading)
        c, s, t1, t2 = self.c, self.s, self.t1, self.t2
        np.cos(self.heading, out=c)
        np.sin(self.heading, out=s)
        dx = np.multiply(displacement[0], scale, out=self.dx)
        dy = np.multiply(displacement[1], scale, out=self.dy)
        np.multiply(c, dx, out=t1)
        np.multiply(s, dy, out=t2)
        t1 -= t2
        pose[0] += t1
        np.multiply(s, dx, out=t1)
        np.multiply(c, dy, out=t2)
        t1 += t2
        pose[1] += t1
        pose[2] += dth


def _columns(geometries: Sequence[BaseGeometry]) -> np.ndarray:
    """The body inverse (eq. 12 in the body frame, signs and R folded in) per run: runs×3×n.

    Column j is the body twist of 1 rad/s on wheel j alone.
    """
    return np.array([body_matrix(g) for g in geometries])


class _Displacement:
    """Wheel turns (n×runs) → body displacement (3×runs), shared or per-run geometry."""

    def __init__(self, geometries: Sequence[BaseGeometry]) -> None:
        self.shared = all(g is geometries[0] for g in geometries)
        columns = _columns(geometries[:1] if self.shared else geometries)
        self.matrix = columns[0] if self.shared else np.ascontiguousarray(columns)
        self.out = np.zeros((3, len(geometries)))

    def __call__(self, turns: np.ndarray) -> np.ndarray:
        if self.shared:
            return np.matmul(self.matrix, turns, out=self.out)
        return np.einsum("bkn,nb->kb", self.matrix, turns, out=self.out)


class _KinematicPlants:
    """``IdealPlant`` and ``RealisticPlant`` on arrays (wheels n×runs), per-run parameters."""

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
        self.displacement = _Displacement(geometries)
        self.arc = _Arc(self.runs)
        self.pose = start.T.copy()
        shape = (self.n, self.runs)
        self.angles = np.zeros(shape)
        self.lag = np.zeros(shape)
        self._speed, self._c, self._offset, self._mean = (np.zeros(shape) for _ in range(4))
        self._zero = np.zeros(shape, dtype=bool)
        self._counts = np.zeros(shape)
        self._seen = np.zeros(shape)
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
        self.odometry: _Odometry | None = None  # updated together with the plant, see step

    def counts(self, out: np.ndarray | None = None) -> np.ndarray:
        counts = np.multiply(self.angles, self.k, out=out)
        np.floor(counts, out=counts)
        counts += self.config.initial_encoder_count
        return counts

    def _noise(self) -> np.ndarray:
        if self._block_index >= _NOISE_BLOCK_STEPS:
            cfg, shape = self.config, (_NOISE_BLOCK_STEPS, 2, self.n, self.runs)
            # float32 draws: faster, and 7 digits are plenty for noise (the state stays float64).
            block = self.rng.standard_normal(shape, dtype=np.float32)
            block[:, 0] *= cfg.wheel_speed_noise_std
            block[:, 1] = 1.0 - np.minimum(np.abs(block[:, 1]) * cfg.slip_std, 1.0)
            self._block, self._block_index = block, 0
        row = self._block[self._block_index]
        self._block_index += 1
        return row

    def step(self, commands: np.ndarray, dt: float) -> None:
        if self.kind == "ideal":
            turn = np.multiply(commands, dt, out=self._mean)
            self.angles += turn
            self.arc(self.pose, self.displacement(turn))
            return
        if dt != self._cached_dt:
            positive = self.tau > 0.0
            safe = np.where(positive, self.tau, 1.0)
            self.decay = np.where(positive, np.exp(-dt / safe), 0.0)
            self.mean_factor = np.where(positive, safe * (1.0 - self.decay) / dt, 0.0)
            self._cached_dt = dt
        limit = self.limit
        c = np.maximum(commands, -limit, out=self._c)
        np.minimum(c, limit, out=c)
        offset = np.subtract(self.lag, c, out=self._offset)
        mean = np.multiply(offset, self.mean_factor, out=self._mean)
        mean += c
        speed = np.multiply(offset, self.decay, out=self._speed)
        speed += c
        # A zero command has no drive: no ripple, and static friction holds a wheel at rest.
        zero = np.equal(c, 0.0, out=self._zero)
        any_zero = zero.any()
        if any_zero:
            speed[zero & (np.abs(speed) < REST_SPEED_RAD_S)] = 0.0
        self._speed, self.lag = self.lag, speed
        if self.noisy:
            noise = self._noise()
            mean += np.where(zero, 0.0, noise[0]) if any_zero else noise[0]
        turn = np.maximum(mean, -limit, out=mean)
        np.minimum(turn, limit, out=turn)
        turn *= dt
        self.angles += turn
        if self.noisy:
            turn *= noise[1]  # the ground sees the turn less the slip
        self.arc(self.pose, self.displacement(turn))
        odometry = self.odometry
        if odometry is not None:  # its next update reads these counts: done here, in place
            counts = self.counts(self._counts)
            seen = np.subtract(counts, odometry.last, out=self._seen)
            seen *= odometry.per_count
            self._counts, odometry.last = odometry.last, counts
            odometry.arc(odometry.pose, odometry.displacement(seen))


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
        rows = np.array([motor_matrix(g) for g in geometries])
        loop = ArrayVelocityLoop((runs, n), config.velocity_gains, 1.0 / config.loop_rate_hz)
        self.core = DynamicsCore(
            geometries[0], config, start, lambda t, m: loop.step(t, m)[0], parameters, rows
        )

    @property
    def pose(self) -> np.ndarray:
        return self.core.pose.T

    def counts(self) -> np.ndarray:
        return self.core.counts().T

    def step(self, commands: np.ndarray, dt: float) -> None:
        self.core.set_targets(commands.T)
        self.core.advance(dt)


class _Odometry:
    """``WheelOdometry.update`` on arrays (pose only: the controller needs nothing else)."""

    def __init__(self, geometry: BaseGeometry, encoder: EncoderConfig, start: np.ndarray) -> None:
        self.displacement = _Displacement([geometry] * start.shape[0])
        self.arc = _Arc(start.shape[0])
        self.per_count = encoder.radians_per_count
        self.pose = start.T.copy()
        self.last: np.ndarray | None = None

    def update(self, counts: np.ndarray) -> None:
        if self.last is not None:
            turns = (counts - self.last) * self.per_count
            self.arc(self.pose, self.displacement(turns))
        self.last = counts.copy()


def perturbation_values(
    kind: str,
    geometry: BaseGeometry,
    plant_config: PlantConfig | DynamicPlantConfig,
    runs: int,
    fraction: float,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Each perturbed parameter × (1 + U(−fraction, fraction)), independently per run (a
    parameter given per wheel: one factor per run for all its wheels)."""
    if not (math.isfinite(fraction) and 0.0 <= fraction < 1.0):
        raise ValueError(f"perturbation fraction must be in [0, 1), got {fraction!r}")
    values = {}
    for name in PERTURBED[kind]:
        source = geometry if name in GEOMETRY_PERTURBED else plant_config
        nominal = np.asarray(getattr(source, name), dtype=float)  # per wheel: one per wheel
        factor = 1.0 + rng.uniform(-fraction, fraction, runs)
        values[name] = nominal * (factor[:, None] if nominal.ndim else factor)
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
    # SFC64: the fastest of numpy's bit generators; the noise is a third of a noisy step.
    rng = np.random.Generator(np.random.SFC64(seed))
    if plant == "dynamic":
        sim = _DynamicPlants(geometries, plant_config, parameters, start_array)
    else:
        tau_value = parameters.pop("motor_time_constant_s", plant_config.motor_time_constant_s)
        tau = np.broadcast_to(np.asarray(tau_value, dtype=float), (runs,)).copy()
        sim = _KinematicPlants(plant, geometries, plant_config, tau, start_array, rng)
    controller = BatchController(geometry, controller_config, kp, ki, goals, trajectory)
    odometry = None if plant == "ideal" else _Odometry(geometry, plant_config.encoder, start_array)
    if odometry is not None:
        odometry.update(sim.counts())  # the first reading: the counters' origin
        if isinstance(sim, _KinematicPlants):
            sim.odometry = odometry  # from now on the plant's step updates it

    dt = 1.0 / rate_hz
    n_steps = round(duration_s * rate_hz) + 1
    half = n_steps // 2
    sum_sq = np.zeros(runs)
    last_outside = np.full(runs, -1)
    overshoot = np.zeros(runs)
    band_pos = band_head = initial = toward_x = toward_y = None
    true_pose = np.zeros((3, runs))
    ex_buf, ey_buf, pos_buf, head_buf, tmp_a, tmp_b = (np.zeros(runs) for _ in range(6))
    mask_a, mask_b = np.zeros(runs, dtype=bool), np.zeros(runs, dtype=bool)
    measured_last = None
    for k in range(n_steps):
        t = k * dt
        x, y, theta = sim.pose
        if odometry is None:
            mx, my, mth = x, y, theta
        else:
            if k > 0 and isinstance(sim, _DynamicPlants):
                odometry.update(sim.counts())
            mx, my, mth = odometry.pose
        wheels, (xd, yd, thd) = controller.step(mx, my, mth, t, dt)
        # The plant (and with it the odometry) updates in place: keep this sample's poses.
        np.copyto(true_pose, sim.pose)
        if k == n_steps - 1 and odometry is not None:
            measured_last = odometry.pose.copy()
        x, y, theta = true_pose
        sim.step(wheels, dt)
        ex, ey = np.subtract(x, xd, out=ex_buf), np.subtract(y, yd, out=ey_buf)
        pos = np.hypot(ex, ey, out=pos_buf)
        np.subtract(theta, thd, out=head_buf)
        head = np.abs(
            wrap_like_the_controller(head_buf), out=head_buf
        )  # final value: wrapped as CaseResult below
        if k == 0:
            initial = pos.copy()
            band_pos = np.maximum(BAND_FRACTION * pos, BAND_FLOOR_M)
            band_head = np.maximum(BAND_FRACTION * head, BAND_FLOOR_RAD)
            safe = np.where(pos > 0.0, pos, 1.0)
            toward_x, toward_y = -ex / (safe * safe), -ey / (safe * safe)
        outside = np.greater(pos, band_pos, out=mask_a)
        outside |= np.greater(head, band_head, out=mask_b)
        last_outside[outside] = k
        np.multiply(ex, toward_x, out=tmp_a)
        np.multiply(ey, toward_y, out=tmp_b)
        tmp_a += tmp_b
        np.maximum(overshoot, tmp_a, out=overshoot)
        if k >= half:
            np.multiply(pos, pos, out=tmp_a)
            sum_sq += tmp_a
        if progress is not None and (k % 500 == 0 or k == n_steps - 1):
            progress(k + 1, n_steps)
    # CaseResult wraps both headings, then their difference (the same to rounding).
    head = np.abs(wrap_angles(wrap_angles(theta) - wrap_angles(np.broadcast_to(thd, (runs,)))))
    t_band = np.where(last_outside < 0, 0.0, (last_outside + 1) * dt)
    t_band = np.where(last_outside == n_steps - 1, np.nan, t_band)
    rms = np.sqrt(sum_sq / (n_steps - half)) if trajectory is not None else np.full(runs, np.nan)
    # The last sample's true and measured poses.
    if odometry is None:
        drift = np.zeros(runs)
    else:
        drift = np.hypot(x - measured_last[0], y - measured_last[1])
    return BatchResult(
        pos,
        head,
        initial,
        t_band,
        rms,
        drift,
        np.where(initial > 0.0, overshoot, 0.0),
        np.column_stack([x, y, theta]),
        (
            sim.core.saturated_ticks / max(sim.core.ticks, 1)
            if plant == "dynamic"
            else np.full(runs, np.nan)
        ),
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
