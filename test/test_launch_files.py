"""
The launch files name only what exists: executables, parameter files, packages, namespaces.

``launch`` and ``launch_ros`` have no Jazzy wheels on PyPI, so the files are read with
:mod:`ast`, not imported: every ``Node(...)`` call's package, executable, name and namespace,
every ``DeclareLaunchArgument`` and ``LaunchConfiguration``, and the config and launch file
names they join into paths. These are checked against setup.py's console scripts, config/
and launch/, and each launched node against a section of its parameter file that names it.
The same checker is shown to catch wrong sources. Where ``launch_ros`` is importable, each
file is also loaded and its ``generate_launch_description()`` called.
"""

import ast
from dataclasses import dataclass, field
import importlib.util
from pathlib import Path
import re
import runpy
import sys
from typing import Iterator, Optional
import xml.etree.ElementTree as ElementTree

import pytest
import setuptools

from visual_tracking.nodes.team_start import TEAM_START_TOPIC
from visual_tracking.parameter_files import is_shared_section, read_params_file, section_matches
import yaml

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'launch'
CONFIG = ROOT / 'config'
PACKAGE = 'visual_tracking'
LAUNCH_FILES = sorted(LAUNCH.glob('*.launch.py'))
#: One ROS name token (node names, robot names).
NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
#: A relative or absolute namespace of name tokens.
NAMESPACE = re.compile(r'/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')
#: A string that names a file (descriptions and docstrings that mention one have spaces).
FILE_NAME = re.compile(r'[\w.-]+')
#: Stands for a namespace computed at launch time (one per robot).
PER_ROBOT = '<per robot>'

#: What each launch file starts: nodes in the root namespace, nodes per robot, the parameter
#: file by default, and the arguments it offers (those of included files too).
EXPECTED = {
    'sim_rig.launch.py': ({'camera_node', 'sim_robot_node'},
                          {'controller_node', 'trajectory_node'}, 'sim_rig.yaml',
                          {'params_file', 'use_sim_time', 'robots'}),
    'soccer_rig.launch.py': ({'camera_node', 'sim_robot_node'},
                             {'controller_node', 'trajectory_node'}, 'soccer_rig_3.yaml',
                             {'params_file', 'use_sim_time', 'robots'}),
    'real_rig.launch.py': ({'camera_node', 'controller_node', 'trajectory_node'}, set(),
                           'real_rig_template.yaml',
                           {'params_file', 'image_topic', 'cmd_vel_topic'}),
    'real_team.launch.py': ({'camera_node'}, {'controller_node', 'trajectory_node'},
                            'real_team_template.yaml',
                            {'params_file', 'image_topic', 'image_transport', 'cmd_vel_topic'}),
}


@dataclass
class LaunchedNode:
    """One ``Node(...)`` call: its package, executable, node name and namespace."""

    package: Optional[str]
    executable: Optional[str]
    name: Optional[str]
    namespace: Optional[str]
    has_parameters: bool
    line: int
    #: ``remappings=[(from, to), ...]``: a ``to`` given as LaunchConfiguration('x') is ``'$(x)'``.
    remappings: tuple = ()


@dataclass
class LaunchSource:
    """What a launch file's source names, read without running it."""

    nodes: list = field(default_factory=list)
    #: DeclareLaunchArgument name -> its default if written as a string, else None.
    arguments: dict = field(default_factory=dict)
    configurations: set = field(default_factory=set)
    share_packages: set = field(default_factory=set)
    #: Names of parameter files and other files of config/ (``.yaml``, ``.xml``).
    config_files: set = field(default_factory=set)
    launch_files: set = field(default_factory=set)
    generates: bool = False
    #: A module-level ``ROBOTS = ('r1', ...)``: the robots a file starts nodes for.
    robots: tuple = ()
    #: DeclareLaunchArgument name -> its ``choices``, if written out as strings.
    choices: dict = field(default_factory=dict)
    #: Node name -> the texts of its ``ros_arguments`` (LaunchConfiguration('x') as ``'$(x)'``).
    ros_arguments: dict = field(default_factory=dict)


