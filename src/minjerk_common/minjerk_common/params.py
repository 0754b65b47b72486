"""One parameter schema per node, declared once, validated at start-up and on every set.

In the manner of generate_parameter_library (ros2_controllers' JTC): each node lists
its parameters as :class:`Param` entries (name, default, description, unit, range or
choices, array length, read-only); :class:`ParameterSet` declares them with
``ParameterDescriptor`` ranges, ``read_only`` and ``additional_constraints`` (so
``ros2 param describe`` shows the rules), checks the values the node starts with, and
installs an on-set callback so that ``ros2 param set`` either takes effect or is
refused with the reason (the old value stays). A node passes ``apply``: called with
the validated changes, it makes them take effect or returns a reason to refuse.

A bad value at start-up raises :class:`ParameterError`; :func:`minjerk_common.spin.run`
turns it into one ``[FATAL] ... cannot start: <reason>`` line.

Every parameter is declared with a value, so that ``ros2 param get`` and ``ros2 param
dump`` show what the node runs with (rclpy's GetParameters answers nothing at all when
one name asked for is declared without a value). "Derived" or "off" is a value of its
own, stated in the description (e.g. -1 = from natural_frequency, 0 = no check), so that
a dump loaded back with ``--params-file`` gives the same node without pinning what was
derived. An empty array is no such value: rcl loads ``[]`` from a params file as "not
set", and rclpy cannot tell an empty double array from an empty byte array.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.parameter import Parameter

from .quoting import quote

_TYPES = {
    "bool": Parameter.Type.BOOL, "int": Parameter.Type.INTEGER, "double": Parameter.Type.DOUBLE,
    "string": Parameter.Type.STRING, "bool_array": Parameter.Type.BOOL_ARRAY,
    "int_array": Parameter.Type.INTEGER_ARRAY, "double_array": Parameter.Type.DOUBLE_ARRAY,
    "string_array": Parameter.Type.STRING_ARRAY,
}


class ParameterError(ValueError):
    """A parameter value the node cannot run with; the message says which and why."""


def _infer_type(default) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "double"
    if isinstance(default, str):
        return "string"
    if isinstance(default, (list, tuple)) and default:
        return _infer_type(default[0]) + "_array"
    raise TypeError(f"cannot infer a parameter type from {default!r}; give type=")


@dataclass(frozen=True)
class Param:
    """One parameter, declared with ``default`` unless an override gives another value.

    ``default`` may be a function of the values declared before it (in schema order),
    e.g. a simulator's initial positions from its robot: then give ``type``."""

    name: str
    default: Any
    description: str
    type: str | None = None
    unit: str = ""
    #: inclusive bounds (scalars, and every element of an array)
    range: tuple[float, float] | None = None
    #: strictly above the lower bound of ``range`` (rcl ranges are inclusive)
    exclusive_min: bool = False
    choices: tuple[str, ...] | None = None
    #: allowed array lengths
    length: tuple[int, ...] | None = None
    read_only: bool = False
    #: extra rule: value -> None, or the reason it is refused
    check: Callable[[Any], str | None] | None = None

    @property
    def kind(self) -> str:
        return self.type or _infer_type(self.default)

    def constraints(self) -> str:
        parts = []
        if self.range is not None:
            lo, hi = self.range
            left = "(" if self.exclusive_min else "["
            parts.append(f"{'each value' if self.kind.endswith('_array') else 'value'} in "
                         f"{left}{lo:g}, {hi:g}]")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.length:
            parts.append("length " + " or ".join(str(n) for n in self.length))
        if self.kind in ("double", "double_array"):
            parts.append("finite")
        if self.read_only:
            parts.append("read-only: set at start-up (--params-file)")
        return "; ".join(parts)

    def descriptor(self) -> ParameterDescriptor:
        text = self.description + (f" [{self.unit}]" if self.unit else "")
        d = ParameterDescriptor(name=self.name, type=_TYPES[self.kind].value, description=text,
                                additional_constraints=self.constraints(), read_only=self.read_only)
        if self.range is not None and self.kind == "double":
            d.floating_point_range = [FloatingPointRange(from_value=float(self.range[0]),
                                                         to_value=float(self.range[1]), step=0.0)]
        elif self.range is not None and self.kind == "int":
            d.integer_range = [IntegerRange(from_value=int(self.range[0]), to_value=int(self.range[1]), step=0)]
        return d

    def validate(self, value) -> str | None:
        """None if ``value`` is allowed, else the reason (names the parameter)."""
        if value is None:
            return None  # not set: the node decides what that means
        values = list(value) if self.kind.endswith("_array") else [value]
        if self.length and len(values) not in self.length:
            return (f"{self.name} needs {' or '.join(map(str, self.length))} values, got {len(values)} "
                    f"({quote(list(values))})")
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                return f"{self.name} must be finite, got {v}"
            if self.range is not None and isinstance(v, (int, float)) and not isinstance(v, bool):
                lo, hi = self.range
                low_ok = v > lo if self.exclusive_min else v >= lo
                if not (low_ok and v <= hi):
                    rule = f"> {lo:g}" if self.exclusive_min and hi == math.inf else (
                        f"in {'(' if self.exclusive_min else '['}{lo:g}, {hi:g}]")
                    return f"{self.name} must be {rule}{' ' + self.unit if self.unit else ''}, got {v:g}"
            if self.choices is not None and v not in self.choices:
                return f"{self.name} must be one of {', '.join(self.choices)}, got {quote(v)}"
        if self.check is not None:
            return self.check(value)
        return None


