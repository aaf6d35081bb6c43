"""A wheel's plant as the board's velocity loop sees it: fitted from open-loop steps, gains placed.

The model (docs/design.md D3–D5 reduced to one wheel along one direction of motion): with the
duty u applied and the wheel turning,

    τ·ω̇ + ω = K·u − ω_c·sign(ω),        ω_c = K·u_c,

K the steady speed per unit duty (rad/s), τ the mechanical time constant (inertia over damping,
J/D), u_c the duty that Coulomb friction eats, and at rest the wheel stays stuck until |u|
exceeds the breakaway duty u_s ≥ u_c. It is (D6) seen along one eigenvector of the wheel-space
mass matrix: lifted, J is the wheel's own drive train; on the floor, driving the base along a
wheel's drive direction (what ``omni_base.drivers.tune`` does), J includes the base's mass.

Fitting (no ROS, numpy only): a step from rest at duty u gives, after a dead time t0,
θ(t) = θ0 + ω_ss·(s − τ·(1 − e^(−s/τ))), s = t − t0, with ω_ss = K·u − ω_c. Fitting positions
(integrated counts) rather than differentiated speeds keeps the encoder's quantization from
dominating. The steps at several amplitudes then give K (slope) and ω_c (intercept) by a straight
line through (|u|, |ω_ss|).

Placement (D10 in these terms): the board's PI with feed-forward u = kff·r + kp·e + ki·∫e on this
plant has the characteristic polynomial τ·s² + (1 + K·kp)·s + K·ki, so for a natural frequency
ω_n and damping ζ: kp = (2ζω_nτ − 1)/K, ki = ω_n²·τ/K, and kff = 1/K.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from omni_base.velocity_loop import VelocityLoopGains

DEFAULT_BANDWIDTH_RAD_S = 12.0  # D10's ω_n: the tuned variant of docs/design.md
DEFAULT_DAMPING = 0.7
CASCADE_FACTOR = 3.0  # the pose loop's K_p may be at most a third of the wheel loop's bandwidth
_HALF_POWER = 1.0 / math.sqrt(2.0)


class IdentificationError(ValueError):
    """The data cannot determine the model; the message says why and what to check."""


@dataclass(frozen=True)
class WheelPlant:
    """One wheel's fitted plant: K (rad/s per duty), τ (s), Coulomb and breakaway duties."""

    gain_rad_s_per_duty: float
    time_constant_s: float
    coulomb_duty: float = 0.0
    breakaway_duty: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain_rad_s_per_duty) and self.gain_rad_s_per_duty > 0.0):
            raise ValueError(f"gain must be > 0, got {self.gain_rad_s_per_duty!r}")
        if not (math.isfinite(self.time_constant_s) and self.time_constant_s > 0.0):
            raise ValueError(f"time constant must be > 0, got {self.time_constant_s!r}")
        for name in ("coulomb_duty", "breakaway_duty"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"{name} must be in [0, 1), got {value!r}")

    def top_speed_rad_s(self, max_duty: float = 1.0) -> float:
        """The steady speed at full duty, K·(u_max − u_c): at the supply the fit was made at."""
        return max(self.gain_rad_s_per_duty * (max_duty - self.coulomb_duty), 0.0)

    def steady_speed_rad_s(self, duty: float) -> float:
        """ω_ss at a constant duty (0 below breakaway)."""
        if abs(duty) <= self.breakaway_duty:
            return 0.0
        return math.copysign(
            max(self.gain_rad_s_per_duty * (abs(duty) - self.coulomb_duty), 0), duty
        )


@dataclass(frozen=True)
class StepFit:
    """One open-loop step from rest: its duty and the fitted response."""

    duty: float
    steady_speed_rad_s: float
    time_constant_s: float
    dead_time_s: float  # from the command to the start of motion
    residual_rad: float  # RMS of the position fit
    travel_rad: float  # how far the wheel turned during the step


def _position_model(t: np.ndarray, t0: float, tau: np.ndarray) -> np.ndarray:
    """s − τ(1 − e^(−s/τ)) for each τ (rows) at the times t (columns), 0 before t0."""
    s = np.maximum(t - t0, 0.0)[None, :]
    tau = tau[:, None]
    return s - tau * (-np.expm1(-s / tau))


