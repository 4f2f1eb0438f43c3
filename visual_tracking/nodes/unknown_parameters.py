"""
Refuse parameters a node never declares, which rclpy would otherwise drop without a word.

rclpy hands a node every value given for it (parameter files, ``-p name:=value``) as
"overrides", but only the ones the node declares are used: a misspelt key in a parameter file
silently becomes the default. After a node is constructed (it declares all its parameters in
``__init__``), :func:`check_node_parameters` compares the names given for it with the names it
declared and

* refuses, with ``ValueError``, every unknown name from a section of a parameter file that
  names this node (``controller_node:``, ``/r1/controller_node:``) or from the command line
  (``-p name:=value``), with the file, the section and the closest declared name;
* only warns about unknown names from a wildcard section (``/**:``, ``/r1/*:``,
  ``/**/controller_node:``): such a section is shared by several nodes, and a node need not
  declare every entry;
* warns about a section that names none of this package's nodes (``controler_node:``): its
  values reach no node, so a misspelt section name would otherwise leave a node on defaults;
* refuses a renamed parameter (:data:`RENAMED_PARAMETERS`) wherever it is given, naming
  the new name, when the node declares that (in a wildcard section only warns about an old
  name that another node still declares);
* warns about a ``-p`` value that a parameter file section overrides (rcl gives ``-p`` the
  rank of a ``/**:`` value, and a node's own section beats it).

When the node also refused values of its own (out of range, a required one not given), the
unknown names come first in the one error, so that ``homograpy:`` is reported as the
misspelt ``homography`` rather than only as a missing one.

:func:`find_unknown_parameters` is the rule itself, free of rclpy so it is testable without
DDS. The names given for the node are read from its arguments with
:mod:`visual_tracking.parameter_files`, resolved as rclpy resolves them (rclpy offers no
public view of a node's overrides), and section keys are matched as rclpy matches them.
"""

from __future__ import annotations

import difflib
from typing import Any, Iterable, Mapping, NamedTuple, Optional, Sequence, TYPE_CHECKING

from visual_tracking.parameter_files import (is_shared_section, node_overrides,
                                             parse_ros_arguments, read_params_file,
                                             rule_section, rule_target, section_matches)

if TYPE_CHECKING:  # pragma: no cover - only for the annotation; this module stays ROS-light.
    from rclpy.node import Node

#: Parameters rclpy declares on every node by itself, whatever the node's own table says.
ROS_OWN_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})

#: This package's nodes: a section naming none of them (and no wildcard) reaches no node.
NODE_NAMES = ('camera_node', 'controller_node', 'trajectory_node', 'sim_robot_node')

#: Parameters of this package that were renamed: old name -> new name. A node that declares
#: the new name refuses the old one wherever it is given (a wildcard section too), since
#: dropping it would silently change what the node does.
RENAMED_PARAMETERS = {'publish_twist_stamped': 'cmd_vel_stamped', 'physics_step': 'tick',
                      'max_linear_velocity': 'drive_max_linear_velocity',
                      'max_angular_velocity': 'drive_max_angular_velocity'}

#: Old names of :data:`RENAMED_PARAMETERS` that another node still declares (sim_robot_node's
#: drive clip took new names; controller_node keeps its command limits): in a shared section
#: such a value may be meant for that other node, so there it is only warned about.
RENAMED_BUT_STILL_DECLARED = frozenset({'max_linear_velocity', 'max_angular_velocity'})

#: ROS's precedence rule, said wherever a value loses to another.
PRECEDENCE_RULE = ("a -p value counts as a '/**' value: a node's own section of a "
                   "parameter file beats it, and a later '/**' value replaces it")


class Findings(NamedTuple):
    """What :func:`find_unknown_parameters` found: lines that stop the node, lines to warn."""

    errors: list[str]
    warnings: list[str]


class _Place(NamedTuple):
    """Where an unknown name was given: a human description, and whether it is shared."""

    where: str
    shared: bool


def suggestion(name: str, declared: Iterable[str], missing: Iterable[str] = ()) -> str:
    """
    Text proposing the declared name closest to ``name``, if any is close enough.

    A required parameter that was not given (in ``missing``) is the likeliest meaning of a
    near miss, so it is preferred and said to be required.
    """
    missing = sorted(set(missing))
    required = difflib.get_close_matches(name, missing, n=1)
    if required:
        return f'did you mean {required[0]}, which is required?'
    matches = difflib.get_close_matches(name, sorted(set(declared)), n=1)
    return f'did you mean {matches[0]}?' if matches else 'no declared parameter is close'


