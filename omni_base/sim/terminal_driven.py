"""The dynamic base driven at its motor terminals: the model's entry point for an outside board.

``TerminalDrivenBase`` is ``omni_base.sim.dynamics``'s plant (the same ``DynamicsCore`` physics,
D1–D9 of docs/design.md) without the Python rendering of the motor board: whoever drives it, the
firmware in simavr for the coupled twin (docs/firmware-sim.md), gives the signed duties and the
driver enable and reads the wheels back.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.sim.battery import Battery
from omni_base.sim.dynamics import (
    NS_PER_S,
    DynamicPlantConfig,
    DynamicsCore,
    seconds_to_ns,
    wheel_index,
)

_ORIGIN = Pose2D(0.0, 0.0, 0.0)


def _no_board_loop(targets: np.ndarray, measured: np.ndarray) -> np.ndarray:
    raise RuntimeError("a terminal-driven base has no board loop: its duties are set from outside")


class TerminalDrivenBase:
    """One dynamic base driven at its motor terminals: the board and its loop are outside.

    The plant of ``DynamicPlant`` (the same ``DynamicsCore`` physics, D1–D9) without the Python
    rendering of the board: whoever drives it, the firmware in simavr for the coupled twin,
    gives per wheel the signed PWM duty (duty × direction, so the terminal voltage is
    duty·V_supply, D4) and the driver enable (off: the terminals are open, the wheels coast), and
    reads the wheel angles back. ``save``/``restore`` let the driver take back part of a step
    when its inputs change inside it.
    """

    def __init__(
        self,
        geometry: BaseGeometry,
        config: DynamicPlantConfig | None = None,
        pose: Pose2D = _ORIGIN,
        battery: Battery | None = None,
    ) -> None:
        config = DynamicPlantConfig() if config is None else config
        if not isinstance(config, DynamicPlantConfig):
            raise TypeError(f"config must be a DynamicPlantConfig, got {config!r}")
        start = [float(v) for v in pose]
        if not all(math.isfinite(v) for v in start):
            raise ValueError(f"pose must be finite, got {pose!r}")
        self.geometry = geometry
        self.config = config
        self.core = DynamicsCore(geometry, config, np.array([start]), _no_board_loop)
        self.core.enabled[:] = False  # a board at power-up holds its drivers off
        # With a battery the supply is its terminal voltage, recomputed at each drive/hold from
        # the duties and the motors' back EMF and held over it (omni_base.sim.battery).
        self.battery = battery
        if battery is not None:
            self.core.set_supply_voltage(battery.open_circuit_v)
        n = self.core.n
        emf = zip(
            config.wheel_values("back_emf_v_s_per_rad", n), config.wheel_values("gear_ratio", n)
        )
        self._emf_v_per_rad = [k_e * gear for k_e, gear in emf]  # at the wheel shaft, per wheel
        self._armature_ohm = config.wheel_values("armature_resistance_ohm", n)

    @property
    def supply_v(self) -> float:
        """The H-bridges' supply now: the battery's terminal voltage, or the configured one."""
        return float(self.core.supply_voltage_v[0])

    def _update_supply(self) -> None:
        battery = self.battery
        if battery is None:
            return
        emf = [k * w for k, w in zip(self._emf_v_per_rad, self.core.wheel_speeds[0])]
        self.core.set_supply_voltage(
            battery.terminal_v(self.core.duty[0].tolist(), emf, self._armature_ohm, self.enabled)
        )

    def _advance_ns(self, dt_ns: int) -> None:
        self._update_supply()
        self.core.advance_physics_ns(dt_ns)
        if self.battery is not None:
            self.battery.draw(dt_ns / NS_PER_S)

    def drive(self, duty: Sequence[float], enabled: bool, dt_s: float) -> None:
        """Hold these signed duties (clamped to ±1) and the enable for ``dt_s`` seconds."""
        values = np.array([[float(d) for d in duty]])
        if values.shape != (1, self.core.n) or not np.all(np.isfinite(values)):
            raise ValueError(f"expected {self.core.n} finite duties, got {duty!r}")
        if not 0.0 <= dt_s < math.inf:
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
        self.core.duty = np.clip(values, -1.0, 1.0)
        self.core.enabled[:] = bool(enabled)
        self._update_supply()
        if dt_s > 0.0:
            self._advance_ns(seconds_to_ns(dt_s))

    def hold(self, dt_s: float) -> None:
        """Advance ``dt_s`` (to the ns) with the inputs as they are."""
        if dt_s > 0.0:
            self.hold_ns(seconds_to_ns(dt_s))

    def hold_ns(self, dt_ns: int) -> None:
        """Advance exactly ``dt_ns`` nanoseconds with the inputs as they are."""
        if dt_ns <= 0:
            return
        core = self.core
        if (
            core.stuck.all()
            and not core.twist.any()
            and not (core.enabled.any() and core.duty.any())
        ):
            # At rest and undriven: every substep would solve to zero holding torque, keep the
            # wheels stuck (D5) and move nothing, so only the time moves (exactly).
            core.t_ns += dt_ns
            if self.battery is not None:
                self._update_supply()
                self.battery.draw(dt_ns / NS_PER_S)
            return
        self._advance_ns(dt_ns)

    def stall_wheel(self, index: int, stalled: bool = True) -> None:
        """Hold wheel ``index`` (0 = wheel 1) at rest whatever its motor does (a jammed drive
        train), or release it (``DynamicsCore.stall_wheel``)."""
        self.core.stall_wheel(0, wheel_index(index, self.core.n), stalled)

    @property
    def stalled_wheels(self) -> tuple[bool, ...]:
        return tuple(bool(s) for s in self.core.locked[0])

    def save(self) -> tuple[np.ndarray | int | float, ...]:
        state = self.core.save_state()
        if self.battery is None:
            return state
        return (*state, self.battery.drawn_c)  # the charge drawn is part of the state too

    def restore(self, state: tuple[np.ndarray | int | float, ...]) -> None:
        if self.battery is not None:
            *state, drawn = state  # type: ignore[assignment]
            self.battery.drawn_c = float(drawn)  # type: ignore[arg-type]
        self.core.restore_state(tuple(state))
        # The terminal voltage is a function of the state restored (duties, enable, speeds,
        # charge): recompute it, or a view restored into a new object and read at once (the
        # step's very start) reports that object's open-circuit voltage instead.
        self._update_supply()

    @property
    def duty(self) -> tuple[float, ...]:
        return tuple(float(d) for d in self.core.duty[0])

    @property
    def enabled(self) -> bool:
        return bool(self.core.enabled[0])

    @property
    def t_s(self) -> float:
        return self.core.t_s

    @property
    def t_ns(self) -> int:
        """Simulated time in whole nanoseconds (exact)."""
        return self.core.t_ns

    @property
    def pose(self) -> Pose2D:
        """True pose (world frame, heading unwrapped)."""
        return Pose2D(*(float(v) for v in self.core.pose[0]))

    @property
    def body_twist(self) -> Velocity2D:
        return Velocity2D(*(float(v) for v in self.core.twist[0]))

    @property
    def wheel_angles_rad(self) -> tuple[float, ...]:
        return tuple(float(a) for a in self.core.wheel_angles[0])

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, ...]:
        return tuple(float(w) for w in self.core.wheel_speeds[0])
