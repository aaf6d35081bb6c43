"""One parameter of a node's table (``ParamSpec``) and the helpers every table uses (no rclpy).

The tables themselves are ``parameter_spec`` (shared, controller, sim_driver),
``heading_parameters`` (the gyro) and ``driver_parameters`` (the hardware driver); this module
is what they share, so that they can build on each other without an import circle.
"""

from __future__ import annotations

import array
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

Scalar = bool | int | float | str
Value = Scalar | tuple[bool, ...] | tuple[int, ...] | tuple[float, ...] | tuple[str, ...]


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, default (its type is the parameter's type), range and mutability.

    ``minimum``/``maximum`` become a floating_point_range or integer_range that rclpy enforces on
    declare and on set (scalars only); arrays and cross-field rules are checked by the builders.
    """

    name: str
    default: Value
    description: str
    minimum: float | int | None = None
    maximum: float | int | None = None
    read_only: bool = False
    constraints: str = ""

    def __post_init__(self) -> None:
        if (self.minimum is None) != (self.maximum is None):
            raise ValueError(f"{self.name}: give both minimum and maximum or neither")
        if isinstance(self.default, list):
            raise TypeError(f"{self.name}: use a tuple default so the spec stays immutable")
        if isinstance(self.default, tuple) and not self.default:
            raise ValueError(f"{self.name}: an empty default has no type for rclpy to infer")

    @property
    def type_name(self) -> str:
        """ROS parameter type as `ros2 param describe` prints it."""
        d = self.default
        base = type(d[0] if isinstance(d, tuple) else d)
        name = {bool: "bool", int: "integer", float: "double", str: "string"}[base]
        return f"{name} array" if isinstance(d, tuple) else name

    @property
    def ros_default(self) -> Any:
        """The default as rclpy wants it (lists, not tuples)."""
        return list(self.default) if isinstance(self.default, tuple) else self.default


def integers_as_declared_double(spec: ParamSpec, value: Any) -> Any:
    """``value`` as the double (array) ``spec`` declares when it is an integer (array), else None.

    ``kp: [6, 6, 6]`` in a params file is an integer array to rcl; a person means 6.0. Both the
    params file (at declare time) and ``ros2 param set`` (pre-set callback) take it so.
    """
    default = spec.default
    if not isinstance(default[0] if isinstance(default, tuple) else default, float):
        return None

    def is_int(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if isinstance(default, tuple):
        # rclpy hands integer arrays over as array.array('q') or lists: any sized sequence.
        if isinstance(value, str | bytes) or not hasattr(value, "__len__"):
            return None
        if len(value) and all(is_int(v) for v in value):
            return [float(v) for v in value]
        return None
    return float(value) if is_int(value) else None


def specs_by_name(specs: Iterable[ParamSpec]) -> dict[str, ParamSpec]:
    out: dict[str, ParamSpec] = {}
    for spec in specs:
        if spec.name in out:
            raise ValueError(f"parameter {spec.name} listed twice")
        out[spec.name] = spec
    return out


def defaults(specs: Iterable[ParamSpec]) -> dict[str, Value]:
    return {s.name: s.default for s in specs}


def check_scalar_ranges(specs: Sequence[ParamSpec], values: Mapping[str, Any]) -> None:
    """The range checks rclpy applies, for callers that build configs without rclpy."""
    for spec in specs:
        if spec.minimum is None or spec.name not in values:
            continue
        value = values[spec.name]
        if not spec.minimum <= value <= spec.maximum:
            raise ValueError(f"{spec.name}={value!r} is outside [{spec.minimum}, {spec.maximum}]")


# --- documentation ------------------------------------------------------------------------------
def format_default(value: Value) -> str:
    """A value as the docs and logs write it: true/false, [a, b, c] for any array (a tuple
    default, a list from a params file, rclpy's array('d') from a live set), "text"."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (tuple, list, array.array)):
        return "[" + ", ".join(format_default(v) for v in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def describe_changes(changed: Mapping[str, Any]) -> str:
    """``kp=[6.0, 6.0, 6.0], law="saturated"``: one form whatever rclpy handed over (issue
    16.10: the log showed ``array('d', …)`` for some changes and lists for others)."""
    return ", ".join(f"{name}={format_default(value)}" for name, value in changed.items())


def markdown_table(specs: Iterable[ParamSpec]) -> str:
    """The parameter table the README shows (generated: a test compares it with the file)."""
    rows = [
        "| parameter | type | default | range | live | description |",
        "|---|---|---|---|---|---|",
    ]
    for s in specs:
        rng = f"[{s.minimum}, {s.maximum}]" if s.minimum is not None else ""
        if s.constraints:
            rng = f"{rng}; {s.constraints}" if rng else s.constraints
        live = "no" if s.read_only else "yes"
        rows.append(
            f"| `{s.name}` | {s.type_name} | `{format_default(s.default)}` | {rng} | {live} "
            f"| {s.description} |"
        )
    return "\n".join(rows)