def text(node: Optional[ast.AST]) -> Optional[str]:
    """Return the string a node spells out, or None if it is anything else."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    return None


def called(call: ast.Call) -> str:
    """Return the name a call is made by (``Node`` for ``Node(...)`` and ``actions.Node(...)``)."""
    function = call.func
    return function.attr if isinstance(function, ast.Attribute) else getattr(function, 'id', '')


def argument(call: ast.Call, keyword: str, position: Optional[int] = None) -> Optional[ast.AST]:
    """Return the expression given for ``keyword`` (or at ``position``), or None."""
    for item in call.keywords:
        if item.arg == keyword:
            return item.value
    if position is not None and len(call.args) > position:
        return call.args[position]
    return None


def gives_parameters(call: ast.Call) -> bool:
    """Whether a ``Node(...)`` passes parameters: ``parameters=`` or a ``--params-file``."""
    ros_arguments = argument(call, 'ros_arguments')
    return argument(call, 'parameters') is not None or ros_arguments is not None and any(
        text(item) == '--params-file' for item in ast.walk(ros_arguments))


def remapping_rules(call: ast.Call) -> tuple:
    """Return a ``Node(...)``'s ``remappings`` as (from, to) texts (None: not written out)."""
    written = argument(call, 'remappings')
    if not isinstance(written, (ast.List, ast.Tuple)):
        return ()
    rules = []
    for rule in written.elts:
        if isinstance(rule, ast.Tuple) and len(rule.elts) == 2:
            source, target = rule.elts
            if isinstance(target, ast.Call) and called(target) == 'LaunchConfiguration':
                target = f'$({text(argument(target, "variable_name", 0))})'
            else:
                target = text(target)
            rules.append((text(source), target))
    return tuple(rules)


def configuration_texts(node: ast.AST) -> Iterator[str]:
    """
    Yield the texts of a (nested) list in order: strings as written, other values as ``$(x)``.

    ``LaunchConfiguration('x')`` is ``$(x)``, and so is a variable ``x``, which the launch
    files name after the configuration it holds.
    """
    if isinstance(node, (ast.List, ast.Tuple)):
        for item in node.elts:
            yield from configuration_texts(item)
    elif isinstance(node, ast.Call) and called(node) == 'LaunchConfiguration':
        yield f'$({text(argument(node, "variable_name", 0))})'
    elif isinstance(node, ast.Name):
        yield f'$({node.id})'
    elif text(node) is not None:
        yield text(node)


def read_launch(source: str) -> LaunchSource:
    """Collect the nodes, arguments and file names of a launch file's source."""
    tree = ast.parse(source)
    found = LaunchSource(generates=any(
        isinstance(statement, ast.FunctionDef) and statement.name == 'generate_launch_description'
        for statement in tree.body))
    for statement in tree.body:
        if (isinstance(statement, ast.Assign) and [getattr(target, 'id', None) for target in
                                                   statement.targets] == ['ROBOTS']):
            found.robots = tuple(text(item) for item in statement.value.elts)
    for node in ast.walk(tree):
        name = text(node)
        if name is not None and FILE_NAME.fullmatch(name):
            if name.endswith('.launch.py'):
                found.launch_files.add(name)
            elif name.endswith(('.yaml', '.xml')):
                found.config_files.add(name)
        if not isinstance(node, ast.Call):
            continue
        kind = called(node)
        if kind == 'Node':
            namespace = argument(node, 'namespace')
            found.nodes.append(LaunchedNode(
                text(argument(node, 'package')), text(argument(node, 'executable')),
                text(argument(node, 'name')),
                None if namespace is None else text(namespace) or PER_ROBOT,
                gives_parameters(node), node.lineno, remapping_rules(node)))
            written = argument(node, 'ros_arguments')
            if written is not None:
                found.ros_arguments[text(argument(node, 'name'))] = list(
                    configuration_texts(written))
        elif kind == 'DeclareLaunchArgument':
            name = text(argument(node, 'name', 0))
            found.arguments[name] = text(argument(node, 'default_value', 1))
            choices = argument(node, 'choices')
            if isinstance(choices, ast.List):
                found.choices[name] = [text(item) for item in choices.elts]
        elif kind == 'LaunchConfiguration' and text(argument(node, 'variable_name', 0)):
            found.configurations.add(text(argument(node, 'variable_name', 0)))
        elif kind == 'get_package_share_directory':
            found.share_packages.add(text(argument(node, 'package_name', 0)))
    return found


