"""The dynamic plant's physical parameters from a YAML file and ``key=value`` options.

So a user can rehearse *their* robot (the coupled twin, docs/firmware-sim.md, or
``DynamicPlant``): the keys are the physical fields of ``DynamicPlantConfig``, in its SI units,
and anything not given keeps its default. The file is a flat mapping, e.g.::

    mass_kg: 20.0                       # kg
    viscous_friction_nm_s_per_rad: 2e-3 # N·m·s/rad at the wheel shaft
    coulomb_friction_nm: 0.1            # N·m
    static_friction_nm: [0.16, 0.16, 0.3]  # N·m, >= coulomb_friction_nm; wheel 3 is worn

A motor's or drive train's parameter (``PER_WHEEL_PARAMETERS``) takes one number, meaning all
three wheels, or a list of three, wheel 1 first; the base's own (mass, yaw inertia, the supply)
take one number. ``config/dynamic_plant.yaml`` lists every key with its default. Options
(``mass_kg=20``, ``static_friction_nm=0.16,0.16,0.3``) are applied after the file. The board's
own settings (loop rate, speed window, gains, wheel-speed clamp, encoder) are not plant
parameters: on the twin the firmware decides them, and asking for one here is an error that says
so. A bad value is refused with its key, and the wheel for a list ("coulomb_friction_nm[wheel
3] must be a finite number >= 0, got -1.0").
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import replace
from pathlib import Path

from omni_base.sim.dynamic_config import (
    PER_WHEEL_PARAMETERS,
    PHYSICAL_PARAMETERS,
    DynamicPlantConfig,
    WheelValue,
    wheel_label,
)

PLANT_PARAMETER_UNITS: dict[str, str] = {
    "mass_kg": "kg",
    "yaw_inertia_kg_m2": "kg·m²",
    "supply_voltage_v": "V",
    "armature_resistance_ohm": "Ω",
    "armature_inductance_h": "H (neglected by the model)",
    "torque_constant_nm_per_a": "N·m/A",
    "back_emf_v_s_per_rad": "V·s/rad",
    "gear_ratio": "motor turns per wheel turn",
    "rotor_inertia_kg_m2": "kg·m² (motor side)",
    "wheel_inertia_kg_m2": "kg·m²",
    "viscous_friction_nm_s_per_rad": "N·m·s/rad at the wheel shaft",
    "coulomb_friction_nm": "N·m at the wheel shaft",
    "static_friction_nm": "N·m breakaway, >= coulomb_friction_nm",
    "floor_friction_coefficient": "floor's friction coefficient μ (.inf: rigid, no slip)",
    "traction_slip_speed_m_s": "m/s of slip from rolling to sliding",
    "substep_s": "s, the integrator's substep",
}
"""Every key a parameter file or option may set, with its unit."""

PLANT_PARAMETER_KEYS: tuple[str, ...] = tuple(PLANT_PARAMETER_UNITS)
WHEELS = 3  # a per-wheel list: wheels 1, 2, 3 (the twin's firmware drives three)
_BOARD_KEYS = (
    "max_wheel_speed_rad_s",
    "velocity_gains",
    "loop_rate_hz",
    "speed_window_ticks",
    "encoder",
    "initial_encoder_count",
)
assert set(PHYSICAL_PARAMETERS) <= set(PLANT_PARAMETER_KEYS)


class PlantParameterError(ValueError):
    """A parameter file or option that does not describe a plant (the message says why)."""


def _value(key: str, value: object, where: str) -> WheelValue:
    """One number, or for a per-wheel key a list of ``WHEELS`` ("a,b,c" or "[a, b, c]" in an
    option's text)."""
    shown = value
    if isinstance(value, str) and "," in value:
        value = [v.strip() for v in value.strip().removeprefix("[").removesuffix("]").split(",")]
    if not isinstance(value, list | tuple):
        return _number(key, value, where)
    if key not in PER_WHEEL_PARAMETERS:
        raise PlantParameterError(
            f"{where}{key}: one number for the whole base, got {shown!r} (a list is for the "
            f"motor and drive-train keys: {', '.join(PER_WHEEL_PARAMETERS)})"
        )
    if len(value) != WHEELS:
        raise PlantParameterError(
            f"{where}{key}: one number (every wheel) or a list of {WHEELS} (wheels 1 to "
            f"{WHEELS}), got {len(value)} values: {shown!r}"
        )
    return tuple(_number(wheel_label(key, i), v, where) for i, v in enumerate(value))


def _number(key: str, value: object, where: str) -> float:
    if isinstance(value, bool):
        raise PlantParameterError(f"{where}{key}: expected a number (SI units), got {value!r}")
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise PlantParameterError(
                f"{where}{key}: expected a number (SI units), got {value!r}"
            ) from None
    rigid = key == "floor_friction_coefficient" and value == math.inf  # the rigid contact
    if not isinstance(value, int | float) or not (math.isfinite(value) or rigid):
        raise PlantParameterError(f"{where}{key}: expected a finite number, got {value!r}")
    return float(value)


def _check_key(key: str, where: str) -> None:
    if key in PLANT_PARAMETER_KEYS:
        return
    if key in _BOARD_KEYS:
        raise PlantParameterError(
            f"{where}{key!r} is the motor board's setting (the firmware's), not a plant parameter"
        )
    raise PlantParameterError(
        f"{where}unknown plant parameter {key!r}; the keys are: {', '.join(PLANT_PARAMETER_KEYS)}"
    )


def parse_plant_param(text: str) -> tuple[str, WheelValue]:
    """One ``key=value`` option, e.g. ``mass_kg=20`` or ``coulomb_friction_nm=0.05,0.05,0.1``."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise PlantParameterError(f"plant parameter {text!r}: expected KEY=VALUE, e.g. mass_kg=20")
    _check_key(key, "")
    return key, _value(key, value.strip(), "")


def read_plant_parameters(path: str | Path) -> dict[str, WheelValue]:
    """The parameters of a YAML file (a flat mapping of keys to numbers or, per wheel, lists
    of three; empty: none)."""
    try:
        import yaml
    except ImportError as exc:  # pragma: no cover - pyyaml is a dependency
        raise PlantParameterError(f"{path}: reading it needs PyYAML (python3-yaml)") from exc
    where = f"{path}: "
    try:
        document = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise PlantParameterError(f"{where}cannot read: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        raise PlantParameterError(f"{where}not valid YAML: {exc}") from exc
    if document is None:
        return {}
    if not isinstance(document, Mapping):
        raise PlantParameterError(f"{where}expected a mapping of plant parameters to numbers")
    values = {}
    for key, value in document.items():
        _check_key(str(key), where)
        values[str(key)] = _value(str(key), value, where)
    return values


def with_plant_parameters(
    base: DynamicPlantConfig, values: Mapping[str, WheelValue], where: str = ""
) -> DynamicPlantConfig:
    """``base`` with these parameters replaced; the config's own checks name the bad value."""
    for key in values:
        _check_key(key, where)
    try:
        return replace(base, **dict(values))
    except ValueError as exc:
        raise PlantParameterError(f"{where}{exc}") from exc


def load_plant_config(
    path: str | Path | None = None,
    options: Iterable[str] = (),
    base: DynamicPlantConfig | None = None,
) -> DynamicPlantConfig:
    """A ``DynamicPlantConfig``: ``base`` (default: the defaults), then the file, then options."""
    values: dict[str, WheelValue] = {}
    if path is not None:
        values.update(read_plant_parameters(path))
    for option in options:
        key, value = parse_plant_param(option)
        values[key] = value
    where = f"{path}: " if path is not None and not options else ""
    return with_plant_parameters(DynamicPlantConfig() if base is None else base, values, where)
