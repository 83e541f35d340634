"""Declare a node's ROS parameters from :class:`mmam_common.rig.validation.ParamSpec` tuples.

The same spec tuple drives the ``ParameterDescriptor`` (description and range) and the
pure validation (:func:`mmam_common.rig.validation.validate_values`) that the tests call.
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
from rclpy.node import Node
from rclpy.parameter import Parameter

from mmam_common.rig.validation import ParameterError, ParamSpec, validate_values


def descriptor_for(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of one spec: description with unit, and its range."""
    text = spec.description + (f" [{spec.unit}]" if spec.unit else "")
    if spec.choices:
        text += f" (one of: {', '.join(spec.choices)})"
    descriptor = ParameterDescriptor(description=text)
    kind = type(spec.default)
    if kind in (int, float) and kind is not bool and (spec.low is not None or spec.high is not None):
        big = 1e300 if kind is float else 2**62
        low = spec.low if spec.low is not None else -big
        high = spec.high if spec.high is not None else big
        if kind is float:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
            ]
        else:
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
    return descriptor


def declare_and_read(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare every parameter of ``specs`` on ``node`` and return validated values.

    Raises
    ------
    ParameterError
        If an override (command line or YAML) fails validation, naming the parameter.
    """
    values = {}
    for spec in specs:
        if node.has_parameter(spec.name):
            values[spec.name] = node.get_parameter(spec.name).value
            continue
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor_for(spec))
        except Exception as exc:  # rclpy raises several types for out-of-range/wrong-type
            raise ParameterError(f"{spec.name}: {exc}") from None
        values[spec.name] = param.value
    return validate_values(specs, values)


def on_change(
    node: Node,
    specs: Sequence[ParamSpec],
    current: Callable[[], Mapping[str, Any]],
    apply: Callable[[dict[str, Any]], None],
) -> None:
    """Register a set-parameters callback that validates, then applies, or refuses.

    ``apply`` gets the full new value dict; if it raises ParameterError (or ValueError) the
    change is refused with that message and the node keeps its old values.
    """
    names = {spec.name for spec in specs}

    def callback(params: list[Parameter]) -> SetParametersResult:
        proposed = dict(current())
        for p in params:
            if p.name in names:
                proposed[p.name] = p.value
        try:
            checked = validate_values(specs, proposed)
            apply(checked)
        except (ParameterError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)


def apply_or_refuse(
    node: Node,
    specs: Sequence[ParamSpec],
    values: dict[str, Any],
    setters: Mapping[str, Callable[[Any], None]],
) -> None:
    """Run-time changes: the parameters in ``setters`` are applied, every other one refused.

    A node never answers "successful" to a change it ignores (docs/reliability.md,
    "Parameters"): a change of a parameter with a setter is validated (its spec), applied by
    the setter and written into ``values``; a change of any other parameter of ``specs`` is
    refused with ``"<name>: cannot be changed at run time (restart the node)"``.
    """

    def apply(proposed: dict[str, Any]) -> None:
        changed = sorted(k for k in proposed if proposed[k] != values[k])
        fixed = [k for k in changed if k not in setters]
        if fixed:
            raise ParameterError(
                f"{fixed[0]}: cannot be changed at run time (restart the node); "
                f"run-time parameters: {', '.join(sorted(setters)) or 'none'}"
            )
        for name in changed:
            setters[name](proposed[name])
            values[name] = proposed[name]

    on_change(node, specs, lambda: values, apply)