def fit_step(
    times_s: Sequence[float],
    angles_rad: Sequence[float],
    duty: float,
    command_s: float = 0.0,
    max_dead_time_s: float = 0.5,
) -> StepFit:
    """Fit a first-order step (gain, τ, dead time) to a wheel's angles after a duty step at rest.

    ``times_s`` and ``angles_rad`` cover the step from rest before ``command_s`` (when the duty
    was commanded) to its end; the motion's start is searched up to ``max_dead_time_s`` before
    the first sample 3 % of the way. A grid over τ and the dead time, with the two linear
    parameters solved by least squares at each point, then finer grids around the best: robust
    without a start guess, and the dead time absorbs the board's tick and the link's delay.
    """
    t = np.asarray(times_s, dtype=float)
    theta = np.asarray(angles_rad, dtype=float)
    if t.shape != theta.shape or t.size < 8:
        raise IdentificationError(f"a step needs at least 8 samples, got {t.size}")
    order = np.argsort(t)
    t, theta = t[order], theta[order]
    travel = float(theta[-1] - theta[0])
    duration = float(t[-1] - command_s)
    if duration <= 0.0:
        raise IdentificationError("no samples after the step's command")
    tau_grid = np.geomspace(2e-3, max(20.0 * duration, 0.1), 160)
    # The motion starts before the first sample that shows it, by less than the time a first
    # count takes; searched there rather than from the command's host time, which a board
    # running behind real time (a simulator on a busy host) dates late.
    rest = float(np.median(theta[: min(5, theta.size)]))
    moved = np.nonzero(np.abs(theta - rest) > 0.03 * abs(theta[-1] - rest))[0]
    if moved.size:
        onset = float(t[moved[0]])  # 3 % of the way: late by far less than 0.5 s
        t0_grid = np.arange(max(onset - max_dead_time_s, t[0]), onset + 1e-9, 0.002)
    else:
        t0_grid = command_s + np.arange(-0.01, max_dead_time_s + 1e-9, 0.001)
    best = min(_fit_tau(t, theta, tau_grid, float(t0)) for t0 in t0_grid)
    for step in (4e-4, 8e-5):  # τ and t0 correlate: refine t0 with τ re-fitted at each
        t0_grid = best[2] + np.arange(-5, 6) * step
        best = min(_fit_tau(t, theta, tau_grid, float(t0)) for t0 in t0_grid)
    residual, tau, t0, _theta0, speed = best
    return StepFit(float(duty), speed, tau, t0 - command_s, residual, travel)


def _fit_tau(
    t: np.ndarray, theta: np.ndarray, tau_grid: np.ndarray, t0: float
) -> tuple[float, float, float, float, float]:
    """The best τ at this dead time: the grid, then two finer grids around its best point."""
    best = _grid_fit(t, theta, tau_grid, np.array([t0]))
    ratio = tau_grid[1] / tau_grid[0]
    for _ in range(2):
        best = _grid_fit(t, theta, best[1] * np.geomspace(1 / ratio, ratio, 21), np.array([t0]))
        ratio = ratio**0.1
    return best


def _grid_fit(
    t: np.ndarray, theta: np.ndarray, tau_grid: np.ndarray, t0_grid: np.ndarray
) -> tuple[float, float, float, float, float]:
    """(rms, τ, t0, θ0, ω_ss) of the best grid point."""
    best: tuple[float, float, float, float, float] | None = None
    n = t.size
    mean_theta = theta.mean()
    for t0 in t0_grid:
        phi = _position_model(t, float(t0), tau_grid)  # (taus, n)
        mean_phi = phi.mean(axis=1)
        dphi = phi - mean_phi[:, None]
        var = np.einsum("ij,ij->i", dphi, dphi)
        cov = dphi @ (theta - mean_theta)
        speed = np.where(var > 0.0, cov / np.where(var > 0.0, var, 1.0), 0.0)
        theta0 = mean_theta - speed * mean_phi
        resid = theta[None, :] - theta0[:, None] - speed[:, None] * phi
        rms = np.sqrt(np.einsum("ij,ij->i", resid, resid) / n)
        k = int(np.argmin(rms))
        if best is None or rms[k] < best[0]:
            best = (float(rms[k]), float(tau_grid[k]), float(t0), float(theta0[k]), float(speed[k]))
    assert best is not None
    return best


