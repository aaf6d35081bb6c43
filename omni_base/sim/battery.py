"""A battery for the coupled twin: open-circuit voltage falling with the charge drawn, and an
internal resistance, so the supply sags under the motors' current (docs/firmware-sim.md).

The H-bridges are averaged as in ``omni_base.sim.dynamics`` (D4): wheel i's terminals see
``d_i·V`` and its armature carries ``I_i = (d_i·V − e_i) / R_a``, ``e_i`` the motor's back EMF,
of which the battery supplies ``d_i·I_i`` (the bridge connects it for the duty's share of each
PWM period). With ``V = OCV − R_int·I_battery`` the terminal voltage is, in closed form,

    V = (OCV − R_int·I_idle + R_int·Σ d_i·e_i / R_a) / (1 + R_int·Σ d_i² / R_a).

The open-circuit voltage is linear in the charge left, from ``full_v`` to ``empty_v``, and
stays at ``empty_v`` below that.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

SECONDS_PER_HOUR = 3600.0


@dataclass(frozen=True)
class BatteryConfig:
    """A 3S lithium pack by default (12.6 V full, 9.6 V empty), SI units."""

    full_v: float = 12.6  # open-circuit voltage when full (4.2 V a cell)
    empty_v: float = 9.6  # open-circuit voltage when empty (3.2 V a cell)
    capacity_ah: float = 5.0
    internal_resistance_ohm: float = 0.08  # the pack, its wiring and connectors
    initial_charge: float = 1.0  # share of the capacity left at the start, 0 … 1
    idle_current_a: float = 0.0  # drawn whatever the motors do (board, computer)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f"battery {f.name} must be finite and >= 0, got {value!r}")
        if not self.full_v > self.empty_v > 0.0:
            raise ValueError(
                f"battery needs full_v > empty_v > 0, got {self.full_v}, {self.empty_v}"
            )
        if self.capacity_ah <= 0.0:
            raise ValueError(f"battery capacity_ah must be > 0, got {self.capacity_ah!r}")
        if self.initial_charge > 1.0:
            raise ValueError(f"battery initial_charge must be 0 … 1, got {self.initial_charge!r}")


def battery_config_from_options(items: Sequence[str]) -> BatteryConfig:
    """``KEY=VALUE`` options (the command line's ``--battery-param``) as a BatteryConfig."""
    known = {f.name for f in fields(BatteryConfig)}
    values: dict[str, float] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in known:
            raise ValueError(
                f"battery parameter {item!r}: expected KEY=VALUE, KEY one of {sorted(known)}"
            )
        try:
            values[key] = float(text)
        except ValueError:
            raise ValueError(f"battery parameter {key}: not a number: {text!r}") from None
    return BatteryConfig(**values)


class Battery:
    """State: the charge drawn since the start (coulombs)."""

    def __init__(self, config: BatteryConfig | None = None) -> None:
        self.config = BatteryConfig() if config is None else config
        self.drawn_c = (
            (1.0 - self.config.initial_charge) * self.config.capacity_ah * SECONDS_PER_HOUR
        )
        self.voltage_v = self.open_circuit_v  # terminal voltage, as last computed
        self.current_a = 0.0  # battery current, as last computed

    @property
    def charge_left(self) -> float:
        """Share of the capacity left, 0 … 1."""
        capacity_c = self.config.capacity_ah * SECONDS_PER_HOUR
        return min(1.0, max(0.0, 1.0 - self.drawn_c / capacity_c))

    @property
    def open_circuit_v(self) -> float:
        c = self.config
        return c.empty_v + (c.full_v - c.empty_v) * self.charge_left

    def terminal_v(
        self,
        duty: Sequence[float],
        back_emf_v: Sequence[float],
        armature_resistance_ohm: float | Sequence[float],
        enabled: bool,
    ) -> float:
        """The terminal voltage with these signed duties and motor back EMFs (module docstring;
        the armature resistance one for all motors or one per motor); also sets ``voltage_v``
        and ``current_a``."""
        c = self.config
        r = c.internal_resistance_ohm
        if isinstance(armature_resistance_ohm, int | float):
            ra = [float(armature_resistance_ohm)] * len(duty)
        else:
            ra = [float(v) for v in armature_resistance_ohm]
        # Σ d_i²/R_a,i and Σ d_i·e_i/R_a,i (with one R_a: the module docstring's sums over R_a)
        d2 = sum(d * d / a for d, a in zip(duty, ra)) if enabled else 0.0
        de = sum(d * e / a for d, e, a in zip(duty, back_emf_v, ra)) if enabled else 0.0
        v = (self.open_circuit_v - r * c.idle_current_a + r * de) / (1.0 + r * d2)
        self.voltage_v = v
        self.current_a = c.idle_current_a + (v * d2 - de)
        return v

    def draw(self, dt_s: float) -> None:
        """Take ``current_a`` for ``dt_s`` (negative: regeneration charges it back)."""
        self.drawn_c += self.current_a * dt_s