def robot_hint(name: str, declared: Iterable[str],
               robots: Optional[Sequence[str]]) -> Optional[str]:
    """
    Text for a per-robot name ``N.<setting>`` whose ``N`` is not in ``robots``, or None.

    ``robots`` is the node's ``robots`` parameter (None: the node has none). The closest
    declared name would be another robot's ``r3.<setting>``; what is wrong is ``N`` itself.
    A prefix that is a group of declared names (``rejoin.``) is no robot name.
    """
    robot, dot, setting = name.partition('.')
    if robots is None or not dot or robot in robots or any(
            other.startswith(f'{robot}.') for other in declared):
        return None
    if not robots:
        return (f'{robot} is not in robots, which is empty (one robot): list the robots '
                f'in robots to give each its own {setting}')
    return f'{robot} is not in robots [{", ".join(robots)}]'


def unknown_line(name: str, hint: str, where: str) -> str:
    """One report line for an unknown name: ``horizn: unknown (did you mean horizon?); in ...``."""
    return f'{name}: unknown ({hint}); {where}'


def find_unknown_parameters(node_name: str, declared: Iterable[str],
                            overrides: Iterable[str], params_files: Sequence[str],
                            parameter_rules: Sequence[str] = (),
                            missing: Iterable[str] = (),
                            robots: Optional[Sequence[str]] = None) -> Findings:
    """
    Find the names given for a node that the node does not declare, and where they came from.

    ``node_name`` is the fully qualified node name (``/controller_node``), ``declared`` the
    parameters it declared, ``overrides`` the names rclpy collected for it, ``params_files``
    the parameter files and ``parameter_rules`` the ``-p`` rules of its arguments, which
    only serve to say where each unknown name was given. An unknown name given in a section
    that names this node, on the command line, or in no place found (such as the node's
    ``parameter_overrides``) is an error; one given only in wildcard sections is a warning.
    Each line names the parameter, the closest declared name (a required one in ``missing``,
    not given, first) and its place; a name in :data:`RENAMED_PARAMETERS` whose new name the
    node declares says it was renamed, and is an error wherever it was given unless another
    node still declares it (:data:`RENAMED_BUT_STILL_DECLARED`); for
    ``N.<setting>`` of a robot ``N`` not in ``robots`` (the node's, None when it has none),
    that ``N`` is not in ``robots`` instead.
    """
    declared = set(declared)
    missing = set(missing)
    unknown = [name for name in dict.fromkeys(overrides)
               if name not in declared and name not in ROS_OWN_PARAMETERS]
    if not unknown:
        return Findings([], [])
    places: dict[str, list[_Place]] = {name: [] for name in unknown}
    for path in params_files:
        for section, names in read_params_file(path):
            if not section_matches(section, node_name):
                continue
            for name in names:
                if name in places:
                    places[name].append(_Place(f"in {path}, section '{section}:'",
                                               is_shared_section(section)))
    for rule in parameter_rules:
        node, name = rule_target(rule)
        if name in places and (node is None or section_matches(node, node_name)):
            places[name].append(_Place(f"on the command line ('-p {rule}')", False))
    findings = Findings([], [])
    for name in unknown:
        renamed = RENAMED_PARAMETERS.get(name) in declared
        hint = (f'renamed to {RENAMED_PARAMETERS[name]}' if renamed else
                robot_hint(name, declared, robots) or suggestion(name, declared, missing))
        refused_anywhere = renamed and name not in RENAMED_BUT_STILL_DECLARED
        own = [place for place in places[name] if refused_anywhere or not place.shared]
        if own or not places[name]:
            # Given some other way (parameter_overrides, an unreadable file): still unused.
            elsewhere = _Place('given, not in any parameter file or -p rule found', False)
            for place in own or [elsewhere]:
                findings.errors.append(unknown_line(name, hint, place.where))
        else:
            for place in places[name]:
                findings.warnings.append(unknown_line(name, hint, place.where))
    return findings