def fit_plant(
    steps: Sequence[StepFit],
    breakaway_duty: float = 0.0,
    wheel: str = "the wheel",
    counts_per_rad: float = 1200.0 / (2.0 * math.pi),
    tolerance: float = 0.25,
) -> WheelPlant:
    """K, τ and Coulomb friction from steps at two or more amplitudes (both signs allowed).

    Refuses (IdentificationError) when the data cannot determine the model: the wheel did not
    move, it turned against its drive (its encoder disagrees), the speeds do not grow in
    proportion to the duty (saturation, or a load that changes), or the steps' time constants
    disagree by more than ``tolerance`` (not a first-order plant at these amplitudes).
    """
    if len(steps) < 2:
        raise IdentificationError(f"{wheel}: two or more step amplitudes are needed")
    for step in steps:
        if abs(step.travel_rad) * counts_per_rad < 20.0:
            raise IdentificationError(
                f"{wheel} did not turn at duty {step.duty:+.3f} "
                f"({step.travel_rad * counts_per_rad:.0f} counts): motor not powered or "
                "stalled, encoder not counting, or the breakaway friction higher than the step"
            )
        if step.steady_speed_rad_s * step.duty <= 0.0 or step.travel_rad * step.duty <= 0.0:
            raise IdentificationError(
                f"{wheel}'s encoder counts against its drive (duty {step.duty:+.3f} turned it "
                f"{step.steady_speed_rad_s:+.2f} rad/s): fix the wiring first (board_check)"
            )
    duty = np.array([abs(s.duty) for s in steps])
    speed = np.array([abs(s.steady_speed_rad_s) for s in steps])
    if np.ptp(duty) < 0.2 * duty.max():
        raise IdentificationError(
            f"{wheel}: the step amplitudes are too close to separate K from friction"
        )
    slope, intercept = np.polyfit(duty, speed, 1)
    # Coulomb friction puts the line's zero-duty speed below 0; above 0, the speed levels off.
    if slope <= 0.0 or intercept > 0.1 * speed.max() or -intercept / slope >= duty.min():
        raise IdentificationError(
            f"{wheel}: the speed does not grow with the duty "
            f"({', '.join(f'{v:.2f}' for v in speed)} rad/s): saturated (supply, current "
            "limit) or blocked"
        )
    line = slope * duty + intercept
    worst = float(np.max(np.abs(speed - line) / speed))
    if worst > 0.1:
        raise IdentificationError(
            f"{wheel}: the steady speeds ({', '.join(f'{v:.2f}' for v in speed)} rad/s at duty "
            f"{', '.join(f'{d:.2f}' for d in duty)}) are not proportional to the duty (off the "
            f"line by {worst:.0%}): saturation or a load that changes; try smaller amplitudes"
        )
    taus = np.array([s.time_constant_s for s in steps])
    tau = float(np.median(taus))
    if np.max(np.abs(taus - tau)) > tolerance * tau:
        raise IdentificationError(
            f"{wheel}: the time constants at the amplitudes disagree "
            f"({', '.join(f'{v * 1000:.0f}' for v in taus)} ms): not a first-order plant here "
            "(backlash, a slipping wheel, a loose encoder, or the steps too short)"
        )
    coulomb = min(max(-intercept / slope, 0.0), 0.99)
    breakaway = min(max(breakaway_duty, coulomb), 0.99)
    return WheelPlant(float(slope), tau, float(coulomb), float(breakaway))


def place_gains(
    plant: WheelPlant,
    bandwidth_rad_s: float = DEFAULT_BANDWIDTH_RAD_S,
    damping: float = DEFAULT_DAMPING,
) -> VelocityLoopGains:
    """The board's loop gains for a natural frequency ω_n and damping ζ on this plant (D10).

    kp = (2ζω_nτ − 1)/K (0 when the plant alone is already that damped), ki = ω_n²τ/K,
    kff = 1/K; rounded to the wire's 1e-4 (SET_GAINS).
    """
    if not (math.isfinite(bandwidth_rad_s) and bandwidth_rad_s > 0.0):
        raise ValueError(f"bandwidth_rad_s must be > 0, got {bandwidth_rad_s!r}")
    if not (math.isfinite(damping) and damping > 0.0):
        raise ValueError(f"damping must be > 0, got {damping!r}")
    k, tau = plant.gain_rad_s_per_duty, plant.time_constant_s
    kp = max((2.0 * damping * bandwidth_rad_s * tau - 1.0) / k, 0.0)
    ki = bandwidth_rad_s**2 * tau / k
    gains = VelocityLoopGains(kff=1.0 / k, kp=kp, ki=ki)
    return VelocityLoopGains.from_wire(*gains.to_wire())


def loop_poles(plant: WheelPlant, gains: VelocityLoopGains) -> tuple[float, float]:
    """(ω_n, ζ) of the closed wheel loop: τ·s² + (1 + K·kp)·s + K·ki."""
    k, tau = plant.gain_rad_s_per_duty, plant.time_constant_s
    if gains.ki <= 0.0:
        return (1.0 + k * gains.kp) / tau, 1.0  # first order: its pole as ω_n
    wn = math.sqrt(k * gains.ki / tau)
    return wn, (1.0 + k * gains.kp) / (2.0 * tau * wn)


