"""
Declaring and validating node parameters the ros2/demos way, from one table per node.

Each node lists :class:`ParameterSpec` entries; :func:`declare` turns them into declared
parameters with a ``ParameterDescriptor`` (description, range, read-only) and registers a
validation callback that rejects, with a reason, values that are non-finite, out of range,
of the wrong length, or refused by the spec's own check. A required parameter has no
default: the node refuses to start without it. :func:`describe_parameters` prints the same
table for ``--help``.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import re
import textwrap
from typing import Any, Callable, Optional, Sequence
import weakref

import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.settings import Setting, settings_of


@dataclass(frozen=True)
class ParameterSpec:
    """
    One parameter: name, default (its type fixes the parameter type), and its rules.

    ``minimum``/``maximum`` bound a number, or every element of a number array;
    ``length`` fixes an array's length; ``choices`` are the texts a string may be; ``check``
    returns a reason to refuse a value, or None. A parameter made from a core setting
    (:func:`settings_specs`) carries it as ``setting``: its rules are that setting's, so a
    parameter and a scenario key are refused for the same rule with the same words.
    A ``required`` parameter is declared without a value (``default`` then only gives its
    type): ``True`` makes the node refuse to start until one is given; a text such as
    ``'when marker_height > 0'`` says when it is needed, which the node checks itself.
    A parameter that ``inherits`` another is declared without a value too: while it is not
    given, the value of the parameter it names applies (a per-robot override).
    """

    name: str
    default: Any
    description: str
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    read_only: bool = False
    length: Optional[int] = None
    check: Optional[Callable[[Any], Optional[str]]] = None
    required: bool | str = False
    inherits: Optional[str] = None
    choices: Optional[tuple[str, ...]] = None
    setting: Optional[Setting] = None

    def parameter_type(self) -> Parameter.Type:
        """Return the ROS parameter type, which ``default`` fixes ([]: a string array)."""
        if self.names_list():
            return Parameter.Type.STRING_ARRAY
        return Parameter.Type.from_parameter_value(self.default)

    def declared_without_value(self) -> bool:
        """Return whether the value is left unset: a required or an inherited parameter."""
        return bool(self.required or self.inherits)

    def names_list(self) -> bool:
        """
        Return whether this is a list of names with the empty list as default (``robots``).

        rclpy types an empty default as a byte array and would refuse the string array a
        user gives, so such a parameter is declared with dynamic typing and its type is
        checked by :meth:`reason_to_refuse` instead.
        """
        return isinstance(self.default, list) and not self.default

    def requirement(self) -> str:
        """Return ``'required'``, ``'required when ...'``, or ``''`` (it has a default)."""
        if self.required is True:
            return 'required'
        if self.inherits:
            return f'default: the value of {self.inherits}'
        return f'required {self.required}' if self.required else ''

    def range_text(self) -> str:
        """Return the bounds as text (``'in [a, b]'``, ``'>= a'``, ``'<= b'``), or ``''``."""
        def number(value: float) -> str:
            return f'{value:g}' if isinstance(value, float) else str(value)
        if self.minimum is not None and self.maximum is not None:
            return f'in [{number(self.minimum)}, {number(self.maximum)}]'
        if self.minimum is not None:
            return f'>= {number(self.minimum)}'
        return f'<= {number(self.maximum)}' if self.maximum is not None else ''

    def descriptor(self) -> ParameterDescriptor:
        """Build the descriptor shown by ``ros2 param describe``."""
        descriptor = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                         dynamic_typing=self.names_list())
        constraints = [self.requirement()] if self.requirement() else []
        if self.length is not None:
            constraints.append(f'exactly {self.length} values')
        if isinstance(self.default, bool) or not isinstance(self.default, (int, float)):
            if self.minimum is not None or self.maximum is not None:
                constraints.append(f'each value {self.range_text()}')
        elif isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.minimum if self.minimum is not None else -2 ** 62),
                to_value=int(self.maximum if self.maximum is not None else 2 ** 62), step=0)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.minimum if self.minimum is not None else -math.inf),
                to_value=float(self.maximum if self.maximum is not None else math.inf),
                step=0.0)]
        descriptor.additional_constraints = '; '.join(constraints)
        return descriptor

    def rules(self) -> Setting:
        """Return the setting whose rules a value must obey: the carried one, or its own."""
        return self.setting or Setting(self.description, minimum=self.minimum,
                                       maximum=self.maximum, choices=self.choices,
                                       read_only=self.read_only,
                                       any_length=self.length is None)

    def reason_to_refuse(self, value: Any) -> Optional[str]:
        """Why ``value`` is not acceptable, or None; None is a value that was never given."""
        if value is None:
            required = self.required is True
            return f'{self.name} is required: {self.description}' if required else None
        if self.names_list():
            if not (isinstance(value, (list, tuple)) and all(
                    isinstance(name, str) for name in value)):
                return f'{self.name} must be a list of names, got {value!r}'
        else:
            reason = self.rules().reason_to_refuse(value, self.default)
            if reason is not None:
                return f'{self.name} {reason}'
        return self.check(value) if self.check is not None else None

    def help_text(self) -> str:
        """Return the ``--help`` entry: name, type, default or requirement, range, read-only."""
        kind = self.parameter_type().name.lower()
        if self.length is not None:
            kind += f'[{self.length}]'
        facts = [kind, self.requirement() or f'default {json.dumps(self.default)}']
        if self.range_text():
            array = isinstance(self.default, (list, tuple))
            facts.append(('each ' if array else '') + self.range_text())
        if self.read_only:
            facts.append('read-only')
        return f'  {self.name}: {", ".join(facts)}\n' + textwrap.fill(
            self.description, 95, initial_indent=' ' * 6, subsequent_indent=' ' * 6)


def describe_parameters(specs: Sequence[ParameterSpec]) -> str:
    """Return the ``--help`` table of ``specs``, in their order."""
    return '\n'.join(spec.help_text() for spec in specs)


#: How to obtain a homography: said wherever one is asked for or refused.
HOMOGRAPHY_SOURCE = ('measure it with vt-calibrate (README: "Calibrating a real rig"); '
                     "config/sim_rig.yaml holds the simulated rig's")


def settings_specs(config_class: type, prefix: str = '') -> list[ParameterSpec]:
    """
    Build the parameters of a core config dataclass from its settings (core/settings.py).

    One parameter per field, named ``prefix + field name``, with the field's default (a
    tuple becomes a fixed-length array), description, unit, range, choices and read-only.
    """
    specs = []
    for item, setting in settings_of(config_class):
        default = item.default
        array = isinstance(default, tuple)
        specs.append(ParameterSpec(
            prefix + item.name, list(default) if array else default, setting.text(),
            setting.minimum, setting.maximum, read_only=setting.read_only,
            length=len(default) if array and not setting.any_length else None,
            choices=setting.choices, setting=setting))
    return specs


def check_homography(values: Sequence[float]) -> Optional[str]:
    """Refuse a row-major 3x3 homography that is singular or not finite."""
    try:
        GroundPlaneCamera(np.reshape(values, (3, 3)))
    except (HomographyError, ValueError) as error:
        return f'homography: {error}; {HOMOGRAPHY_SOURCE}'
    return None


#: A ROS name token (design article "Topic and Service name mapping"): what a namespace
#: level may be, so each robot's name becomes its topics' namespace ``N/...``.
_NAME_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')


def check_robot_names(names: Sequence[str]) -> Optional[str]:
    """Refuse robot names that are not ROS name tokens, or that repeat."""
    for name in names:
        if not _NAME_TOKEN.match(name):
            return (f'robots: {name!r} is not a valid ROS name (letters, digits and '
                    'underscores, not starting with a digit)')
    repeated = sorted({name for name in names if list(names).count(name) > 1})
    if repeated:
        return f'robots: {", ".join(repeated)} given more than once'
    return None


def robots_spec(rendered: str) -> ParameterSpec:
    """Build the ``robots`` parameter: names of the robots ``rendered`` (empty: one robot)."""
    return ParameterSpec('robots', [], f'names of the robots {rendered}; each N gets its '
                         "own N.* parameters and N/... topics; empty: one robot, today's "
                         'parameters and topics', read_only=True, check=check_robot_names)


def homography_spec(role: str, required: bool | str = True, **rules: Any) -> ParameterSpec:
    """
    Build the ``homography`` parameter: floor (m) -> image (px), 3x3 row-major, no default.

    No default, because any would be wrong for a real camera (the identity means "1 px per
    metre"): ``required`` is True or says when it is needed, never False. ``role`` says what
    the node uses it for; ``rules`` are further :class:`ParameterSpec` fields (``read_only``,
    ``check``).
    """
    if not required:
        raise ValueError('a homography has no default: required must be True or a condition')
    # Nine floats only fix the type (double array); a required spec never declares them.
    return ParameterSpec('homography', [0.0] * 9, f'floor (m) -> image (px) homography {role}, '
                         f'row-major; {HOMOGRAPHY_SOURCE}', length=9, required=required,
                         **rules)


#: An integer given for a float parameter (YAML's ``1`` for ``1.0``): the float it means.
_FLOAT_OF_INTEGER = {Parameter.Type.INTEGER: Parameter.Type.DOUBLE,
                     Parameter.Type.INTEGER_ARRAY: Parameter.Type.DOUBLE_ARRAY}


def as_declared_float(parameter: Parameter, declared: Parameter.Type) -> Parameter:
    """
    Return ``parameter`` as a float (array) when ``declared`` is one and it holds integers.

    People write ``sample_time: 1`` and ``state_weight: [1, 0]`` in YAML; rcl types them
    INTEGER and refuses them for a DOUBLE parameter. The value is the same number, so it is
    taken as the declared type (which ``ros2 param describe`` still shows); anything else
    is returned as it is, to be refused with its type.
    """
    if _FLOAT_OF_INTEGER.get(parameter.type_) is not declared:
        return parameter
    value = parameter.value
    number = [float(item) for item in value] if declared is Parameter.Type.DOUBLE_ARRAY else (
        float(value))
    return Parameter(parameter.name, declared, number)


def _given_value(node: Node, name: str) -> Parameter:
    """
    Return the value the node was given for ``name``, whatever its type.

    rclpy has no public view of a node's overrides, but a dynamically typed declaration
    takes the override of any type: declared so, read, and undeclared again.
    """
    parameter = node.declare_parameter(name, None, ParameterDescriptor(dynamic_typing=True))
    node.undeclare_parameter(name)
    return parameter


#: Nodes whose runtime changes already go through :func:`_accept_integers_for_floats`.
_WIDENED_NODES: weakref.WeakSet = weakref.WeakSet()


def _accept_integers_for_floats(node: Node) -> None:
    """Take a runtime integer for a float parameter as that float (``ros2 param set ... 1``)."""
    if node in _WIDENED_NODES:
        # rclpy joins the lists that several pre-set callbacks return: one per node.
        return
    _WIDENED_NODES.add(node)

    def widen(parameters: list[Parameter]) -> list[Parameter]:
        return [as_declared_float(parameter, Parameter.Type(
            node.describe_parameter(parameter.name).type))
            if node.has_parameter(parameter.name) else parameter for parameter in parameters]

    node.add_pre_set_parameters_callback(widen)


class ParameterRefusal(ValueError):
    """
    The values a node refused at start, raised out of its constructor by :func:`declare`.

    ``reasons`` has one line per problem, ``missing`` the required parameters not given, and
    ``node`` is the node that refused, so that the runner can still report the names it was
    given but does not declare (a misspelt required parameter is both) in the same message.
    That is only sound when ``complete``: the node had declared all its parameters.
    """

    def __init__(self, node: Node, reasons: Sequence[str], missing: Sequence[str] = (),
                 complete: bool = True) -> None:
        super().__init__('\n'.join(reasons))
        self.node = node
        self.reasons = list(reasons)
        self.missing = list(missing)
        self.complete = complete


def declare(node: Node, specs: Sequence[ParameterSpec],
            apply: Optional[Callable[[dict], None]] = None,
            combination: Optional[Callable[[dict], object]] = None,
            complete: bool = True) -> dict:
    """
    Declare ``specs`` on ``node`` and return their current values by name.

    Values loaded from a parameter file are checked like runtime changes (a value of the
    wrong type too; an integer for a float is that float, at start and at runtime), and a
    required parameter must have been given: otherwise
    :class:`ParameterRefusal` names every such parameter, one per line, so a node never
    starts misconfigured; ``complete=False`` says the node declares more parameters after
    these (which ones depends on these values). A parameter declared without a value
    reads as None. Later changes go through the same checks (refused with a reason); then
    ``combination``, given all values as they would be, may raise ``ValueError`` to refuse
    a set that is fine value by value but not together (e.g. weights that give no MPC
    gain). Once accepted, the returned mapping is updated and the changes are handed to
    ``apply`` as a ``{name: value}`` mapping.
    """
    by_name = {spec.name: spec for spec in specs}
    mistyped = {}
    for spec in specs:
        initial = spec.parameter_type() if spec.declared_without_value() else spec.default
        try:
            node.declare_parameter(spec.name, initial, spec.descriptor())
        except InvalidParameterTypeException:
            given = _given_value(node, spec.name)
            widened = as_declared_float(given, spec.parameter_type())
            if widened is not given and not spec.names_list():
                node.declare_parameter(spec.name, widened.value, spec.descriptor(),
                                       ignore_override=True)
                continue
            mistyped[spec.name] = (f'{spec.name} must be of type '
                                   f'{spec.parameter_type().name.lower()}, got {given.value!r} '
                                   f'({given.type_.name.lower()})')
            # Declared all the same, so that the other parameters are still checked and
            # this name is not reported as unknown.
            node.declare_parameter(spec.name, initial, spec.descriptor(), ignore_override=True)
    values = {spec.name: node.get_parameter_or(spec.name).value for spec in specs}
    reasons = [mistyped.get(spec.name) or spec.reason_to_refuse(values[spec.name])
               for spec in specs]
    reasons = [reason for reason in reasons if reason is not None]
    if reasons:
        missing = [spec.name for spec in specs if spec.required is True
                   and values[spec.name] is None and spec.name not in mistyped]
        raise ParameterRefusal(node, [f'parameter {reason}' for reason in reasons], missing,
                               complete)

    def validate(parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            spec = by_name.get(parameter.name)
            if spec is None:
                continue
            reason = spec.reason_to_refuse(parameter.value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        if combination is not None:
            proposed = dict(values)
            proposed.update({p.name: p.value for p in parameters if p.name in by_name})
            try:
                combination(proposed)
            except ValueError as error:
                return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def post_set(parameters: list[Parameter]) -> None:
        changed = {p.name: p.value for p in parameters if p.name in by_name}
        values.update(changed)
        if changed and apply is not None:
            apply(changed)

    _accept_integers_for_floats(node)
    node.add_on_set_parameters_callback(validate)
    node.add_post_set_parameters_callback(post_set)
    return values