def find_unmatched_sections(params_files: Sequence[str]) -> list[str]:
    """
    Describe each section of ``params_files`` that can reach none of this package's nodes.

    A section reaches a node when its last name is one of :data:`NODE_NAMES` (in any
    namespace) or it holds a wildcard; rcl ignores any other without a word. Each line names
    the file, the section and the closest node name.
    """
    lines = []
    for path in params_files:
        for section, _names in read_params_file(path):
            node = section.rstrip('/').rsplit('/', 1)[-1]
            if is_shared_section(section) or node in NODE_NAMES:
                continue
            matches = difflib.get_close_matches(node, NODE_NAMES, n=1)
            hint = f'did you mean {matches[0]}?' if matches else (
                f'the nodes are {", ".join(NODE_NAMES)}')
            lines.append(f"section '{section}:' in {path} names no node of this package, so "
                         f'its values reach no node ({hint})')
    return lines


def find_overridden_rules(node_name: str, values: Mapping[str, Any],
                          params_files: Sequence[str],
                          parameter_rules: Sequence[str]) -> list[str]:
    """
    Describe each ``-p`` rule for this node whose value the node did not get.

    ``values`` are the values rclpy gave the node by name (its overrides). The last rule for
    a name counts (rcl's order); when the node holds another value and a section of
    ``params_files`` for this node sets the name, the line names both values, those sections
    and the rule.
    """
    last: dict[str, str] = {}
    for rule in parameter_rules:
        node, name = rule_target(rule)
        if node is None or section_matches(node, node_name):
            last[name] = rule
    lines = []
    for name, rule in last.items():
        wanted = rule_section(rule).parameters[name]
        if name not in values or values[name] == wanted:
            continue
        sections = [f"section '{section}:' of {path}" for path in params_files
                    for section, names in read_params_file(path)
                    if name in names and section_matches(section, node_name)]
        if not sections:
            continue  # not lost to a parameter file: nothing to explain
        lines.append(f'-p {rule} is overridden: {name} is {values[name]!r}, set by '
                     f'{" and ".join(sections)}, not {wanted!r} ({PRECEDENCE_RULE}); '
                     'set it in that section instead')
    return lines


def check_node_parameters(node: Node, arguments: Optional[Sequence[str]],
                          cli_args: Optional[Sequence[str]] = None,
                          refused: Sequence[str] = (), missing: Iterable[str] = ()) -> list[str]:
    """
    Refuse the parameters given for ``node`` that it does not declare; warn on the doubtful.

    Call once the node is constructed, or once it refused its values: ``refused`` are then
    its reasons (one line each) and ``missing`` the required parameters not given. ``arguments``
    are the process arguments rclpy was initialised with (``sys.argv`` when it was given None)
    and ``cli_args`` the node's own, if any: the names given for the node are what they give
    it, resolved as rclpy resolves them (:func:`node_overrides`; rclpy has no public view of
    them), so a value given only in code (``parameter_overrides=``) is not checked. Raises
    ``ValueError`` with every problem, one per line, unknown names first, when there is any;
    logs and returns the warnings (shared unknown names, sections that reach no node,
    overridden ``-p`` values) otherwise.
    """
    node_name = node.get_fully_qualified_name()
    overrides = node_overrides(node_name, arguments, cli_args)
    sources = [parse_ros_arguments(arguments), parse_ros_arguments(cli_args)]
    params_files = [path for source in sources for path in source.params_files]
    rules = [rule for source in sources for rule in source.parameter_rules]
    missing = list(missing)
    declared = node.get_parameters_by_prefix('')
    robots = list(declared['robots'].value) if declared.get('robots') is not None else None
    findings = find_unknown_parameters(node_name, declared, overrides, params_files, rules,
                                       missing, robots)
    unmatched = find_unmatched_sections(params_files)
    warnings = ([f'parameter not declared by {node_name}, ignored (shared section): {line}'
                 for line in findings.warnings] + unmatched
                + find_overridden_rules(node_name, overrides, params_files, rules))
    # A value the node lacks may be in a section that reaches no node: say so beside it.
    problems = findings.errors + list(refused) + (unmatched if missing else [])
    warnings = [warning for warning in warnings if warning not in problems]
    for warning in warnings:
        node.get_logger().warning(warning)
    if problems:
        raise ValueError(refusal_message(node_name, problems))
    return warnings


def refusal_message(node_name: str, problems: Sequence[str]) -> str:
    """Return the one message of a node that cannot start: a header, then a problem a line."""
    lines = '\n  '.join(problems)
    return (f'{node_name} cannot start, {len(problems)} problem'
            f'{"s" if len(problems) > 1 else ""}:\n  {lines}')