def _as_kind(value, kind: str):
    """A default as the declared type: rclpy infers a parameter's type from its value
    (1 would declare an integer, a numpy array nothing at all)."""
    if kind == "double":
        return float(value)
    if kind == "double_array":
        return [float(x) for x in value]
    if kind.endswith("_array"):
        return list(value)
    return value


def _plain(value):
    """rclpy array values come back as array('d') / lists: make them plain tuples."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return tuple(value)


class ParameterSet:
    """The declared parameters of one node, as validated plain values.

    ``values[name]`` / ``params.name`` is what the node runs with. ``apply(changes,
    values)`` (optional) is called from the on-set callback with the validated changes
    and the would-be values; it makes them take effect and returns None, or returns the
    reason to refuse them (nothing changes then).
    """

    def __init__(self, node, schema: Sequence[Param],
                 apply: Callable[[Mapping[str, Any], Mapping[str, Any]], str | None] | None = None):
        self.node = node
        self.schema = {p.name: p for p in schema}
        self._apply = apply
        values = {}
        for p in schema:
            default = p.default(dict(values)) if callable(p.default) else p.default
            if default is None or (isinstance(default, (list, tuple)) and not default):
                raise TypeError(f"parameter {p.name} has no default value: every parameter is declared with "
                                "one (a non-empty one for arrays)")
            try:
                node.declare_parameter(p.name, _as_kind(default, p.kind), p.descriptor())
                try:
                    values[p.name] = _plain(node.get_parameter(p.name).value)
                except ParameterUninitializedException:
                    raise ParameterError(
                        f"parameter {p.name} is given without a value (an empty list [] in a params file loads "
                        f"as not set): leave it out for its default {_plain(default)!r}") from None
            except ParameterError:
                raise
            except ParameterException as e:
                raise ParameterError(f"parameter {p.name}: {e}") from None
            except Exception as e:  # rclpy raises plain exceptions for some type clashes
                raise ParameterError(f"parameter {p.name}: {type(e).__name__}: {e}") from None
            reason = p.validate(values[p.name])
            if reason:
                raise ParameterError(f"parameter {reason}")
        self.values: dict[str, Any] = values
        node.add_on_set_parameters_callback(self._on_set)

    def __getattr__(self, name):
        try:
            return self.__dict__["values"][name]
        except KeyError:
            raise AttributeError(name) from None

    def __getitem__(self, name):
        return self.values[name]

    def as_dict(self) -> dict[str, Any]:
        """The values in force, JSON-friendly (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.values.items()}

    def _on_set(self, parameters) -> SetParametersResult:
        changes = {}
        for prm in parameters:
            spec = self.schema.get(prm.name)
            if spec is None:
                continue  # rclpy's own (use_sim_time, ...): not ours to judge
            if spec.read_only:
                return SetParametersResult(successful=False, reason=f"{prm.name} is read-only: "
                                           "it is fixed at start-up (--params-file)")
            value = _plain(prm.value)
            reason = spec.validate(value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changes[prm.name] = value
        if not changes:
            return SetParametersResult(successful=True)
        new = dict(self.values)
        new.update(changes)
        if self._apply is not None:
            try:
                reason = self._apply(changes, new)
            except Exception as e:  # noqa: BLE001 - a refusal, never a crash of the node
                reason = f"{type(e).__name__}: {e}"
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        self.values = new
        return SetParametersResult(successful=True)
