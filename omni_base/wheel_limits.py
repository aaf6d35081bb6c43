"""What a base's wheels allow together: top speeds, the weak wheel, a safe speed limit, the gains.

The pose controller and the driver scale every wheel command by one factor above
``max_wheel_speed_rad_s`` (errata 8). A limit above what the wheels can reach makes the
controller plan with speeds the motors cannot make: the board's loop saturates at full duty, the
base falls behind the plan and the pose loop's integral winds against it. From the fitted plants
(``omni_base.wheel_plant``) this module gives

- each wheel's top speed at the present supply: K·(u_max − u_c), full PWM against Coulomb
  friction, u_max the loop duty that gives full PWM (1, or less on a board that scales its duty
  to a nominal supply above the present one: ``full_pwm_duty``);
- the weak wheel: the one that differs from the others (lower top speed or gain, higher
  friction, another time constant), with what differs;
- the safe limit: ``SPEED_MARGIN`` of the slowest wheel's top speed, so the loop keeps duty in
  hand to correct (docs/calibration-and-tuning.md, "Top speed and the speed limit");
- one set of loop gains for all wheels (the board takes one) that puts every wheel's loop at or
  above the asked natural frequency, and the cascade rule checked on every wheel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from omni_base.velocity_loop import VelocityLoopGains
from omni_base.wheel_plant import (
    WheelPlant,
    cascade_limit_kp,
    closed_loop_bandwidth,
    place_gains,
)

# A limit asks at most this share of the slowest wheel's top speed: at the limit the feed-forward
# takes ~80 % of the duty, leaving 20 % for the loop to accelerate and correct, and a supply 10 %
# below the one tuned at (a battery running down) still reaches 0.9 of the top speed.
SPEED_MARGIN = 0.8
LIMIT_STEP_RAD_S = 0.1  # the safe limit is rounded down to this
MAX_PLACEMENT_RAD_S = 25.0  # highest ω_n placed to meet the cascade rule (see place_on_wheels)
# What makes a wheel "different" from the others (their median): relative or absolute.
_TOP_SPEED_SHORT = 0.05  # top speed or K 5 % below
_FRICTION_RATIO, _FRICTION_ABS = 1.5, 0.01  # friction 1.5× and 1 % duty above
_TAU_APART = 0.15  # time constant 15 % apart


@dataclass(frozen=True)
class WheelComparison:
    """The wheels side by side: names, top speeds, the slowest, the weak one and why."""

    names: tuple[str, ...]
    top_speeds_rad_s: tuple[float, ...]
    slowest: int  # index of the lowest top speed: the one the limit is set by
    weak: int | None  # index of the wheel that differs from the others (None: they agree)
    differences: tuple[str, ...]  # what differs about the weak wheel
    margin: float
    max_duty: float = 1.0  # the loop duty at full PWM the top speeds are taken at

    @property
    def safe_max_wheel_speed_rad_s(self) -> float:
        return safe_speed_limit(self.top_speeds_rad_s[self.slowest], self.margin)

    def lines(self) -> list[str]:
        """What tune prints about them."""
        top = self.top_speeds_rad_s[self.slowest]
        out = [
            "top speed at this supply (full PWM): "
            + ", ".join(f"{n} {v:.2f}" for n, v in zip(self.names, self.top_speeds_rad_s))
            + f" rad/s; the slowest, {self.names[self.slowest]}, sets the speed limit: "
            f"max_wheel_speed_rad_s {self.safe_max_wheel_speed_rad_s:g} ({self.margin:.0%} of "
            f"{top:.2f}: the rest is the loop's headroom)"
        ]
        if self.weak is not None:
            out.append(
                f"{self.names[self.weak]} is the weak one: {'; '.join(self.differences)} "
                "(worn gearbox, dragging wheel or tired motor? check it)"
            )
        elif len(self.names) > 1:
            out.append("the wheels agree (top speed, gain, friction, time constant)")
        return out


def safe_speed_limit(top_speed_rad_s: float, margin: float = SPEED_MARGIN) -> float:
    """``margin`` of a top speed, rounded down to ``LIMIT_STEP_RAD_S`` (at least one step)."""
    if not 0.0 < margin <= 1.0:
        raise ValueError(f"margin must be in (0, 1], got {margin!r}")
    steps = math.floor(margin * top_speed_rad_s / LIMIT_STEP_RAD_S + 1e-9)
    return round(max(steps, 1) * LIMIT_STEP_RAD_S, 6)


def full_pwm_duty(supply_v: float | None, nominal_v: float | None) -> float:
    """The loop duty at which the PWM is full: 1, or supply/nominal on a board that scales its
    duty by nominal/measured (compensation) while the supply is below its nominal.

    With compensation the fitted K is per unit of loop duty at the nominal supply (the board
    turned each duty into the voltage it stands for), so the motors reach full voltage at a loop
    duty of supply/nominal; above the nominal the loop saturates first (at 1). Without it
    (``nominal_v`` None or 0, or no measurement yet) K is at the supply the steps ran at: 1.
    """
    if not supply_v or not nominal_v or supply_v <= 0.0 or nominal_v <= 0.0:
        return 1.0
    return min(1.0, supply_v / nominal_v)


def compare_wheels(
    plants: Sequence[WheelPlant],
    names: Sequence[str],
    margin: float = SPEED_MARGIN,
    max_duty: float = 1.0,
) -> WheelComparison:
    """Top speeds (at loop duty ``max_duty``: ``full_pwm_duty``), the slowest wheel and the weak
    one (that differs from the others' median)."""
    if not plants or len(plants) != len(names):
        raise ValueError("one name per plant, and at least one plant")
    if not 0.0 < max_duty <= 1.0:
        raise ValueError(f"max_duty must be in (0, 1], got {max_duty!r}")
    top = tuple(pl.top_speed_rad_s(max_duty) for pl in plants)
    slowest = int(np.argmin(top))
    weak: int | None = None
    worst_score = 0.0
    differences: tuple[str, ...] = ()
    for i, pl in enumerate(plants):
        others = [q for j, q in enumerate(plants) if j != i]
        if not others:
            break
        found, score = _differences(pl, others, max_duty)
        if found and score > worst_score:
            weak, worst_score, differences = i, score, tuple(found)
    return WheelComparison(tuple(names), top, slowest, weak, differences, margin, max_duty)


def _differences(
    plant: WheelPlant, others: Sequence[WheelPlant], max_duty: float
) -> tuple[list[str], float]:
    """What sets ``plant`` apart from the median of ``others``, and by how much in all."""
    found: list[str] = []
    score = 0.0
    top = plant.top_speed_rad_s(max_duty)
    top_o = float(np.median([q.top_speed_rad_s(max_duty) for q in others]))
    if top < (1.0 - _TOP_SPEED_SHORT) * top_o:
        found.append(f"top speed {top:.2f} rad/s (the others {top_o:.2f})")
        score += (top_o - top) / top_o / _TOP_SPEED_SHORT
    k, k_o = plant.gain_rad_s_per_duty, float(np.median([q.gain_rad_s_per_duty for q in others]))
    if k < (1.0 - _TOP_SPEED_SHORT) * k_o:
        found.append(f"gain K {k:.2f} rad/s per duty (the others {k_o:.2f})")
        score += (k_o - k) / k_o / _TOP_SPEED_SHORT
    for label, attr in (("Coulomb friction", "coulomb_duty"), ("breakaway", "breakaway_duty")):
        mine = getattr(plant, attr)
        theirs = float(np.median([getattr(q, attr) for q in others]))
        if mine > _FRICTION_RATIO * theirs and mine - theirs > _FRICTION_ABS:
            found.append(f"{label} {mine:.1%} duty (the others {theirs:.1%})")
            score += (mine - theirs) / _FRICTION_ABS
    tau = plant.time_constant_s
    tau_o = float(np.median([q.time_constant_s for q in others]))
    if abs(tau - tau_o) > _TAU_APART * tau_o:
        found.append(f"time constant {tau * 1000:.0f} ms (the others {tau_o * 1000:.0f} ms)")
        score += abs(tau - tau_o) / tau_o / _TAU_APART
    return found, score


def speed_limit_warnings(comparison: WheelComparison, settings: Mapping[str, float]) -> list[str]:
    """One warning per setting (``where → value``) above the safe limit."""
    safe = comparison.safe_max_wheel_speed_rad_s
    slow = comparison.names[comparison.slowest]
    top = comparison.top_speeds_rad_s[comparison.slowest]
    return [
        f"{where} = {value:g} rad/s is above what the slowest wheel ({slow}: {top:.2f} rad/s at "
        f"full duty) reaches with {1 - comparison.margin:.0%} headroom for its loop: the "
        f"controller would plan with speeds the wheels cannot make; set it to {safe:g} (tune "
        "--save writes it into the driver: and controller: sections)"
        for where, value in settings.items()
        if value > safe + 1e-9
    ]


@dataclass(frozen=True)
class Placement:
    """One set of gains for all wheels, and what each wheel's loop then is."""

    gains: VelocityLoopGains
    natural_frequency_rad_s: float  # the ω_n placed at (raised above the asked to meet the rule)
    bandwidths_rad_s: tuple[float, ...]  # each wheel's −3 dB bandwidth with ``gains``
    cascade_kp: float  # the pose loop's K_p checked against (0: not checked)
    meets_cascade: bool

    @property
    def slowest(self) -> int:
        return int(np.argmin(self.bandwidths_rad_s))

    @property
    def bandwidth_rad_s(self) -> float:
        """The slowest wheel's bandwidth: the one the controller must respect."""
        return min(self.bandwidths_rad_s)


def slowest_plant(plants: Sequence[WheelPlant]) -> WheelPlant:
    """The plant the feedback gains are placed on: the lowest gain, the longest time constant.

    With kp and ki placed on it, every wheel's ω_n² = K_j·ki/τ_j is at least the asked ω_n²:
    no wheel is slower than the placement.
    """
    return WheelPlant(
        min(pl.gain_rad_s_per_duty for pl in plants),
        max(pl.time_constant_s for pl in plants),
        max(pl.coulomb_duty for pl in plants),
        max(pl.breakaway_duty for pl in plants),
    )


def _gains_at(plants: Sequence[WheelPlant], wn: float, damping: float) -> VelocityLoopGains:
    feedback = place_gains(slowest_plant(plants), wn, damping)
    # The feed-forward on the mean gain: 1/K_min would over-drive the stronger wheels.
    mean_k = float(np.mean([pl.gain_rad_s_per_duty for pl in plants]))
    return VelocityLoopGains.from_wire(
        *VelocityLoopGains(1.0 / mean_k, feedback.kp, feedback.ki).to_wire()
    )


def place_on_wheels(
    plants: Sequence[WheelPlant],
    bandwidth_rad_s: float,
    damping: float,
    cascade_kp: float = 0.0,
    max_natural_frequency_rad_s: float = MAX_PLACEMENT_RAD_S,
) -> Placement:
    """kp, ki on the slowest plant, kff on the mean gain; ω_n raised when needed for the rule.

    With ``cascade_kp`` > 0 every wheel's loop must carry that pose-loop K_p (bandwidth ≥ 3·K_p);
    if the asked ω_n does not give it, the smallest ω_n up to ``max_natural_frequency_rad_s``
    (in 0.5 rad/s steps, while the gains fit SET_GAINS) that does is used; if none does, the
    asked one is kept and ``meets_cascade`` is False. ValueError when the asked placement's gains
    do not fit SET_GAINS (``VelocityLoopGains.to_wire``).
    """
    if not plants:
        raise ValueError("no plants to place gains on")

    def at(wn: float) -> Placement:
        gains = _gains_at(plants, wn, damping)
        widths = tuple(closed_loop_bandwidth(pl, gains) for pl in plants)
        ok = cascade_kp <= 0.0 or cascade_limit_kp(min(widths)) >= cascade_kp - 1e-9
        return Placement(gains, wn, widths, cascade_kp, ok)

    asked = at(bandwidth_rad_s)
    if asked.meets_cascade:
        return asked
    wn = math.floor(bandwidth_rad_s / 0.5) * 0.5 + 0.5
    while wn <= max_natural_frequency_rad_s + 1e-9:
        try:
            raised = at(wn)
        except ValueError:  # gains past what SET_GAINS carries: higher ones would be too
            break
        if raised.meets_cascade:
            return raised
        wn += 0.5
    return asked


def placement_lines(placement: Placement, names: Sequence[str], asked_rad_s: float) -> list[str]:
    """What tune prints about the cascade rule on every wheel."""
    slow = names[placement.slowest]
    width = placement.bandwidth_rad_s
    kp = placement.cascade_kp
    if kp <= 0.0:
        return []
    if not placement.meets_cascade:
        return [
            f"cannot meet the cascade rule: {slow}'s loop (bandwidth {width:.1f} rad/s) carries "
            f"a pose loop K_p up to {cascade_limit_kp(width):.2f} 1/s, below the controller's "
            f"{kp:g}, and no ω_n up to {MAX_PLACEMENT_RAD_S:g} rad/s fixes it: lower the "
            f"controller's kp to {cascade_limit_kp(width):.2f} or less (or fix {slow})"
        ]
    lines = []
    if placement.natural_frequency_rad_s > asked_rad_s + 1e-9:
        lines.append(
            f"ω_n {asked_rad_s:g} rad/s leaves {slow}'s loop too slow for the controller's K_p "
            f"{kp:g}: placed at ω_n {placement.natural_frequency_rad_s:g} rad/s instead"
        )
    lines.append(
        f"cascade rule on every wheel: the slowest loop ({slow}, {width:.1f} rad/s) carries K_p "
        f"up to {cascade_limit_kp(width):.2f} 1/s ≥ the controller's {kp:g}"
    )
    return lines
