"""
The one parameter file reader (visual_tracking/parameter_files.py) against rclpy itself.

The truth is rclpy: a node created on a context initialised with parameter files and ``-p``
rules, with its own ``cli_args``, declares whatever it was given
(``automatically_declare_parameters_from_overrides``), and ``get_parameters_by_prefix``
lists it. The reader must give the same names and values: the unknown-parameter check reads
a node's overrides only through it, since rclpy offers no public view of them.
"""

from pathlib import Path

import pytest

from visual_tracking.demo.params_file import node_parameter
from visual_tracking.nodes.unknown_parameters import ROS_OWN_PARAMETERS
from visual_tracking.parameter_files import (file_parameters, node_overrides, ParamsFileError,
                                             read_sections)

#: Every kind of section rcl knows, and values typed by rcl's rules rather than YAML 1.1's.
FIRST = """\
/**:
  ros__parameters:
    shared: 1
    later_wildcard: 1
    typed:
      hexadecimal: 0x1f
      octal: 010
      exponent: 1e-3
      infinity: -.inf
      yes_word: yes
      off_word: Off
      quoted: '5'
      tagged: !!str 7
      text: hello
      names: [r1, r2]
      floats: [1.0, 2.5]
      flags: [true, false]
controller_node:
  ros__parameters:
    own: root
    shared: 2
r1:
  controller_node:
    ros__parameters:
      own: nested
      gains: {kp: 1.5, ki: 0.25}
/**/controller_node:
  ros__parameters:
    any_depth: 3
/r1/*:
  ros__parameters:
    one_level: true
"""
#: A later file: a key given again updates the section where it was first given.
SECOND = """\
/**:
  ros__parameters:
    later_wildcard: 2
/r1/controller_node:
  ros__parameters:
    own: absolute
    shared: 4
r2:
  a:
    controller_node:
      ros__parameters:
        deep: 0.5
"""
#: The node's own file (cli_args): it beats the process's arguments.
NODE_FILE = """\
/**:
  ros__parameters:
    later_wildcard: 3
    node_file: true
"""
NAMESPACES = ('', '/r1', '/r1/a', '/r2/a', '/r3')


def _write(folder: Path, name: str, text: str) -> str:
    path = folder / name
    path.write_text(text, encoding='utf-8')
    return str(path)


def _plain(value):
    """Return a value to compare: rclpy may hold arrays as array.array, compare lists."""
    return list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'typecode') \
        else value


# Not 235-239, the range given for this work: Fast DDS refuses domains above 232 (its ports
# would pass 65535), and 215 is in no other range in use.
@pytest.mark.ros(domain_id=215)
def test_the_reader_gives_every_node_what_rclpy_gives_it(tmp_path, ros_session):
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    first, second = _write(tmp_path, 'a.yaml', FIRST), _write(tmp_path, 'b.yaml', SECOND)
    process = ['prog', '--ros-args', '--params-file', first, '-p', 'shared:=5',
               '-p', 'controller_node:rule:=[1, 2]', '--params-file', second]
    cli_args = ['--ros-args', '--params-file', _write(tmp_path, 'c.yaml', NODE_FILE),
                '-p', 'local:=0.5']
    context = Context()
    rclpy.init(args=process, context=context)
    try:
        for namespace in NAMESPACES:
            node = Node('controller_node', namespace=namespace, context=context,
                        cli_args=cli_args,
                        automatically_declare_parameters_from_overrides=True)
            try:
                name = node.get_fully_qualified_name()
                given = {key: _plain(parameter.value) for key, parameter
                         in node.get_parameters_by_prefix('').items()
                         if key not in ROS_OWN_PARAMETERS}
                read = {key: _plain(value) for key, value
                        in node_overrides(name, process, cli_args).items()}
                assert read == given, (
                    f'{name}: parameter_files no longer resolves as rclpy does, so the '
                    'unknown-parameter check would miss or invent names')
            finally:
                node.destroy_node()
    finally:
        context.try_shutdown()


def test_nested_namespace_sections_and_wildcards_are_resolved(tmp_path):
    path = _write(tmp_path, 'a.yaml', FIRST)
    nested = file_parameters([path], '/r1/controller_node')
    assert nested['own'] == 'nested' and nested['gains.kp'] == 1.5
    assert nested['one_level'] is True and nested['any_depth'] == 3
    assert nested['typed.names'] == ['r1', 'r2']
    assert file_parameters([path], '/controller_node')['own'] == 'root'
    assert 'own' not in file_parameters([path], '/r2/controller_node')


def test_the_demo_reads_a_nested_section(tmp_path):
    path = _write(tmp_path, 'a.yaml', 'r1:\n  controller_node:\n    ros__parameters:\n'
                                      '      sample_time: 0.05\n')
    assert node_parameter(path, '/r1/controller_node', 'sample_time', 0.1) == 0.05
    assert node_parameter(path, '/r2/controller_node', 'sample_time', 0.1) == 0.1


def test_a_list_of_mixed_types_is_refused_as_rcl_refuses_it(tmp_path):
    path = _write(tmp_path, 'a.yaml', '/**:\n  ros__parameters:\n    x: [1, a]\n')
    with pytest.raises(ParamsFileError, match='x: every item of a list'):
        read_sections(path)
