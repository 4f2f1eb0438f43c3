"""
ROS parameter files and ``-p`` rules, read as rcl reads them and resolved as rclpy resolves them.

rcl (``rcl_yaml_param_parser``) reads a parameter file into sections, one per node key:
the mappings above a ``ros__parameters`` key are joined with ``/`` into that key (``r1:
controller_node: ros__parameters:`` is ``r1/controller_node``), and nested mappings below it
are joined with ``.`` into parameter names. It types each value itself, not by YAML 1.1: a
quoted or ``!!str`` scalar is a string; otherwise ``true``/``yes``/``on`` ... are booleans,
what ``strtoll`` reads whole is an integer (``0x1f``, ``010`` octal), what ``strtod`` reads
whole a float (``1e-3``, ``.inf``), anything else a string; a sequence takes the type of its
first item and must keep it, and an empty one gives no value (None here).

A ``-p [node:]name:=value`` rule is a section of its own, ``node`` or ``/**``. Every file and
rule of an argument list lands in one list of sections in argument order, where a key given
again (in a later file, or by a rule) updates the section where the key was first given.
rclpy (``Node.get_parameters`` in ``_rclpy``) then merges, in that order, every section whose
key matches the node's fully qualified name (a key without a leading ``/`` is taken from the
root, ``*`` stands for one name token and ``**`` for any number): a later matching section
wins. The process's arguments (``rclpy.init(args=...)``) are resolved first, then the node's
own ``cli_args``, which win. :func:`node_overrides` is that whole rule.
"""

from __future__ import annotations

import math
from pathlib import Path
import re
from typing import Any, Iterator, NamedTuple, Optional, Sequence

import yaml

#: The key under which a parameter file section holds a node's parameters.
PARAMETERS_KEY = 'ros__parameters'

#: The section of a ``-p`` rule that names no node: every node.
EVERY_NODE = '/**'

#: ROS arguments (inside ``--ros-args``) that take the next argument as their value.
_VALUE_FLAGS = frozenset({'-p', '--param', '--params-file', '-r', '--remap', '--log-level',
                          '--log-config-file', '-e', '--enclave'})

_STRING_TAG = 'tag:yaml.org,2002:str'
#: The tag :class:`_RclLoader` gives every scalar without an explicit one.
_UNTAGGED = '!untagged'
_TRUE = frozenset({'Y', 'y', 'yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'})
_FALSE = frozenset({'N', 'n', 'no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off', 'OFF'})
#: What strtoll(value, &end, 0) reads whole: decimal, 0x hexadecimal, 0 octal.
_INTEGER = re.compile(r'\s*([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)')
#: What strtod reads whole, hexadecimal floats aside (tried with float.fromhex).
_FLOAT = re.compile(r'\s*[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf(inity)?|nan)',
                    re.IGNORECASE)
_YAML_SPECIAL_FLOATS = {'.nan': math.nan, '.NaN': math.nan, '.NAN': math.nan}
_YAML_SPECIAL_FLOATS.update({f'{sign}.{inf}': (-math.inf if sign == '-' else math.inf)
                             for sign in ('', '+', '-') for inf in ('inf', 'Inf', 'INF')})
_INT64 = (-2 ** 63, 2 ** 63 - 1)


class ParamsFileError(ValueError):
    """A parameter file or ``-p`` value that rcl would refuse: it says where and why."""


class Section(NamedTuple):
    """One node key of a parameter file (or a ``-p`` rule) and the parameters it gives."""

    key: str
    parameters: dict[str, Any]
    source: str


class RosArguments(NamedTuple):
    """The parameter sources in an argument list: parameter files and ``-p`` rules."""

    params_files: list[str]
    parameter_rules: list[str]


def ros_parameter_arguments(arguments: Optional[Sequence[str]]) -> Iterator[tuple[str, str]]:
    """
    Yield ``('--params-file', path)`` and ``('-p', rule)`` in the ROS sections of ``arguments``.

    Like rcl, only what follows ``--ros-args`` counts, up to a ``--`` (several such sections
    may appear); anything else belongs to the program. Other ROS flags with a value are
    stepped over so that their value is never taken for a flag.
    """
    in_ros_section = False
    items = list(arguments or ())
    index = 0
    while index < len(items):
        item = items[index]
        index += 1
        if item == '--ros-args':
            in_ros_section = True
        elif not in_ros_section:
            continue
        elif item == '--':
            in_ros_section = False
        elif item in _VALUE_FLAGS and index < len(items):
            value = items[index]
            index += 1
            if item == '--params-file':
                yield '--params-file', value
            elif item in ('-p', '--param'):
                yield '-p', value


