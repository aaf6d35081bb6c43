"""tune: identify each wheel through protocol v1.1, place the board's loop gains, verify, save.

    python -m omni_base.drivers.tune --port /dev/ttyACM0 [--save my.yaml] [--lifted] [--check]

The procedure (docs/calibration-and-tuning.md), through the protocol alone:

1. handshake (a v1.1 board: v1.0 cannot take gains) and note the gains in effect;
2. open loop: SET_GAINS kff = ``open_loop_kff``, kp = ki = 0, so the board applies
   duty = kff · target, the target being the speed command (whole mrad/s on the wire);
3. per wheel: a slow duty ramp until the wheel moves (the breakaway duty), then steps from rest
   at a few amplitudes, each way (so the base comes back), each held until the speed levels off.
   **On the floor** (the default) a step is a translation of the base that leaves the wheel
   before it at rest: wheel i at duty u, wheel i−1 at 0 and the third at the duty of the same
   translation (−u on the paper's base), so the step sees the base's mass (the inertia D10 places
   the gains on) and the base travels up to ~1 m each way: give it room. ``--lifted`` (base on
   blocks) steps one wheel alone;
4. fit each wheel's plant (``omni_base.wheel_plant``: K, τ, Coulomb and breakaway friction) and
   refuse with the reason when the data cannot determine it (no motion, saturation, an encoder
   that disagrees, time constants that disagree);
5. place the gains (D10 on the slowest wheel: one set of gains serves all three), apply them,
   verify with a closed-loop speed step per wheel (rise time, overshoot, settling printed), and
   print the params snippet; ``--save FILE`` merges it into FILE's ``driver:`` (the gains) and
   ``controller:`` (``wheel_loop_bandwidth_rad_s``, for the cascade check) sections.

``--check`` measures the loop in effect instead: the same identification, then the gains the
board had, restored and stepped; it says whether the controller's K_p (``--kp``) is safe on it
(at most a third of the wheel loop's bandwidth) and changes nothing.

Exit status: 0 done (or --check: safe), 1 refused (or --check: unsafe), 2 no v1.1 board, 130 on
Ctrl-C (after the STOP). ``ros2 run omni_base tune`` is the same reading the driver's parameters.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omni_base.drivers import protocol as p
from omni_base.drivers.backend import EncoderSample, LinkState
from omni_base.drivers.serial_backend import SerialBackend, SerialConfig
from omni_base.kinematics import BaseGeometry
from omni_base.odometry import CounterUnwrapper, EncoderConfig
from omni_base.velocity_loop import VelocityLoopGains
from omni_base.wheel_plant import (
    DEFAULT_BANDWIDTH_RAD_S,
    DEFAULT_DAMPING,
    IdentificationError,
    StepFit,
    StepMetrics,
    WheelPlant,
    cascade_limit_kp,
    closed_loop_bandwidth,
    fit_plant,
    fit_step,
    loop_poles,
    place_gains,
    speeds_from_angles,
    step_metrics,
)

EXIT_OK, EXIT_REFUSED, EXIT_NO_BOARD = 0, 1, 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a program Ctrl-C stopped
DRIVER_SECTION, CONTROLLER_SECTION = "driver", "controller"
GAIN_KEYS = ("serial.velocity_loop.kff", "serial.velocity_loop.kp", "serial.velocity_loop.ki")
BANDWIDTH_KEY = "wheel_loop_bandwidth_rad_s"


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


@dataclass
class WheelResult:
    wheel: int  # 0-based
    steps: list[StepFit] = field(default_factory=list)
    breakaway_duty: float | None = None
    plant: WheelPlant | None = None
    verify: StepMetrics | None = None


@dataclass
class TuneReport:
    connected: bool = False
    refused: str = ""  # why the data cannot determine the model (or the board cannot take gains)
    board_gains: VelocityLoopGains | None = None  # in effect before
    gains: VelocityLoopGains | None = None  # placed (tune) or in effect (check)
    bandwidth_rad_s: float = 0.0  # the wheel loop's, with ``gains`` on the slowest wheel
    wheels: list[WheelResult] = field(default_factory=list)
    lines: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.connected and not self.refused and self.gains is not None


def params_snippet(gains: VelocityLoopGains, bandwidth_rad_s: float) -> str:
    """The YAML lines that make the next launch use these gains (and tell the controller)."""
    return (
        f"{DRIVER_SECTION}:\n  ros__parameters:\n"
        "    serial.velocity_loop.set_gains: true\n"
        f"    serial.velocity_loop.kff: {gains.kff:.4f}\n"
        f"    serial.velocity_loop.kp: {gains.kp:.4f}\n"
        f"    serial.velocity_loop.ki: {gains.ki:.4f}\n"
        f"{CONTROLLER_SECTION}:\n  ros__parameters:\n"
        f"    {BANDWIDTH_KEY}: {bandwidth_rad_s:.1f}\n"
    )


def snippet_values(
    gains: VelocityLoopGains, bandwidth_rad_s: float
) -> dict[str, dict[str, bool | float]]:
    return {
        DRIVER_SECTION: {
            "serial.velocity_loop.set_gains": True,
            GAIN_KEYS[0]: round(gains.kff, 4),
            GAIN_KEYS[1]: round(gains.kp, 4),
            GAIN_KEYS[2]: round(gains.ki, 4),
        },
        CONTROLLER_SECTION: {BANDWIDTH_KEY: round(bandwidth_rad_s, 1)},
    }


# --- the link ----------------------------------------------------------------------------------
class _Link:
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
        if not self._latch_times:
            return None
        t = self.times
        end = t[-1] - offset_s
        i1 = int(np.searchsorted(t, end, side="right")) - 1
        i0 = int(np.searchsorted(t, end - window_s))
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


# --- the procedure -----------------------------------------------------------------------------
def _connect(link: _Link, report: TuneReport, cfg: TuneConfig, emit: Callable[[str], None]) -> bool:
    backend = link.backend
    start = link.now()
    while backend.state is not LinkState.CONNECTED and link.now() - start < cfg.connect_timeout_s:
        link.tick()
    if backend.state is not LinkState.CONNECTED:
        report.refused = f"no handshake with the board: {backend.status().message}"
        return False
    report.connected = True
    info = backend.board_info
    if info is None or not info.extended or not info.minor_version:
        report.refused = (
            "the board speaks protocol v1.0: it cannot take gains (SET_GAINS is v1.1); update "
            "its firmware"
        )
        return False
    while backend.board_gains is None and link.now() - start < cfg.connect_timeout_s + 1.0:
        link.tick()
    if backend.board_gains is not None:
        report.board_gains = VelocityLoopGains(*backend.board_gains.gains)
        g = report.board_gains
        emit(f"gains in effect: kff {g.kff:.4f}, kp {g.kp:.4f}, ki {g.ki:.4f}")
    return True


def _breakaway(link: _Link, pattern: np.ndarray, wheel: int, cfg: TuneConfig) -> float | None:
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
    link: _Link, pattern: np.ndarray, wheel: int, duty: float, cfg: TuneConfig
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
    return fit_step(t, a, duty, float(t[min(round(cfg.lead_s / cfg.period_s), t.size - 1)]))


def _closed_loop_step(
    link: _Link, pattern: np.ndarray, wheel: int, speed: float, cfg: TuneConfig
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
    link: _Link,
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


def slowest(plants: Sequence[WheelPlant]) -> WheelPlant:
    """The plant one set of gains is placed on: the mean gain, the longest time constant."""
    return WheelPlant(
        float(np.mean([pl.gain_rad_s_per_duty for pl in plants])),
        max(pl.time_constant_s for pl in plants),
        max(pl.coulomb_duty for pl in plants),
        max(pl.breakaway_duty for pl in plants),
    )


def run_tune(
    backend: SerialBackend,
    geometry: BaseGeometry,
    encoder: EncoderConfig,
    clock: Callable[[], float],
    sleep: Callable[[float], None],
    config: TuneConfig | None = None,
    emit: Callable[[str], None] = print,
    check_kp: float | None = None,
) -> TuneReport:
    """Identify, place, apply and verify (or, with ``check_kp``, measure the loop in effect).

    ``sleep(dt)`` lets the board run for dt (real time, or a simulator's step). The backend is
    left connected and open; the caller closes it.
    """
    cfg = TuneConfig() if config is None else config
    report = TuneReport()
    counts_per_rad = encoder.counts_per_wheel_rev / (2.0 * math.pi)
    link = _Link(backend, encoder.counter_bits, counts_per_rad, clock, sleep, cfg.period_s)
    if not _connect(link, report, cfg, emit):
        return report
    base = "on blocks, one wheel at a time" if cfg.lifted else "on the floor, along each wheel"
    emit(f"identifying ({base}): open-loop steps at duty {', '.join(map(str, cfg.amplitudes))}")
    before = report.board_gains or VelocityLoopGains()
    try:
        if not link.set_gains(VelocityLoopGains(cfg.open_loop_kff, 0.0, 0.0), cfg.reply_timeout_s):
            report.refused = (
                f"the board did not confirm the open-loop gains ({backend.gains_state})"
            )
            return report
        report.wheels = identify(link, geometry, cfg, emit, cfg.wheels)
        plants = [w.plant for w in report.wheels if w.plant is not None]
        plant = slowest(plants)
        gains = (
            before if check_kp is not None else place_gains(plant, cfg.bandwidth_rad_s, cfg.damping)
        )
        if not link.set_gains(gains, cfg.reply_timeout_s):
            report.refused = f"the board did not confirm the gains ({backend.gains_state})"
            return report
        report.gains = gains
        report.bandwidth_rad_s = min(closed_loop_bandwidth(pl, gains) for pl in plants)
        for result in report.wheels:
            assert result.plant is not None
            speed = cfg.verify_fraction * result.plant.gain_rad_s_per_duty
            pattern = excitation(geometry, result.wheel, cfg.lifted)
            result.verify = _closed_loop_step(link, pattern, result.wheel, speed, cfg)
            _closed_loop_step(link, pattern, result.wheel, -speed, cfg)  # and back
            wn, zeta = loop_poles(result.plant, gains)
            emit(
                f"wheel {result.wheel + 1}: closed loop ω_n {wn:.1f} rad/s, ζ {zeta:.2f}, "
                f"bandwidth {closed_loop_bandwidth(result.plant, gains):.1f} rad/s; step to "
                f"{speed:.1f} rad/s: {result.verify.line()}"
            )
    except IdentificationError as exc:
        report.refused = str(exc)
        link.stop_and_wait(cfg.stop_timeout_s)
        link.set_gains(before, cfg.reply_timeout_s)  # leave the board as it was
        return report
    finally:
        link.command = (0.0,) * p.N_WHEELS
        link.tick()
    g = report.gains
    assert g is not None
    limit = cascade_limit_kp(report.bandwidth_rad_s)
    if check_kp is None:
        emit(
            f"placed on the slowest wheel (ω_n {cfg.bandwidth_rad_s:g} rad/s, ζ {cfg.damping:g}): "
            f"kff {g.kff:.4f}, kp {g.kp:.4f}, ki {g.ki:.4f}; wheel loop bandwidth "
            f"{report.bandwidth_rad_s:.1f} rad/s carries a pose loop K_p up to {limit:.1f} 1/s"
        )
    else:
        verdict = "safe" if check_kp <= limit + 1e-9 else "NOT safe"
        emit(
            f"loop in effect (kff {g.kff:.4f}, kp {g.kp:.4f}, ki {g.ki:.4f}): bandwidth "
            f"{report.bandwidth_rad_s:.1f} rad/s; the controller's K_p {check_kp:g} is {verdict} "
            f"(at most {limit:.2f}: a third of it)"
            + ("" if verdict == "safe" else "; retune the board (tune) or lower kp")
        )
        if verdict != "safe":
            report.refused = f"K_p {check_kp:g} above {limit:.2f}"
    return report


# --- saving ------------------------------------------------------------------------------------
def merge_params_text(text: str, sections: Mapping[str, Mapping[str, bool | float]]) -> str:
    """``text`` (a params file) with these keys set in these nodes' ``ros__parameters``.

    Keys already there (as ``key: value`` lines) get the new value, comments kept; missing keys
    are added under the section's ``ros__parameters:``; a missing section is appended. Like
    Klipper's SAVE_CONFIG, the rest of the file is left as it was.
    """
    lines = text.splitlines()
    for node, values in sections.items():
        start, end = _section(lines, node)
        if start is None:
            if lines and lines[-1].strip():
                lines.append("")
            lines += [f"{node}:", "  ros__parameters:"]
            lines += [f"    {k}: {_yaml_value(v)}" for k, v in values.items()]
            continue
        params = next(
            (i for i in range(start + 1, end) if lines[i].strip() == "ros__parameters:"), None
        )
        if params is None:
            lines.insert(start + 1, "  ros__parameters:")
            params, end = start + 1, end + 1
        indent = "    "
        for i in range(params + 1, end):
            if lines[i].strip() and not lines[i].lstrip().startswith("#"):
                indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
                break
        insert_at = params + 1
        for key, value in values.items():
            pattern = re.compile(rf"^(\s+){re.escape(key)}:\s*([^#]*?)(\s*#.*)?$")
            for i in range(params + 1, end):
                m = pattern.match(lines[i])
                if m:
                    comment = m.group(3) or ""
                    lines[i] = f"{m.group(1)}{key}: {_yaml_value(value)}{comment}"
                    break
            else:
                lines.insert(insert_at, f"{indent}{key}: {_yaml_value(value)}")
                insert_at += 1
                end += 1
    return "\n".join(lines) + "\n"


def _section(lines: list[str], node: str) -> tuple[int | None, int]:
    start = next((i for i, line in enumerate(lines) if line.rstrip() == f"{node}:"), None)
    if start is None:
        return None, len(lines)
    end = len(lines)
    for i in range(start + 1, len(lines)):
        line = lines[i]
        if line and not line[0].isspace() and not line.startswith("#"):
            end = i
            break
    return start, end


def _flatten(tree: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    """``{a: {b: 1}}`` → ``{"a.b": 1}``: the names rcl gives nested parameters."""
    flat: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def _yaml_value(value: bool | float) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"{value:g}" if abs(value) >= 1e-4 or value == 0 else repr(value)


def save_params(path: str | Path, gains: VelocityLoopGains, bandwidth_rad_s: float) -> None:
    """Merge the snippet into ``path`` (created if missing) and check it reads back."""
    import yaml

    path = Path(path)
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    wanted = snippet_values(gains, bandwidth_rad_s)
    merged = merge_params_text(text, wanted)
    data = yaml.safe_load(merged) or {}
    for node, values in wanted.items():
        got = (data.get(node) or {}).get("ros__parameters") or {}
        nested = _flatten({k: v for k, v in got.items() if isinstance(v, dict)})
        for key, value in values.items():
            if got.get(key) != value or key in nested:
                raise ValueError(
                    f"{path}: could not set {node}: {key} (is it nested under another key?); "
                    "add the printed snippet by hand"
                )
    path.write_text(merged, encoding="utf-8")


# --- command line ------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m omni_base.drivers.tune",
        description="Identify each wheel, place the board's velocity-loop gains, verify, save.",
    )
    ap.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyACM0")
    ap.add_argument("--baudrate", type=int, default=115200)
    ap.add_argument("--ppr", type=int, default=300, help="encoder_ppr")
    ap.add_argument("--decoding-factor", type=int, default=4, choices=(1, 2, 4))
    ap.add_argument("--gear-ratio", type=float, default=1.0, help="motor revs per wheel rev")
    ap.add_argument("--counter-bits", type=int, default=32, choices=(16, 32))
    ap.add_argument("--lifted", action="store_true", help="base on blocks: one wheel at a time")
    ap.add_argument("--amplitudes", default="0.2,0.3,0.4", help="open-loop step duties")
    ap.add_argument("--bandwidth", type=float, default=DEFAULT_BANDWIDTH_RAD_S, help="ω_n, rad/s")
    ap.add_argument("--damping", type=float, default=DEFAULT_DAMPING, help="ζ")
    ap.add_argument("--save", metavar="FILE", help="merge the params snippet into FILE")
    ap.add_argument("--check", action="store_true", help="measure the loop in effect only")
    ap.add_argument("--kp", type=float, default=5.0, help="the controller's largest K_p (--check)")
    return ap


def config_from_args(args: argparse.Namespace) -> TuneConfig:
    amplitudes = tuple(float(v) for v in str(args.amplitudes).split(","))
    return TuneConfig(
        amplitudes=amplitudes,
        lifted=bool(args.lifted),
        bandwidth_rad_s=float(args.bandwidth),
        damping=float(args.damping),
    )


def run_and_report(
    backend: SerialBackend,
    geometry: BaseGeometry,
    encoder: EncoderConfig,
    config: TuneConfig,
    emit: Callable[[str], None],
    save: str | None = None,
    check_kp: float | None = None,
) -> int:
    """Run in real time, print the outcome and the snippet, save; the exit status."""
    emit("tune: the wheels will turn" + ("" if config.lifted else "; give the base ~1 m of room"))
    try:
        report = run_tune(
            backend, geometry, encoder, time.monotonic, time.sleep, config, emit, check_kp
        )
    finally:
        backend.close()
    if not report.connected:
        emit(f"tune: {report.refused}")
        return EXIT_NO_BOARD
    if report.refused and report.gains is None:
        emit(f"tune: refused: {report.refused}")
        return EXIT_NO_BOARD if "v1.0" in report.refused else EXIT_REFUSED
    if check_kp is not None:
        return EXIT_OK if not report.refused else EXIT_REFUSED
    assert report.gains is not None
    emit("params (the next launch uses these):")
    for line in params_snippet(report.gains, report.bandwidth_rad_s).splitlines():
        emit("  " + line)
    if save:
        try:
            save_params(save, report.gains, report.bandwidth_rad_s)
        except (OSError, ValueError) as exc:
            emit(f"tune: not saved: {exc}")
            return EXIT_REFUSED
        emit(f"saved to {save} (driver: and controller: sections)")
    return EXIT_OK


def main(argv: Sequence[str] | None = None, emit: Callable[[str], None] = print) -> int:
    args = build_parser().parse_args(argv)
    try:
        encoder = EncoderConfig(args.ppr, args.decoding_factor, args.gear_ratio, args.counter_bits)
        config = config_from_args(args)
        backend = SerialBackend(
            SerialConfig(port=args.port, baudrate=args.baudrate, counter_bits=args.counter_bits)
        )
    except ValueError as exc:
        print(f"tune: {exc}", file=sys.stderr)
        return EXIT_NO_BOARD
    try:
        return run_and_report(
            backend,
            BaseGeometry(),
            encoder,
            config,
            emit,
            save=args.save,
            check_kp=args.kp if args.check else None,
        )
    except KeyboardInterrupt:  # Ctrl-C: the procedure zeroed the wheels, the port sent STOP
        emit("tune: interrupted; the board was told to stop, nothing saved")
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