def closed_loop_bandwidth(plant: WheelPlant, gains: VelocityLoopGains) -> float:
    """−3 dB bandwidth (rad/s) of the wheel speed's response to its target, linear model.

    ω/r = K·((kff + kp)·s + ki) / (τ·s² + (1 + K·kp)·s + K·ki): the feed-forward puts a zero in
    the response, so it is wider than ω_n (for ζ = 0.7 and kff = 1/K about 2ω_n). The first
    frequency where the gain falls below 1/√2.
    """
    k, tau = plant.gain_rad_s_per_duty, plant.time_constant_s
    w = np.geomspace(1e-2, 1e4, 6001)
    s = 1j * w
    t = (
        k
        * ((gains.kff + gains.kp) * s + gains.ki)
        / (tau * s**2 + (1 + k * gains.kp) * s + k * gains.ki)
    )
    below = np.nonzero(np.abs(t) < _HALF_POWER)[0]
    return float(w[below[0]]) if below.size else float(w[-1])


def cascade_limit_kp(wheel_bandwidth_rad_s: float) -> float:
    """The largest pose-loop K_p (1/s) a wheel loop of this bandwidth carries: a third of it."""
    return wheel_bandwidth_rad_s / CASCADE_FACTOR


def cascade_warning(kp: Sequence[float], wheel_bandwidth_rad_s: float) -> str | None:
    """The warning for a pose loop too fast for its wheel loop, or None (0: bandwidth unknown)."""
    if wheel_bandwidth_rad_s <= 0.0:
        return None
    fastest = max(float(v) for v in kp)
    limit = cascade_limit_kp(wheel_bandwidth_rad_s)
    if fastest <= limit + 1e-9:
        return None
    return (
        f"the pose loop (kp up to {fastest:g} 1/s) is too fast for the wheel loop "
        f"(wheel_loop_bandwidth_rad_s = {wheel_bandwidth_rad_s:g}: at most {limit:.2f} 1/s, a "
        "third of it): expect overshoot or a limit cycle; retune the board "
        "(ros2 run omni_base tune) or lower kp"
    )


@dataclass(frozen=True)
class StepMetrics:
    """A closed-loop step's rise time (10–90 %), overshoot and settling time (into ±band)."""

    rise_time_s: float
    overshoot: float  # fraction of the step
    settling_time_s: float
    band: float

    def line(self) -> str:
        settle = "never" if math.isinf(self.settling_time_s) else f"{self.settling_time_s:.3f} s"
        return (
            f"rise {self.rise_time_s * 1000:.0f} ms (10-90 %), overshoot {self.overshoot:.1%}, "
            f"settling ({self.band:.0%} band) {settle}"
        )


def step_metrics(
    times_s: Sequence[float], speeds_rad_s: Sequence[float], target: float, band: float = 0.05
) -> StepMetrics:
    """Metrics of a speed step from 0 to ``target`` starting at t = 0 (times relative to it)."""
    t = np.asarray(times_s, dtype=float)
    y = np.asarray(speeds_rad_s, dtype=float) / target
    if t.size < 3:
        raise ValueError("a step needs at least 3 samples")
    ten = np.nonzero(y >= 0.1)[0]
    ninety = np.nonzero(y >= 0.9)[0]
    rise = float(t[ninety[0]] - t[ten[0]]) if ten.size and ninety.size else math.inf
    overshoot = max(float(y.max()) - 1.0, 0.0)
    outside = np.nonzero(np.abs(y - 1.0) > band)[0]
    if outside.size == 0:
        settling = float(t[0])
    elif outside[-1] == t.size - 1:
        settling = math.inf
    else:
        settling = float(t[outside[-1] + 1])
    return StepMetrics(rise, overshoot, max(settling, 0.0), band)


def speeds_from_angles(
    times_s: Sequence[float], angles_rad: Sequence[float], half_window_s: float = 0.02
) -> np.ndarray:
    """Speeds by central differences over ±``half_window_s`` (quantized counts need a window)."""
    t = np.asarray(times_s, dtype=float)
    a = np.asarray(angles_rad, dtype=float)
    lo = np.searchsorted(t, t - half_window_s)
    hi = np.minimum(np.searchsorted(t, t + half_window_s, side="right") - 1, t.size - 1)
    dt = t[hi] - t[lo]
    return np.where(dt > 0.0, (a[hi] - a[lo]) / np.where(dt > 0.0, dt, 1.0), 0.0)