def console_scripts_and_data_files(monkeypatch) -> tuple:
    """Run setup.py with setuptools.setup replaced; return its console scripts and data_files."""
    captured = {}
    monkeypatch.chdir(ROOT)  # its globs are relative to the package root
    monkeypatch.setattr(setuptools, 'setup', lambda **kwargs: captured.update(kwargs))
    runpy.run_path(str(ROOT / 'setup.py'))
    scripts = {entry.split('=')[0].strip()
               for entry in captured['entry_points']['console_scripts']}
    return scripts, captured['data_files']


def launch_problems(source: str, scripts: set, config_files: set, launch_files: set) -> list:
    """
    Return what is wrong with a launch file's source, one line each (empty: nothing).

    Every node is one of ``scripts`` of this package, with a node name, a valid namespace if
    one is written out, and parameters; every config or launch file named is one of
    ``config_files`` / ``launch_files``; every LaunchConfiguration is declared in the file.
    """
    found = read_launch(source)
    problems = [] if found.generates else ['no generate_launch_description()']
    for node in found.nodes:
        where = f'Node(...) at line {node.line}'
        if node.package != PACKAGE:
            problems.append(f'{where}: package {node.package!r} is not {PACKAGE!r}')
        if node.executable not in scripts:
            problems.append(f'{where}: executable {node.executable!r} is not a console script '
                            f'of setup.py ({", ".join(sorted(scripts))})')
        if node.name is None or not NAME.fullmatch(node.name):
            problems.append(f'{where}: name {node.name!r} is not written out as a ROS name')
        if node.namespace not in (None, PER_ROBOT) and not NAMESPACE.fullmatch(node.namespace):
            problems.append(f'{where}: namespace {node.namespace!r} is not a ROS namespace')
        if not node.has_parameters:
            problems.append(f'{where}: no parameters (the params file)')
    problems += [f'get_package_share_directory({package!r}) is not {PACKAGE!r}'
                 for package in sorted(found.share_packages - {PACKAGE}, key=str)]
    problems += [f'config file {name!r} is not in config/'
                 for name in sorted(found.config_files - config_files)]
    problems += [f'launch file {name!r} is not in launch/'
                 for name in sorted(found.launch_files - launch_files)]
    problems += [f'LaunchConfiguration({name!r}) has no DeclareLaunchArgument'
                 for name in sorted(found.configurations - set(found.arguments))]
    return problems


@dataclass
class Launch:
    """What ``ros2 launch`` of one file starts, with its arguments and their defaults."""

    nodes: list
    params_file: Optional[str]
    arguments: dict
    #: The file's own ``ROBOTS``, for a file that has no ``robots`` argument.
    fixed_robots: tuple = ()

    def robots(self) -> list:
        """Return the default robot names; empty: one robot in the root namespace."""
        given = [name for name in (self.arguments.get('robots') or '').split(',') if name]
        return given or list(self.fixed_robots)


def launched(name: str) -> Launch:
    """
    Return what ``ros2 launch visual_tracking NAME`` starts, with the files it includes.

    The file's own parameter file and argument defaults override those of an included file.
    """
    found = read_launch((LAUNCH / name).read_text(encoding='utf-8'))
    launch = Launch(list(found.nodes), None, {})
    for included in sorted(found.launch_files):
        inner = launched(included)
        launch = Launch(launch.nodes + inner.nodes, inner.params_file,
                        {**launch.arguments, **inner.arguments})
    params_files = {name for name in found.config_files if name.endswith('.yaml')}
    assert len(params_files) <= 1, f'{name}: which parameter file is the default?'
    return Launch(launch.nodes, next(iter(params_files), launch.params_file),
                  {**launch.arguments, **found.arguments}, found.robots)


# --- the launch files against the package ------------------------------------------------------

@pytest.fixture
def package_files(monkeypatch) -> tuple:
    """Return setup.py's console scripts and the names in config/ and launch/."""
    scripts, _ = console_scripts_and_data_files(monkeypatch)
    return (scripts, {path.name for path in CONFIG.iterdir() if path.is_file()},
            {path.name for path in LAUNCH_FILES})