def parse_ros_arguments(arguments: Optional[Sequence[str]]) -> RosArguments:
    """Find ``--params-file FILE`` and ``-p RULE`` in the ROS sections of ``arguments``."""
    found = RosArguments([], [])
    for flag, value in ros_parameter_arguments(arguments):
        (found.params_files if flag == '--params-file' else found.parameter_rules).append(value)
    return found


def section_pattern(section: str) -> re.Pattern:
    """
    Compile a parameter file section key into the regular expression rclpy matches it with.

    rclpy prefixes a missing leading ``/`` and turns ``/*`` into one ``/token`` and ``/**``
    into any number of them; the rest of the key is literal.
    """
    tokens = section.lstrip('/').split('/')
    parts = []
    for token in tokens:
        if token == '**':
            parts.append(r'(/\w+)*')
        elif token == '*':
            parts.append(r'(/\w+)')
        else:
            parts.append('/' + re.escape(token))
    # ASCII: ROS names are [A-Za-z0-9_], as \w is in the C++ std::regex rclpy uses.
    return re.compile(''.join(parts), re.ASCII)


def section_matches(section: str, node_name: str) -> bool:
    """Whether the parameter file section ``section`` applies to the node ``node_name``."""
    return section_pattern(section).fullmatch(node_name) is not None


def is_shared_section(section: str) -> bool:
    """Whether a section key holds a wildcard, so it may address more than one node."""
    return '*' in section


class _RclLoader(yaml.SafeLoader):
    """Composes a document leaving untagged scalars untyped: rcl types them itself."""

    def resolve(self, kind, value, implicit):  # noqa: D102 - yaml's hook
        return _UNTAGGED if kind is yaml.ScalarNode else super().resolve(kind, value, implicit)


def _integer(text: str) -> Optional[int]:
    match = _INTEGER.fullmatch(text)
    if match is None:
        return None
    digits = match.group(2)
    base = 16 if digits[:2].lower() == '0x' else 8 if digits.startswith('0') else 10
    value = int(digits, base) * (-1 if match.group(1) == '-' else 1)
    return value if _INT64[0] <= value <= _INT64[1] else None  # strtoll's ERANGE


def _float(text: str) -> Optional[float]:
    if text in _YAML_SPECIAL_FLOATS:
        return _YAML_SPECIAL_FLOATS[text]
    if _FLOAT.fullmatch(text):
        value = float(text)
        finite_text = not re.search('inf|nan', text, re.IGNORECASE)
        return None if finite_text and math.isinf(value) else value  # strtod's ERANGE
    try:
        return float.fromhex(text)
    except ValueError:
        return None


def scalar_value(node: yaml.ScalarNode) -> Any:
    """Type a scalar as rcl does (module doc): bool, int, float or str."""
    text = node.value
    if node.tag == _STRING_TAG or node.style in ("'", '"'):
        return text
    if text in _TRUE or text in _FALSE:
        return text in _TRUE
    for convert in (_integer, _float):
        value = convert(text)
        if value is not None:
            return value
    return text


def _value(node: yaml.Node, where: str) -> Any:
    """Return a parameter's value: a scalar, or a list of scalars of one type (None: empty)."""
    if isinstance(node, yaml.ScalarNode):
        if node.value == '' and node.style not in ("'", '"'):
            raise ParamsFileError(f'{where}: no value')
        return scalar_value(node)
    if isinstance(node, yaml.SequenceNode):
        if not all(isinstance(item, yaml.ScalarNode) for item in node.value):
            raise ParamsFileError(f'{where}: a list holds scalars only')
        values = [scalar_value(item) for item in node.value]
        if any(type(value) is not type(values[0]) for value in values):
            raise ParamsFileError(f'{where}: every item of a list must have the type of the '
                                  'first')
        return values or None
    raise ParamsFileError(f'{where}: unexpected {node.id}')


def _parameters(node: yaml.Node, prefix: str, where: str) -> Iterator[tuple[str, Any]]:
    """Yield the parameters of a ``ros__parameters`` mapping, nested names joined with dots."""
    for key_node, value_node in node.value:
        name = f'{prefix}.{key_node.value}' if prefix else key_node.value
        if isinstance(value_node, yaml.MappingNode):
            yield from _parameters(value_node, name, where)
        else:
            yield name, _value(value_node, f'{where}, {name}')


