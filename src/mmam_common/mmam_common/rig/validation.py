"""The checks of a configuration value, pure (no rclpy): :class:`ParameterError` (the one error
of a wrong configuration value, docs/architecture.md "Errors"), :func:`check_number` and
:func:`check_finite`, and :class:`ParamSpec` with :func:`validate_values` — the one description
of a node's ROS parameters (default, range, unit) that both the node (to declare them with
``ParameterDescriptor`` ranges) and the tests use."""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar, cast

import numpy as np

__all__ = ["ParameterError", "ParamSpec", "check_finite", "check_number", "validate_values", "renamed_keywords",
           "RenamedAttribute"]

_Function = TypeVar("_Function", bound=Callable[..., Any])


class ParameterError(ValueError):
    """A parameter value is missing, malformed, non-finite or out of range.

    The message always starts with the parameter's name.
    """


def check_number(
    name: str,
    value: object,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    above: float | None = None,
    integer: bool = False,
    unit: str = "",
    error: type[ValueError] = ParameterError,
) -> float:
    """The one check of a number from outside (a parameter, an argument, a message value).

    Parameters
    ----------
    name : str
        What the value is; every message starts with it.
    value : object
        A real number (Python or numpy; bool is not a number here).
    minimum, maximum : float, optional
        Inclusive bounds.
    above : float, optional
        Exclusive lower bound (``value > above``).
    integer : bool
        The value must be integral (an int, or a float with no fraction).
    unit : str
        Unit for the messages.
    error : type
        The exception class to raise: :class:`ParameterError` for configuration, the
        package's own error class for data (the rule: docs/architecture.md, "Errors").

    Returns
    -------
    float
        ``float(value)`` (an exact conversion; ``int(...)`` it for an integer).

    Raises
    ------
    error
        ``"<name>: expected a number, got X"``, ``"... expected an integer ..."``,
        ``"<name>: value X is not finite"``, ``"... is below the minimum M <unit>"``,
        ``"... must be > A <unit>"`` or ``"... is above the maximum M <unit>"``.
    """
    kind = "an integer" if integer else "a number"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise error(f"{name}: expected {kind}, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise error(f"{name}: value {value!r} is not finite")
    if integer and not number.is_integer():
        raise error(f"{name}: expected an integer, got {value!r}")
    suffix = f" {unit}" if unit else ""
    if minimum is not None and number < minimum:
        raise error(f"{name}: value {value!r} is below the minimum {minimum}{suffix}")
    if above is not None and not number > above:
        raise error(f"{name}: value {value!r} must be > {above}{suffix}")
    if maximum is not None and number > maximum:
        raise error(f"{name}: value {value!r} is above the maximum {maximum}{suffix}")
    return number


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter of a node: default, closed range, unit and description.

    Nodes declare their parameters from a tuple of these (``mmam_common.ros.ros_params``), with
    a ``ParameterDescriptor`` range; tests call :func:`validate_values` on the same tuple.

    Attributes
    ----------
    name : str
        Parameter name.
    default : float | int | bool | str
        Default value; its Python type is the parameter's type.
    low, high : float, optional
        Inclusive range for numbers (``None``: unbounded on that side).
    unit : str
        SI unit, for the description.
    description : str
        What the parameter does.
    choices : tuple of str, optional
        For a string parameter: the values it may take (empty: any string).
    """

    name: str
    default: float | int | bool | str
    low: float | None = None
    high: float | None = None
    unit: str = ""
    description: str = ""
    choices: tuple[str, ...] = ()

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        kind = type(self.default)
        if kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{self.name}: expected true/false, got {value!r}")
            return value
        if kind is str:
            if not isinstance(value, str):
                raise ParameterError(f"{self.name}: expected a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ParameterError(f"{self.name}: {value!r} is not one of {', '.join(self.choices)}")
            return value
        number = check_number(self.name, value, minimum=self.low, maximum=self.high, integer=kind is int,
                              unit=self.unit)
        return int(number) if kind is int else number


def validate_values(specs: Sequence[ParamSpec], values: Mapping[str, Any]) -> dict[str, Any]:
    """Validate a ``{name: value}`` mapping against ``specs``; fill defaults.

    Raises
    ------
    ParameterError
        Naming the parameter, for an unknown name or a value of the wrong type, non-finite or
        out of range.
    """
    by_name = {spec.name: spec for spec in specs}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ParameterError(f"{unknown[0]}: unknown parameter; known: {', '.join(sorted(by_name))}")
    result = {spec.name: spec.default for spec in specs}
    for name, value in values.items():
        result[name] = by_name[name].check(value)
    return result


def check_finite(name: str, array: Any) -> None:
    """Raise ParameterError naming ``name`` if ``array`` has a non-finite entry."""
    a = np.asarray(array, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name}: has non-finite entries")


def renamed_keywords(**renames: str) -> Callable[[_Function], _Function]:
    """Decorator: the function still takes the old keyword names of its renamed parameters
    (``old="new"``), with a DeprecationWarning; giving both names is a TypeError.

    For a public Python name renamed to follow docs/architecture.md ("Words"), listed with its
    old name in docs/interfaces.md. Not for a function on the 2 ms path (one more call).
    """

    def wrap(function: _Function) -> _Function:
        @functools.wraps(function)
        def call(*args: Any, **kwargs: Any) -> Any:
            for old, new in renames.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(f"{function.__name__}: {old} and {new} given; {old} is the old name of {new}")
                    warnings.warn(f"{function.__name__}: the keyword {old} is deprecated, use {new}",
                                  DeprecationWarning, stacklevel=2)
                    kwargs[new] = kwargs.pop(old)
            return function(*args, **kwargs)

        return cast(_Function, call)

    return wrap


class RenamedAttribute:
    """A class attribute that reads the renamed attribute ``new``, with a DeprecationWarning
    (``sample_time = RenamedAttribute("sample_time_s")`` in a class body). Read-only."""

    def __init__(self, new: str) -> None:
        self.new = new
        self.old = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.old = name

    def __get__(self, instance: Any, owner: type | None = None) -> Any:
        if instance is None:
            return self
        warnings.warn(f"{type(instance).__name__}.{self.old} is deprecated, use {self.new}", DeprecationWarning,
                      stacklevel=2)
        return getattr(instance, self.new)