def test_the_launch_folder_holds_the_expected_launch_files():
    assert {path.name for path in LAUNCH_FILES} == set(EXPECTED)


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda path: path.name)
def test_a_launch_file_names_only_what_exists(path, package_files):
    assert launch_problems(path.read_text(encoding='utf-8'), *package_files) == []


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda path: path.name)
def test_a_launch_file_starts_its_nodes_where_its_parameter_file_has_their_sections(path):
    root_nodes, robot_nodes, params_file, arguments = EXPECTED[path.name]
    launch = launched(path.name)
    assert launch.params_file == params_file
    assert set(launch.arguments) == arguments
    nodes = launch.nodes
    assert {node.name for node in nodes if node.namespace is None} == root_nodes
    assert {node.name for node in nodes if node.namespace == PER_ROBOT} == robot_nodes
    assert len(nodes) == len({node.name for node in nodes}), 'a node is started twice'
    namespaces = [f'/{robot}' for robot in launch.robots()] or ['']
    sections = [section for section, _ in read_params_file(str(CONFIG / params_file))
                if not is_shared_section(section)]
    for node in nodes:
        for namespace in namespaces if node.namespace == PER_ROBOT else ['']:
            full_name = f'{namespace}/{node.name}'
            assert any(section_matches(section, full_name) for section in sections), (
                f'{params_file} has no section for {full_name}')


def test_the_real_rig_gives_camera_node_the_drivers_image_topic():
    """The one remapping covers compressed input too: camera_node appends /compressed."""
    launch = launched('real_rig.launch.py')
    camera, = [node for node in launch.nodes if node.name == 'camera_node']
    assert camera.remappings == (('image_raw', '$(image_topic)'),)
    assert launch.arguments['image_topic'] == 'image_raw'


def test_the_real_team_controls_the_robots_its_camera_sees():
    launch = launched('real_team.launch.py')
    document = yaml.safe_load((CONFIG / launch.params_file).read_text(encoding='utf-8'))
    assert document['camera_node']['ros__parameters']['robots'] == launch.robots() == [
        'r1', 'r2', 'r3']


def test_the_real_team_takes_usb_cams_images_raw_or_compressed():
    found = read_launch((LAUNCH / 'real_team.launch.py').read_text(encoding='utf-8'))
    camera, = [node for node in found.nodes if node.name == 'camera_node']
    assert camera.remappings == (('image_raw', '$(image_topic)'),)
    assert found.arguments['image_topic'] == '/image_raw'  # usb_cam_node_exe at the root
    assert found.arguments['image_transport'] == 'raw'
    assert found.choices['image_transport'] == ['raw', 'compressed']
    # After the params file and with the node's name: it beats the node's own section.
    assert found.ros_arguments['camera_node'] == [
        '--params-file', '$(params_file)', '-p', 'camera_node:image_transport:=',
        '$(image_transport)']


def test_the_real_team_sends_each_robots_commands_to_its_base():
    found = read_launch((LAUNCH / 'real_team.launch.py').read_text(encoding='utf-8'))
    controllers = [node for node in found.nodes if node.name == 'controller_node']
    assert [node.remappings for node in controllers] == [(('cmd_vel', '$(cmd_vel_topic)'),)]
    assert [node.namespace for node in controllers] == [PER_ROBOT]
    # Relative: in each robot's namespace, diff_drive_controller's ~/cmd_vel.
    assert found.arguments['cmd_vel_topic'] == 'diff_drive_controller/cmd_vel'


def test_the_soccer_rig_controls_the_robots_its_camera_and_simulator_serve():
    launch = launched('soccer_rig.launch.py')
    document = yaml.safe_load((CONFIG / launch.params_file).read_text(encoding='utf-8'))
    for node in ('sim_robot_node', 'camera_node'):
        assert document[node]['ros__parameters']['robots'] == launch.robots() == [
            'r1', 'r2', 'r3']


def test_setup_installs_every_launch_and_config_file(monkeypatch):
    _, data_files = console_scripts_and_data_files(monkeypatch)
    installed = {(folder, Path(path).name) for folder, paths in data_files for path in paths}
    for folder in (LAUNCH, CONFIG):
        for path in folder.iterdir():
            if path.is_file():
                assert (f'share/{PACKAGE}/{folder.name}', path.name) in installed, path