def _sections(node: yaml.Node, prefix: str, source: str) -> Iterator[Section]:
    """Every ``ros__parameters`` below ``node``, its key the levels above joined with ``/``."""
    if not isinstance(node, yaml.MappingNode):
        return
    for key_node, value_node in node.value:
        key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
        if key is None:
            continue
        # rcl compares only the key's start with ros__parameters.
        if key.startswith(PARAMETERS_KEY):
            if prefix and isinstance(value_node, yaml.MappingNode):
                yield Section(prefix, dict(_parameters(value_node, '', f'{source}, {prefix}')),
                              source)
        else:
            yield from _sections(value_node, f'{prefix}/{key}' if prefix else key, source)


def read_sections(path: str | Path) -> list[Section]:
    """
    Read a parameter file into its sections, in the file's order (module doc).

    Raises ``OSError`` for a file that cannot be read and :class:`ParamsFileError` for one
    that is not a parameter file rcl would read.
    """
    with open(path, encoding='utf-8') as stream:
        try:
            document = yaml.compose(stream, Loader=_RclLoader)
        except yaml.YAMLError as error:
            raise ParamsFileError(f'{path}: {error}') from None
    return list(_sections(document, '', str(path))) if document is not None else []


def read_params_file(path: str | Path) -> list[tuple[str, list[str]]]:
    """
    Return the sections of a parameter file as ``[(section key, parameter names), ...]``.

    Keys stay the text that was written (YAML 1.1 would read a parameter called ``on`` or
    ``no`` as a boolean). A file that cannot be read gives no sections: rcl has already parsed
    it when a node asks, and whatever it gave the node is then still reported.
    """
    try:
        return [(section.key, list(section.parameters)) for section in read_sections(path)]
    except (OSError, UnicodeDecodeError, ParamsFileError):
        return []


def rule_target(rule: str) -> tuple[Optional[str], str]:
    """
    Split a ``-p`` rule ``[node:]name:=value`` into its node prefix (or None) and name.

    rcl allows one node name before a colon; without it the rule is for every node.
    """
    target = rule.split(':=', 1)[0]
    node, separator, name = target.partition(':')
    return (node, name) if separator else (None, target)


def rule_section(rule: str) -> Section:
    """Return the section a ``-p`` rule adds: its node (``/**`` without one), name, value."""
    node, name = rule_target(rule)
    text = rule.split(':=', 1)[1] if ':=' in rule else ''
    where = f"'-p {rule}'"
    try:
        document = yaml.compose(text, Loader=_RclLoader)
    except yaml.YAMLError as error:
        raise ParamsFileError(f'{where}: {error}') from None
    value = _value(document, where) if document is not None else text
    return Section(node or EVERY_NODE, {name: value}, f'-p {rule}')


def argument_sections(arguments: Optional[Sequence[str]]) -> list[Section]:
    """Return the sections of every parameter file and ``-p`` rule of ``arguments``, in order."""
    sections = []
    for flag, value in ros_parameter_arguments(arguments):
        sections.extend(read_sections(value) if flag == '--params-file' else
                        [rule_section(value)])
    return sections


def resolve(sections: Sequence[Section], node_name: str) -> dict[str, Any]:
    """
    Return the parameters ``sections`` give the node ``node_name`` (fully qualified).

    A key given again updates the section where it was first given, then the matching
    sections are merged in that order, the later winning (module doc).
    """
    by_key: dict[str, dict[str, Any]] = {}
    for section in sections:
        by_key.setdefault(section.key, {}).update(section.parameters)
    values: dict[str, Any] = {}
    for key, parameters in by_key.items():
        if section_matches(key, node_name):
            values.update(parameters)
    return values


def node_overrides(node_name: str, arguments: Optional[Sequence[str]],
                   cli_args: Optional[Sequence[str]] = None) -> dict[str, Any]:
    """
    Return what rclpy gives the node ``node_name`` from its arguments, by parameter name.

    ``arguments`` are the process's (what ``rclpy.init`` was given), ``cli_args`` the node's
    own, which win. Raises as :func:`read_sections` does.
    """
    return {**resolve(argument_sections(arguments), node_name),
            **resolve(argument_sections(cli_args), node_name)}


def file_parameters(paths: Sequence[str | Path], node_name: str) -> dict[str, Any]:
    """Return what the parameter files ``paths``, given in that order, give ``node_name``."""
    return resolve([section for path in paths for section in read_sections(path)], node_name)
