"""tune's experiments on the board: the link with a clock, the excitation, the ramp and the steps.

``identify`` runs, per wheel, a slow duty ramp until the wheel moves (the breakaway duty) and
open-loop steps from rest at each amplitude, both ways, and fits the wheel's plant
(``omni_base.wheel_plant``); ``closed_loop_step`` is the verification step with the gains
placed. The procedure around them (handshake, placement, saving) is ``omni_base.drivers.tune``;
docs/calibration-and-tuning.md describes both.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import EncoderSample
from omni_base.drivers.serial_backend import SerialBackend
from omni_base.drivers.tune_params import DEFAULT_CONTROLLER_KP
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import CounterUnwrapper
from omni_base.velocity_loop import VelocityLoopGains
from omni_base.wheel_limits import SPEED_MARGIN
from omni_base.wheel_plant import (
    DEFAULT_BANDWIDTH_RAD_S,
    DEFAULT_DAMPING,
    IdentificationError,
    StepFit,
    StepMetrics,
    WheelPlant,
    fit_plant,
    fit_step,
    speeds_from_angles,
    step_metrics,
)

MIN_TRAVEL_COUNTS = 20.0  # a driven wheel that turned less in a step did not turn


@dataclass(frozen=True)
class TuneConfig:
    """How the wheels are excited and the gains placed."""

    amplitudes: tuple[float, ...] = (0.2, 0.3, 0.4)  # open-loop step duties
    wheels: tuple[int, ...] = (0, 1, 2)  # which wheels to identify (0-based; tests: fewer)
    lifted: bool = False  # base on blocks: one wheel alone; else along its drive direction
    open_loop_kff: float = 0.05  # duty per rad/s of target while identifying (kp = ki = 0)
    ramp_duty_per_s: float = 0.1  # breakaway ramp
    ramp_max_duty: float = 0.5
    min_step_s: float = 0.5
    max_step_s: float = 4.0
    steady_window_s: float = 0.25  # a step ends when its speed changes < steady_change
    steady_change: float = 0.015  # ... between two such windows
    stop_timeout_s: float = 8.0  # a coasting base (drivers open at zero targets) takes a while
    lead_s: float = 0.1  # samples kept from before each step's command
    bandwidth_rad_s: float = DEFAULT_BANDWIDTH_RAD_S
    damping: float = DEFAULT_DAMPING
    cascade_kp: float = DEFAULT_CONTROLLER_KP  # every wheel's loop must carry this pose-loop K_p
    speed_margin: float = SPEED_MARGIN  # the share of the slowest top speed the limit may ask
    verify_fraction: float = 0.3  # closed-loop step to this share of the no-load speed
    verify_s: float = 1.5
    period_s: float = 0.01  # command / poll period
    connect_timeout_s: float = 3.0
    reply_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        if len(self.amplitudes) < 2 or not all(0.0 < a < 1.0 for a in self.amplitudes):
            raise ValueError(f"amplitudes: two or more duties in (0, 1), got {self.amplitudes}")
        for name in ("open_loop_kff", "bandwidth_rad_s", "damping", "period_s", "verify_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value!r}")
        if not 0.0 < self.verify_fraction < 1.0:
            raise ValueError("verify_fraction must be in (0, 1)")
        if not 0.0 < self.speed_margin <= 1.0:
            raise ValueError(f"speed_margin must be in (0, 1], got {self.speed_margin!r}")
        if not (math.isfinite(self.cascade_kp) and self.cascade_kp >= 0.0):
            raise ValueError(f"cascade_kp must be >= 0 (0: not checked), got {self.cascade_kp!r}")


@dataclass
class WheelResult:
    wheel: int  # 0-based
    steps: list[StepFit] = field(default_factory=list)
    breakaway_duty: float | None = None
    plant: WheelPlant | None = None
    verify: StepMetrics | None = None


# --- the link ----------------------------------------------------------------------------------
class Link:
    """The backend with a clock: commands every period, counters unwrapped, reboots noticed."""

    def __init__(
        self,
        backend: SerialBackend,
        counter_bits: int,
        counts_per_rad: float,
        clock: Callable[[], float],
        sleep: Callable[[float], None],
        period_s: float,
    ) -> None:
        self.backend = backend
        self._clock, self._sleep, self._period = clock, sleep, period_s
        self._unwrap = [CounterUnwrapper(counter_bits) for _ in range(p.N_WHEELS)]
        self._epoch: int | None = None
        self._counts_per_rad = counts_per_rad
        # Latch times on the board's clock (where it reports one), put on the host's clock by
        # the smallest receive offset seen: a host that is late reading a burst of reports
        # cannot squeeze a step's time axis, as times mapped report by report would.
        self._latch_times: list[float] = []
        self._offset_s = math.inf
        self.angles: list[tuple[float, ...]] = []
        self.rebooted = False
        self.saturated = False
        self.command: tuple[float, ...] = (0.0,) * p.N_WHEELS

    def tick(self) -> None:
        now = self._clock()
        for sample in self.backend.poll(now):
            self._take(sample)
        status = self.backend.last_status
        if status is not None and status.fault_flags & p.Fault.PWM_SATURATED:
            self.saturated = True
        self.backend.write_wheel_speeds(self.command, now)
        self._sleep(self._period)

    def _take(self, sample: EncoderSample) -> None:
        if self._epoch is not None and sample.epoch != self._epoch:
            self.rebooted = True
        self._epoch = sample.epoch
        counts = [u.update(c) for u, c in zip(self._unwrap, sample.raw_counts)]
        latch_s = sample.t_s if sample.board_time_s is None else sample.board_time_s
        self._latch_times.append(latch_s)
        self._offset_s = min(self._offset_s, sample.t_s - latch_s)
        self.angles.append(tuple(c / self._counts_per_rad for c in counts))

    @property
    def times(self) -> np.ndarray:
        """The samples' latch times on the host's clock, in order."""
        return np.asarray(self._latch_times) + self._offset_s

    def now(self) -> float:
        return self._clock()

    def run(self, duration_s: float) -> None:
        end = self.now() + duration_s
        while self.now() < end:
            self.tick()

    def since(self, t_s: float, wheel: int) -> tuple[np.ndarray, np.ndarray]:
        times = self.times
        k = np.searchsorted(times, t_s)
        t = times[k:]
        a = np.asarray([row[wheel] for row in self.angles[k:]])
        return t, a

    def speed_over(self, wheel: int, window_s: float, offset_s: float = 0.0) -> float | None:
        """Mean speed of a wheel over ``window_s``, ending ``offset_s`` before the newest sample."""
        t = self._latch_times  # the host clock's offset is common: differences need none
        if not t:
            return None
        end = t[-1] - offset_s
        # Searched in the list itself: this runs every tick of a wait, over the whole record.
        i1 = bisect.bisect_right(t, end) - 1
        i0 = bisect.bisect_left(t, end - window_s)
        if i0 < 0 or i1 <= i0 or t[i1] - t[i0] < 0.5 * window_s:
            return None
        return (self.angles[i1][wheel] - self.angles[i0][wheel]) / (t[i1] - t[i0])

    def set_gains(self, gains: VelocityLoopGains, timeout_s: float) -> bool:
        self.backend.set_velocity_gains(gains, self.now())
        end = self.now() + timeout_s
        while self.now() < end:
            self.tick()
            if self.backend.gains_confirmed:
                return True
        return False

    def stop_and_wait(self, timeout_s: float) -> None:
        """Zero targets, until every wheel has stood still for 0.2 s (or the timeout)."""
        self.command = (0.0,) * p.N_WHEELS
        end = self.now() + timeout_s
        self.run(0.1)
        while self.now() < end:
            self.tick()
            speeds = [self.speed_over(i, 0.2) for i in range(p.N_WHEELS)]
            if all(s is not None and abs(s) < 0.05 for s in speeds):
                return


def excitation(geometry: BaseGeometry, wheel: int, lifted: bool) -> np.ndarray:
    """Duty pattern per unit duty on ``wheel``: alone (lifted), or on the floor a translation
    that leaves the wheel before it at rest (motion along that wheel's rollers), in the motors'
    signs: (1, −1, 0) for wheel 1 on the paper's layout.

    A translation is an eigenvector of the wheel-space mass matrix (D6), so the step sees the
    base's mass and no rotation; with two wheels at equal and opposite speeds their Coulomb
    friction points along it too, where a translation along the wheel's own drive direction,
    (1, −½, −½), has friction (1, −1, −1) that also drives the (faster) rotation mode and
    blends a second time constant into the step.
    """
    n = geometry.n_wheels
    pattern = np.zeros(n)
    if lifted:
        pattern[wheel] = 1.0
        return pattern
    g = np.array([geometry.wheel_speeds_from_body(*unit) for unit in np.eye(3)]).T  # n×3
    still = (wheel - 1) % n
    drive = g[still, :2]
    direction = np.array([-drive[1], drive[0]])  # across that wheel's drive: along its rollers
    pattern = g[:, :2] @ direction
    if abs(pattern[wheel]) < 1e-9 * np.abs(pattern).max():
        raise ValueError(f"wheel {wheel + 1} does not move in that translation (geometry?)")
    return pattern / pattern[wheel]


# --- the steps --------------------------------------------------------------------------------
def _breakaway(link: Link, pattern: np.ndarray, wheel: int, cfg: TuneConfig) -> float | None:
    """Ramp the duty up from zero until ``wheel`` has moved 3 counts; that duty, or None."""
    start_t = link.now()
    start_angle = link.angles[-1][wheel] if link.angles else 0.0
    step_rad = 3.0 / link._counts_per_rad
    duty = 0.0
    while duty < cfg.ramp_max_duty:
        duty = cfg.ramp_duty_per_s * (link.now() - start_t) + 0.005
        link.command = tuple(float(v) for v in duty * pattern / cfg.open_loop_kff)
        link.tick()
        if link.angles and abs(link.angles[-1][wheel] - start_angle) >= step_rad:
            # The sample that showed it is a report period and a tick late.
            return max(duty - cfg.ramp_duty_per_s * 0.02, 0.0)
    return None


def _open_loop_step(
    link: Link, pattern: np.ndarray, wheel: int, duty: float, cfg: TuneConfig
) -> StepFit:
    link.stop_and_wait(cfg.stop_timeout_s)
    command_s = link.now()
    # From the samples received before the command on: their times are the board's, which may
    # run behind the host's clock (a simulator on a busy machine), so not ``command_s - lead``.
    first = max(len(link.times) - round(cfg.lead_s / cfg.period_s), 0)
    link.command = tuple(float(v) for v in duty * pattern / cfg.open_loop_kff)
    window = cfg.steady_window_s
    while True:
        link.tick()
        elapsed = link.now() - command_s
        if elapsed >= cfg.max_step_s:
            break
        if elapsed < max(cfg.min_step_s, 2 * window):
            continue
        late = link.speed_over(wheel, window)
        early = link.speed_over(wheel, window, offset_s=window)
        steady = late is not None and early is not None and abs(late) > 0.0
        if steady and abs(late - early) <= cfg.steady_change * abs(late):
            break
    t = link.times[first:]
    a = np.asarray([row[wheel] for row in link.angles[first:]])
    link.command = (0.0,) * p.N_WHEELS
    _refuse_still_wheels(link, first, pattern, wheel, duty)
    return fit_step(t, a, duty, float(t[min(round(cfg.lead_s / cfg.period_s), t.size - 1)]))


def _refuse_still_wheels(
    link: Link, first: int, pattern: np.ndarray, wheel: int, duty: float
) -> None:
    """Refuse, naming them, when driven wheels did not turn in a step (stalled, unpowered).

    On the floor the stepped wheel's partner is driven too: a stalled partner would otherwise go
    unnoticed (the stepped wheel may still turn, the base pivoting about the stalled one) or
    stop the stepped wheel and be blamed on it.
    """
    rows = link.angles[first:]
    if not rows:
        raise IdentificationError(f"wheel {wheel + 1}: no encoder reports during its step")
    still = []
    for j in np.nonzero(pattern)[0]:
        counts = abs(rows[-1][j] - rows[0][j]) * link._counts_per_rad
        if counts < MIN_TRAVEL_COUNTS:
            still.append((int(j), duty * float(pattern[j]), counts))
    if not still:
        return
    names = " and ".join(f"wheel {j + 1}" for j, _u, _c in still)
    if len(still) == 1:
        _j, u, c = still[0]
        what = f"duty {u:+.3f}: {c:.0f} counts"
    else:
        what = ", ".join(f"wheel {j + 1} at duty {u:+.3f}: {c:.0f} counts" for j, u, c in still)
    during = "" if [j for j, _u, _c in still] == [wheel] else f" in wheel {wheel + 1}'s step"
    raise IdentificationError(
        f"{names} did not turn{during} ({what}): motor not powered or stalled (a jammed gearbox, "
        "a brake), encoder not counting, or "
        "the breakaway friction higher than the step"
    )


def closed_loop_step(
    link: Link, pattern: np.ndarray, wheel: int, speed: float, cfg: TuneConfig
) -> StepMetrics:
    link.stop_and_wait(cfg.stop_timeout_s)
    command_s = link.now()
    link.command = tuple(float(v) for v in speed * pattern)
    link.run(cfg.verify_s)
    t, a = link.since(command_s, wheel)
    link.command = (0.0,) * p.N_WHEELS
    speeds = speeds_from_angles(t, a)
    keep = (t - command_s) <= cfg.verify_s - 0.03  # the window's last samples are one-sided
    return step_metrics(t[keep] - command_s, speeds[keep], speed)


def identify(
    link: Link,
    geometry: BaseGeometry,
    cfg: TuneConfig,
    emit: Callable[[str], None],
    wheels: Sequence[int] = (0, 1, 2),
) -> list[WheelResult]:
    """Open-loop identification of every wheel (the board already in open loop)."""
    results = []
    for wheel in wheels:
        result = WheelResult(wheel)
        pattern = excitation(geometry, wheel, cfg.lifted)
        link.stop_and_wait(cfg.stop_timeout_s)
        result.breakaway_duty = _breakaway(link, pattern, wheel, cfg)
        for amplitude in cfg.amplitudes:
            for sign in (1.0, -1.0):
                step = _open_loop_step(link, pattern, wheel, sign * amplitude, cfg)
                result.steps.append(step)
                emit(
                    f"wheel {wheel + 1}: duty {step.duty:+.2f} → {step.steady_speed_rad_s:+.2f} "
                    f"rad/s, τ {step.time_constant_s * 1000:.0f} ms, dead time "
                    f"{step.dead_time_s * 1000:.0f} ms"
                )
                if link.rebooted:
                    raise IdentificationError("the board rebooted during the identification")
                if link.saturated:
                    raise IdentificationError(
                        f"wheel {wheel + 1}: the board reports PWM saturation: lower the amplitudes"
                    )
        link.stop_and_wait(cfg.stop_timeout_s)
        result.plant = fit_plant(
            result.steps,
            result.breakaway_duty or 0.0,
            wheel=f"wheel {wheel + 1}",
            counts_per_rad=link._counts_per_rad,
        )
        results.append(result)
        pl = result.plant
        emit(
            f"wheel {wheel + 1}: K {pl.gain_rad_s_per_duty:.2f} rad/s per duty, τ "
            f"{pl.time_constant_s * 1000:.0f} ms, Coulomb {pl.coulomb_duty:.1%} duty, breakaway "
            f"{pl.breakaway_duty:.1%} duty"
        )
    return results