def test_package_xml_depends_on_what_the_launch_files_import():
    declared = {element.text for element in ElementTree.parse(ROOT / 'package.xml').iter()
                if element.tag in ('exec_depend', 'depend')}
    imported = set()
    for path in LAUNCH_FILES:
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                imported |= {alias.name.partition('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom):
                imported.add(node.module.partition('.')[0])
    assert imported - set(sys.stdlib_module_names) - declared == set()


# --- the checker catches wrong launch files ---------------------------------------------------

GOOD_SOURCE = """
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory('visual_tracking')
    return LaunchDescription([
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'sim_rig.yaml')),
        Node(package='visual_tracking', executable='controller_node', name='controller_node',
             namespace='r1', parameters=[LaunchConfiguration('params_file')]),
    ])
"""


def test_the_checker_passes_a_good_source(package_files):
    assert launch_problems(GOOD_SOURCE, *package_files) == []


@pytest.mark.parametrize('written, wrong, problem', [
    ("executable='controller_node'", "executable='controler_node'", "'controler_node' is not"),
    ("package='visual_tracking'", "package='visual_trackng'", "package 'visual_trackng'"),
    ("name='controller_node'", "name=f'{share}'", 'name None is not written out'),
    ("namespace='r1'", "namespace='r-1'", "namespace 'r-1' is not"),
    ("parameters=[LaunchConfiguration('params_file')]", 'output="screen"', 'no parameters'),
    ("parameters=[LaunchConfiguration('params_file')]", "ros_arguments=['-p', 'seed:=1']",
     'no parameters'),
    ("'sim_rig.yaml'", "'sim_rigg.yaml'", "'sim_rigg.yaml' is not in config/"),
    ("'sim_rig.yaml'", "'fastdds.xml'", "'fastdds.xml' is not in config/"),
    ("('visual_tracking')", "('visual_tracker')", "get_package_share_directory('visual_tra"),
    ("LaunchConfiguration('params_file')", "LaunchConfiguration('param_file')",
     "LaunchConfiguration('param_file') has no DeclareLaunchArgument"),
    ('def generate_launch_description', 'def generate_description',
     'no generate_launch_description()'),
    ("'config', 'sim_rig.yaml'", "'launch', 'sim.launch.py'", "'sim.launch.py' is not in"),
], ids=['executable', 'package', 'name', 'namespace', 'parameters', 'ros_arguments',
        'params_file',
        'profile_file', 'share_directory', 'configuration', 'generate', 'included_file'])
def test_the_checker_catches_a_wrong_source(package_files, written, wrong, problem):
    assert written in GOOD_SOURCE
    problems = launch_problems(GOOD_SOURCE.replace(written, wrong, 1), *package_files)
    assert any(problem in line for line in problems), problems


# --- with launch_ros installed: the files load and describe a launch ----------------------------

def load_launch_file(path: Path):
    """Import a launch file as ``ros2 launch`` does, from its path."""
    spec = importlib.util.spec_from_file_location(path.name.replace('.', '_'), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.ros
@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda path: path.name)
def test_a_launch_file_generates_a_description_with_its_arguments(path):
    pytest.importorskip('launch_ros', reason='launch_ros has no Jazzy wheel on PyPI')
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    from launch import LaunchDescription
    try:
        get_package_share_directory(PACKAGE)
    except PackageNotFoundError:
        pytest.skip('visual_tracking is not in the ament index: colcon build, then source '
                    'install/setup.bash')
    description = load_launch_file(path).generate_launch_description()
    assert isinstance(description, LaunchDescription)
    arguments = {argument.name for argument in description.get_launch_arguments()}
    assert arguments == EXPECTED[path.name][3]


@pytest.mark.ros
def test_the_robots_argument_is_split_into_ros_names():
    pytest.importorskip('launch_ros', reason='launch_ros has no Jazzy wheel on PyPI')
    robot_names = load_launch_file(LAUNCH / 'sim_rig.launch.py').robot_names
    assert robot_names(' r1, r2,,r3 ') == ['r1', 'r2', 'r3']
    assert robot_names('') == []
    for wrong in ('r-1', '1r', 'r1,r1'):
        with pytest.raises(ValueError, match='robots'):
            robot_names(wrong)


def test_the_real_team_starts_on_one_stamp():
    """vt-start publishes the team's start on /team/start_at, as on the simulated team."""
    found = read_launch((LAUNCH / 'real_team.launch.py').read_text(encoding='utf-8'))
    references = [node for node in found.nodes if node.name == 'trajectory_node']
    assert [node.namespace for node in references] == [PER_ROBOT]
    assert [node.remappings for node in references] == [(('start_at', TEAM_START_TOPIC),)]
