"""One source per ROS parameter: name, default, unit, range and description.

Each node module defines its parameters once, as a tuple of :class:`ParameterSpec`
(``PARAMETERS``). From that table

- the node declares them (:func:`declare_parameters`), each with a ``ParameterDescriptor``
  that carries the description, the unit, the range and ``read_only``, and refuses at start a
  value outside the range or the choices, a non-finite number, or one beyond its unit's bound
  (:func:`check_parameter_value`), so every node gets the same checks;
- the example parameter files (``config/<node>_params.yaml``, ``hil_params.yaml``) are rendered
  (:func:`render_parameter_file`) and a test holds the shipped files equal to the rendering;
- a ROS 2 parameter file can be read and checked against the tables
  (:func:`read_parameter_file`, :func:`check_parameter_file`);
- a parameter with ``read_only=False`` applies at run time: :func:`live_parameter_callback`
  checks a ``ros2 param set`` against its spec before the node applies it, and refuses it with
  a reason otherwise (rclpy refuses a read-only one itself, from its descriptor);
- its ``while_running`` policy says what may change while a run is active
  (:data:`WHILE_RUNNING`): tuning anything in range, a safety limit only tighter, a safe
  voltage only nearer 0 V (:func:`check_running_change`); the description says it.

This module imports rclpy only inside :func:`declare_parameters`, so the tables can be read
without ROS. docs/conventions.md lists how parameters are named and documented.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rfl_plant_sim.common.bounds import PARAMETER_UNIT_BOUNDS
from rfl_plant_sim.common.errors import RflError
from rfl_plant_sim.common.files import read_yaml_mapping

__all__ = [
    "ParameterError",
    "ParameterSpec",
    "LIVE_NOTE",
    "RUNNING_ANY",
    "RUNNING_KEPT_ON",
    "RUNNING_TIGHTER",
    "RUNNING_TOWARD_ZERO",
    "WHILE_RUNNING",
    "check_live_values",
    "check_running_change",
    "check_parameter_file",
    "check_parameter_value",
    "declare_parameters",
    "defaults",
    "live_parameter_callback",
    "read_parameter_file",
    "render_parameter_file",
]


#: The sentence that ends the description of a parameter that applies at run time.
LIVE_NOTE = "Applies at run time (ros2 param set)."

#: ``while_running``: any value the spec allows may be set while a run is active (tuning).
RUNNING_ANY = "any"
#: ``while_running``: a safety limit; while a run is active only a limit at or below the one in
#: force may be set (its node reads the value as the limit it means: off is infinite).
RUNNING_TIGHTER = "tighter"
#: ``while_running``: a safe voltage; while a run is active only a value at most as far from
#: 0 V as the one in force may be set.
RUNNING_TOWARD_ZERO = "toward_zero"
#: ``while_running``: a watchdog; while a run is active it may be retuned but stays on, at most
#: its spec's ``running_max`` (or the value in force, if that is longer).
RUNNING_KEPT_ON = "kept_on"
#: The ``while_running`` policies and the sentence each adds to a live parameter's description.
WHILE_RUNNING: dict[str, str] = {
    RUNNING_ANY: "",
    RUNNING_TIGHTER: "While a run is active it may only be tightened (a limit at or below the "
                     "one in force; switching it off is refused).",
    RUNNING_TOWARD_ZERO: "While a run is active it may only move toward 0 V (|new| <= |in "
                         "force|).",
    RUNNING_KEPT_ON: "While a run is active it may be retuned but stays on, at most {max} "
                     "(or the value in force, if longer; switching it off is refused).",
}


class ParameterError(RflError):
    """A parameter table, value or parameter file is not valid."""


@dataclass(frozen=True)
class ParameterSpec:
    """One ROS parameter of a node.

    Attributes
    ----------
    name
        The parameter name (snake_case, with its unit as suffix where it has one: ``_s``,
        ``_v``, ``_hz``, ``_deg``, ``_rad``).
    default
        The default value; its Python type fixes the parameter type (bool, int, float, str or
        a list of floats).
    description
        What the parameter does, in one or a few sentences, shown by ``ros2 param describe``
        and written as the comment in the example parameter files.
    unit
        The unit ("s", "V", "Hz", "deg", ...), or "" for none.
    minimum, maximum
        The inclusive range of a number, or None for an open end.
    choices
        The allowed values of a string parameter, or empty for any.
    read_only
        True where a change after start-up cannot apply (``ros2 param set`` is refused, by
        rclpy, from the descriptor); False where the node applies a change at run time through
        :func:`live_parameter_callback` (its description then ends with :data:`LIVE_NOTE`).
    built_in
        True for a parameter rclpy declares on every node itself (``use_sim_time``): listed so
        the parameter files document it, never declared by :func:`declare_parameters`.
    while_running
        What a live parameter may become while its node's run is active: one of
        :data:`WHILE_RUNNING` (:func:`check_running_change`); :data:`RUNNING_ANY` for tuning.
    running_max
        With :data:`RUNNING_KEPT_ON`: the longest value a change during a run may set, in the
        parameter's unit.
    """

    name: str
    default: Any
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True
    built_in: bool = False
    while_running: str = RUNNING_ANY
    running_max: float | None = None

    def __post_init__(self) -> None:
        if self.while_running not in WHILE_RUNNING:
            raise ParameterError(
                f"parameter {self.name}: while_running {self.while_running!r} is not one of "
                f"{tuple(WHILE_RUNNING)}")
        if (self.while_running == RUNNING_KEPT_ON) != (self.running_max is not None):
            raise ParameterError(f"parameter {self.name}: running_max goes with while_running "
                                 f"{RUNNING_KEPT_ON!r}, and only with it")
        if self.read_only and self.while_running != RUNNING_ANY:
            raise ParameterError(f"parameter {self.name}: a read-only parameter has no "
                                 "while_running policy")
        if self.choices and self.default not in self.choices:
            raise ParameterError(
                f"parameter {self.name}: default {self.default!r} is not one of {self.choices}"
            )
        if isinstance(self.default, (int, float)) and not isinstance(self.default, bool):
            if self.minimum is not None and self.default < self.minimum:
                raise ParameterError(f"parameter {self.name}: default below {self.minimum}")
            if self.maximum is not None and self.default > self.maximum:
                raise ParameterError(f"parameter {self.name}: default above {self.maximum}")

    @property
    def range_text(self) -> str:
        """The range as words: ``>= 0``, ``<= 1``, ``in [0, 1]``, or "" when open."""
        if self.minimum is not None and self.maximum is not None:
            return f"in [{self.minimum:g}, {self.maximum:g}]"
        if self.minimum is not None:
            return f">= {self.minimum:g}"
        if self.maximum is not None:
            return f"<= {self.maximum:g}"
        return ""

    @property
    def full_description(self) -> str:
        """The description with the unit, the range and the choices appended."""
        parts = [self.description.rstrip(".") + "."]
        if self.unit:
            parts.append(f"Unit: {self.unit}.")
        if self.choices:
            parts.append(f"One of: {', '.join(repr(c) for c in self.choices)}.")
        if self.minimum is not None or self.maximum is not None:
            lo = "-inf" if self.minimum is None else f"{self.minimum:g}"
            hi = "inf" if self.maximum is None else f"{self.maximum:g}"
            parts.append(f"Range: [{lo}, {hi}].")
        if not self.read_only and not self.built_in:
            parts.append(LIVE_NOTE)
            sentence = WHILE_RUNNING[self.while_running]
            if self.running_max is not None:
                sentence = sentence.format(max=f"{self.running_max:g} {self.unit}".strip())
            if sentence:
                parts.append(sentence)
        return " ".join(parts)


def defaults(specs: Iterable[ParameterSpec]) -> dict[str, Any]:
    """``{name: default}`` of a parameter table."""
    return {spec.name: spec.default for spec in specs}


def _descriptor(spec: ParameterSpec) -> Any:
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    descriptor = ParameterDescriptor(
        name=spec.name, description=spec.full_description, read_only=spec.read_only
    )
    if spec.choices:
        descriptor.additional_constraints = "one of " + ", ".join(spec.choices)
    numeric = isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool)
    if numeric and (spec.minimum is not None or spec.maximum is not None):
        if isinstance(spec.default, int):
            lo = int(spec.minimum) if spec.minimum is not None else -(2**63)
            hi = int(spec.maximum) if spec.maximum is not None else 2**63 - 1
            descriptor.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=0)]
        else:
            lo_f = float(spec.minimum) if spec.minimum is not None else -float("inf")
            hi_f = float(spec.maximum) if spec.maximum is not None else float("inf")
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=lo_f, to_value=hi_f, step=0.0)
            ]
    return descriptor


def declare_parameters(node: Any, specs: Sequence[ParameterSpec]) -> None:
    """Declare every parameter of ``specs`` on an rclpy node, each with its descriptor.

    Parameters
    ----------
    node
        The rclpy node.
    specs
        Its parameter table; ``built_in`` entries are skipped (rclpy declared them).

    Raises
    ------
    ParameterError
        A value given at start-up (``--ros-args -p`` or a parameter file) outside the range
        (refused by rclpy), a string outside ``choices``, a non-finite number or one beyond
        its unit's bound (:func:`check_parameter_value`); the message names the parameter.
    """
    from rclpy.exceptions import InvalidParameterValueException

    for spec in specs:
        if spec.built_in:
            continue
        try:
            node.declare_parameter(spec.name, spec.default, _descriptor(spec))
        except InvalidParameterValueException as exc:
            raise ParameterError(
                f"parameter {spec.name} must be {spec.range_text or 'valid'} ({exc})"
            ) from exc
        check_parameter_value(spec, node.get_parameter(spec.name).value)


def check_parameter_value(spec: ParameterSpec, value: Any) -> None:
    """Refuse a value the node's code cannot use, whatever the node (docs/conventions.md,
    Limits).

    - a string outside ``spec.choices``;
    - a float (or an element of a list of floats) that is NaN or infinite: no parameter means
      anything by them (``watchdog_s: .nan`` would silently disable the watchdog);
    - a number whose unit has a bound in
      :data:`~rfl_plant_sim.common.bounds.PARAMETER_UNIT_BOUNDS` (seconds, Hz) beyond it, on
      top of the spec's own range (``rate_hz: 1e12`` would make a zero sample period).

    Raises
    ------
    ParameterError
        ``parameter <name> must be ..., got <value>``.
    """
    if spec.choices and value not in spec.choices:
        raise ParameterError(
            f"parameter {spec.name} must be one of {spec.choices}, got {value!r}"
        )
    numbers = value if isinstance(value, (list, tuple)) else [value]
    for number in numbers:
        if isinstance(number, float) and not math.isfinite(number):
            raise ParameterError(f"parameter {spec.name} must be finite, got {value!r}")
    bound = PARAMETER_UNIT_BOUNDS.get(spec.unit)
    if bound is None:
        return
    for number in numbers:
        if isinstance(number, (int, float)) and not isinstance(number, bool) and (
            abs(number) > bound
        ):
            raise ParameterError(
                f"parameter {spec.name} must be within +-{bound:g} {spec.unit} (the bench's "
                f"limit, docs/conventions.md, Limits), got {number!r}"
            )


def check_live_values(specs: Iterable[ParameterSpec], values: Mapping[str, Any]) -> None:
    """Refuse a run-time change that its node's table does not allow.

    Parameters
    ----------
    specs
        The node's parameter table.
    values
        ``{name: new value}`` of one ``set_parameters`` request. Names outside the table (the
        parameters rclpy declares itself, such as ``use_sim_time``) are left to rclpy.

    Raises
    ------
    ParameterError
        A read-only parameter (``parameter mode is read-only: it applies at start (command line
        or parameter file)``), a value outside the range or the choices, or one
        :func:`check_parameter_value` refuses; the message names the parameter.
    """
    table = {spec.name: spec for spec in specs}
    for name, value in values.items():
        spec = table.get(name)
        if spec is None or spec.built_in:
            continue
        if spec.read_only:
            raise ParameterError(
                f"parameter {name} is read-only: it applies at start (command line or parameter "
                "file)"
            )
        numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
        if numeric and (
            (spec.minimum is not None and value < spec.minimum)
            or (spec.maximum is not None and value > spec.maximum)
        ):
            raise ParameterError(f"parameter {name} must be {spec.range_text}, got {value!r}")
        check_parameter_value(spec, value)


def check_running_change(spec: ParameterSpec, in_force: float, new: float) -> None:
    """Refuse a change that ``spec.while_running`` does not allow while a run is active.

    Parameters
    ----------
    spec
        The parameter's spec.
    in_force, new
        The value in force and the one asked for, as the node reads them: for
        :data:`RUNNING_TIGHTER` and :data:`RUNNING_KEPT_ON` the limit each means (``math.inf``
        when off), for
        :data:`RUNNING_TOWARD_ZERO` the voltage, V.

    Raises
    ------
    ParameterError
        ``parameter <name> is a safety limit: while a run is active it may only be tightened
        (in force ..., asked ...)``, or the same for a safe voltage.
    """
    unit = f" {spec.unit}" if spec.unit else ""

    def text(value: float) -> str:
        return "off" if math.isinf(value) else f"{value:g}{unit}"

    if spec.while_running == RUNNING_TIGHTER and not new <= in_force:
        raise ParameterError(
            f"parameter {spec.name} is a safety limit: while a run is active it may only be "
            f"tightened (in force {text(in_force)}, asked {text(new)}); deactivate the node "
            "first (docs/security.md, Parameters during a run)")
    if spec.while_running == RUNNING_KEPT_ON and (
            math.isinf(new) or not new <= max(in_force, spec.running_max)):
        raise ParameterError(
            f"parameter {spec.name} is a watchdog: while a run is active it may only be retuned "
            f"and stays on, at most {text(max(in_force, spec.running_max))} (in force "
            f"{text(in_force)}, asked "
            f"{text(new)}); deactivate the node first (docs/security.md, Parameters during a "
            "run)")
    if spec.while_running == RUNNING_TOWARD_ZERO and not abs(new) <= abs(in_force):
        raise ParameterError(
            f"parameter {spec.name} is a safe voltage: while a run is active it may only move "
            f"toward 0 V (in force {in_force:g} V, asked {new:g} V); deactivate the node first "
            "(docs/security.md, Parameters during a run)")


def live_parameter_callback(
    specs: Sequence[ParameterSpec],
    apply: Callable[[dict[str, Any]], None],
    running: Callable[[], bool] | None = None,
    in_force: Callable[[str, Any], float] | None = None,
    current: Callable[[str], Any] | None = None,
) -> Callable[[list[Any]], Any]:
    """An rclpy ``add_on_set_parameters_callback`` callback for a node's live parameters.

    Parameters
    ----------
    specs
        The node's parameter table.
    apply
        Takes ``{name: value}`` of the table's parameters in one request, after
        :func:`check_live_values` (and, while a run is active, :func:`check_running_change`);
        it checks what depends on the node's state (a safe voltage within the plant's
        amplifier limit) before it changes anything, and raises an
        :class:`~rfl_plant_sim.common.errors.RflError` to refuse the whole request.
    running
        Whether the node's run is active now (None: never, no ``while_running`` check).
    in_force
        ``in_force(name, value)``: what a value of the parameter means to the node, as
        :func:`check_running_change` compares it (None: ``float(value)``).
    current
        ``current(name)``: the parameter's value now (needed with ``running``).

    Returns
    -------
    callable
        ``callback(parameters) -> SetParametersResult``: successful, or refused with the
        error's one line as ``reason`` (``ros2 param set`` prints it).
    """
    by_name = {spec.name: spec for spec in specs}
    table = set(by_name)

    def on_set(parameters: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        values = {p.name: p.value for p in parameters if p.name in table}
        try:
            check_live_values(specs, values)
            if running is not None and current is not None and values and running():
                meaning = in_force or (lambda _name, value: float(value))
                for name, value in values.items():
                    spec = by_name[name]
                    if spec.while_running != RUNNING_ANY:
                        check_running_change(spec, meaning(name, current(name)),
                                             meaning(name, value))
            if values:
                apply(values)
        except RflError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    return on_set


def _yaml_value(value: Any) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=1000).strip()
    return text.removesuffix("\n...").removesuffix("...").strip()


def _comment(text: str, indent: str, width: int = 96) -> list[str]:
    words, lines, line = text.split(), [], ""
    for word in words:
        if line and len(indent) + 2 + len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    if line:
        lines.append(line)
    return [f"{indent}# {ln}" for ln in lines]


def render_parameter_file(nodes: Mapping[str, Sequence[ParameterSpec]], header: str) -> str:
    """A ROS 2 parameter file holding every parameter's default, its description as comment.

    Parameters
    ----------
    nodes
        ``{node_name: parameter table}``, in the order to write them.
    header
        Comment text put at the top (without ``#``; lines are kept).
    """
    out = [f"# {line}".rstrip() for line in header.strip().splitlines()]
    for node_name, specs in nodes.items():
        out += ["", f"{node_name}:", "  ros__parameters:"]
        for spec in specs:
            out += _comment(spec.full_description, "    ")
            out.append(f"    {spec.name}: {_yaml_value(spec.default)}")
    return "\n".join(out) + "\n"


def read_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file (``node: {ros__parameters: {...}}``, ``/**`` for all).

    Returns ``{node_name: {parameter: value}}`` with leading slashes stripped (``**`` stays).

    Raises
    ------
    ParameterError
        The file is missing, not YAML, or an entry lacks its ``ros__parameters`` mapping.
    """
    path = Path(path)
    data = read_yaml_mapping(path, "parameter file", ParameterError)
    out: dict[str, dict[str, Any]] = {}
    for node, body in data.items():
        params = body.get("ros__parameters") if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ParameterError(f"{path}: entry '{node}' lacks a ros__parameters mapping")
        out[str(node).lstrip("/")] = params
    return out


def check_parameter_file(
    path: str | Path,
    files: Mapping[str, Mapping[str, Any]],
    tables: Mapping[str, Iterable[str]],
) -> None:
    """A parameter file may only name the graph's nodes and the parameters they declare.

    ROS 2 silently ignores a misspelt name in a parameter file; the bench refuses it.

    Parameters
    ----------
    path
        The file, for messages.
    files
        Its content, as :func:`read_parameter_file` returns it.
    tables
        ``{node_name: names of the parameters it declares}`` for the nodes of the graph.

    Raises
    ------
    ParameterError
        ``<path>: unknown node '<name>'`` or ``<path>: node '<name>' has no parameter '<key>'``.
    """
    known = {name: set(keys) for name, keys in tables.items()}
    for name, params in files.items():
        if name != "**" and name not in known:
            raise ParameterError(
                f"{path}: unknown node '{name}'; the graph has {', '.join(known)}"
            )
        targets = list(known.values()) if name == "**" else [known[name]]
        for key in params:
            if not any(key in declared for declared in targets):
                where = "any node" if name == "**" else f"node '{name}'"
                raise ParameterError(f"{path}: {where} has no parameter '{key}'")
