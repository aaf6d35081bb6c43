"""rclpy side of the parameter table: declare with descriptors, validate and apply live changes.

Checked against Jazzy rclpy (rclpy/rclpy/node.py): ``declare_parameter(name, value, descriptor)``
runs the on-set and post-set callbacks but never the pre-set ones; ``set_parameters`` runs
pre-set → descriptor checks (type, read_only, floating_point_range / integer_range) → on-set →
post-set. A double parameter set with an integer fails the type check, so the pre-set callback
turns integers into doubles for double-typed specs (``ros2 param set /controller kp "[6, 6, 6]"``
then works). A params file's values are rclpy's overrides, applied at declare time before any
callback, so ``declare`` converts an integer override of a double the same way (``kp: [6, 6, 6]``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter

from omni_base.nodes.plumbing.parameter_spec import (
    ParamSpec,
    describe_changes,
    integers_as_declared_double,
    specs_by_name,
)
from omni_base.nodes.plumbing.runtime import naming_config_errors

# Validates the complete set of values (raising ValueError with the reason) ...
Validator = Callable[[Mapping[str, Any]], None]
# ... and applies them; the second argument names the parameters that changed.
Applier = Callable[[Mapping[str, Any], frozenset[str]], None]


def descriptor_for(spec: ParamSpec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(
        description=spec.description,
        additional_constraints=spec.constraints,
        read_only=spec.read_only,
    )
    if spec.minimum is not None:
        if isinstance(spec.default, float):
            descriptor.floating_point_range = [
                FloatingPointRange(
                    from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0
                )
            ]
        elif isinstance(spec.default, int) and not isinstance(spec.default, bool):
            descriptor.integer_range = [
                IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=0)
            ]
    return descriptor


def declare(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node`` and return the effective values (overrides applied)."""
    values: dict[str, Any] = {}
    # rclpy keeps the params file's and -p values here (rclpy/node.py, Jazzy) until declared.
    overrides = getattr(node, "_parameter_overrides", {})
    for spec in specs:
        override = overrides.get(spec.name)
        as_double = None if override is None else integers_as_declared_double(spec, override.value)
        try:
            if as_double is not None:
                param = node.declare_parameter(
                    spec.name, as_double, descriptor_for(spec), ignore_override=True
                )
            else:
                param = node.declare_parameter(spec.name, spec.ros_default, descriptor_for(spec))
        except InvalidParameterTypeException as exc:
            # The usual cause: `kp: [5, 5, 5]` in YAML where `[5.0, 5.0, 5.0]` was meant.
            raise ValueError(
                f"parameter '{spec.name}' must be of type {spec.type_name} "
                f"(e.g. {spec.ros_default!r}); check the params file: {exc}"
            ) from exc
        values[spec.name] = param.value
    return values


class LiveParameters:
    """The node's parameters as one validated dict, updated by accepted live changes.

    ``validate`` must build the node's configs from a complete dict (raising ValueError on any
    bad value); it runs once at start-up (a bad params file stops the node with its reason) and
    on every change, with the current values merged with the proposed ones, so cross-field rules
    (one sign per wheel angle, …) hold. ``apply`` runs after the change was accepted.
    """

    def __init__(
        self, node: Node, specs: Sequence[ParamSpec], validate: Validator, apply: Applier
    ) -> None:
        self._node = node
        self._specs = specs_by_name(specs)
        self._validate = validate
        self._apply = apply
        with naming_config_errors(node):  # a fatal line that names the node, not its class
            self.values: dict[str, Any] = declare(node, specs)
            validate(self.values)
        # Registered after declaring: declare_parameter would otherwise run them on partial state.
        node.add_pre_set_parameters_callback(self._pre_set)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def _pre_set(self, parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for p in parameters:
            spec = self._specs.get(p.name)
            as_double = None if spec is None else integers_as_declared_double(spec, p.value)
            if as_double is not None:
                kind = Parameter.Type.DOUBLE_ARRAY if isinstance(as_double, list) else None
                p = Parameter(p.name, kind or Parameter.Type.DOUBLE, as_double)
            out.append(p)
        return out

    def _on_set(self, parameters: list[Parameter]) -> SetParametersResult:
        proposed = {p.name: p.value for p in parameters if p.name in self._specs}
        if not proposed:  # not ours (use_sim_time, qos overrides): leave them to their owners
            return SetParametersResult(successful=True)
        try:
            self._validate({**self.values, **proposed})
        except (ValueError, TypeError) as exc:
            reason = f"rejected {sorted(proposed)}: {exc}"
            self._node.get_logger().warning(reason)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _post_set(self, parameters: list[Parameter]) -> None:
        changed = {p.name: p.value for p in parameters if p.name in self._specs}
        if not changed:
            return
        self.values.update(changed)
        try:
            self._apply(self.values, frozenset(changed))
        except Exception as exc:  # a parameter service call must never raise
            self._node.get_logger().error(f"applying {sorted(changed)} failed: {exc}")
            return
        self._node.get_logger().info(f"parameters changed: {describe_changes(changed)}")
