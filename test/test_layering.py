"""
The layering of ARCHITECTURE.md: what each layer may import, checked on every module.

Each module's imports are read with ``ast`` (function-level and ``TYPE_CHECKING`` imports
too, since they run or are read all the same), so no module is imported to check it: an import
against the table fails, naming the module, the line and the rule. A module outside every
layer fails as well, so a new subpackage gets its place in ARCHITECTURE.md.

Beyond the static table, what an import loads at run time: reading a trajectory
(``visual_tracking.file_schema``) needs neither the simulator nor the controller, checked in
a fresh interpreter, so modules other tests loaded cannot hide a dependency.
"""

import ast
import json
from pathlib import Path
import subprocess
import sys
from typing import Iterator, NamedTuple

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'visual_tracking'

#: The layer of each first name under ``visual_tracking`` (a subpackage or a module).
LAYER_OF = {'core': 'core', 'file_schema': 'files', 'parameter_files': 'files', 'paths': 'files',
            'vision': 'vision',
            'sim': 'sim', 'nodes': 'nodes', 'tools': 'tools', 'demo': 'demo',
            'bench': 'bench'}
#: The layers each layer may import besides itself (ARCHITECTURE.md's table).
MAY_IMPORT = {
    'core': set(),
    'files': {'core'},
    'vision': {'core'},
    'sim': {'core', 'files', 'vision'},
    'nodes': {'core', 'files', 'vision'},
    'tools': {'core', 'files', 'vision', 'nodes'},
    'demo': {'core', 'files', 'vision', 'sim', 'nodes'},
    'bench': {'core', 'files', 'vision', 'sim', 'nodes', 'tools', 'demo'},
}
#: Single modules allowed one layer more: the simulated robot's node wraps the simulated rig.
ALSO_MAY_IMPORT = {'visual_tracking.nodes.sim_robot_node': {'sim'}}
#: The layers that run without ROS.
ROS_FREE = {'core', 'files', 'vision', 'sim'}


class Import(NamedTuple):
    """One import statement's target in a module of the package."""

    module: str
    line: int
    target: str


def module_name(path: Path, root: Path = PACKAGE) -> str:
    """Return the dotted name of the file ``path`` of the package at ``root``."""
    parts = path.relative_to(root.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def imports_of(path: Path, root: Path = PACKAGE) -> Iterator[Import]:
    """Yield every import in ``path``, at any depth, relative ones resolved."""
    module = module_name(path, root)
    package = module if path.name == '__init__.py' else module.rpartition('.')[0]
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield Import(module, node.lineno, alias.name)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([node.module] if node.module else []))
            yield Import(module, node.lineno, base)


def layer(module: str) -> str | None:
    """Return the layer of a ``visual_tracking`` module (None: the package itself, or none)."""
    parts = module.split('.')
    return LAYER_OF.get(parts[1]) if len(parts) > 1 else None


def is_ros(module: str) -> bool:
    """Return whether ``module`` is a ROS client library or interface package."""
    top = module.partition('.')[0]
    return top == 'rclpy' or top.endswith(('_msgs', '_srvs', '_interfaces'))


def violations(root: Path = PACKAGE) -> list[str]:
    """Return one line per import against the layering in the package under ``root``."""
    found = []
    for path in sorted(root.rglob('*.py')):
        module = module_name(path, root)
        own = layer(module)
        if own is None:
            if module != 'visual_tracking':
                found.append(f'{module}: in no layer of ARCHITECTURE.md')
            continue
        allowed = {own} | MAY_IMPORT[own] | ALSO_MAY_IMPORT.get(module, set())
        for statement in imports_of(path, root):
            where = f'{statement.module}:{statement.line} imports {statement.target}'
            if statement.target.partition('.')[0] == 'visual_tracking':
                target = layer(statement.target)
                if target not in allowed:
                    found.append(f'{where}: {own} may import only '
                                 f'{", ".join(sorted(allowed))}')
            elif own in ROS_FREE and is_ros(statement.target):
                found.append(f'{where}: {own} runs without ROS')
    return found


def test_every_module_imports_only_what_its_layer_may():
    assert violations() == []


def _write(root: Path, name: str, text: str) -> None:
    path = root / 'visual_tracking' / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding='utf-8')


def test_an_import_against_the_layering_is_found_even_inside_a_function(tmp_path):
    # The rules on a tiny package: the check must see what it is there to see.
    _write(tmp_path, '__init__.py', '')
    _write(tmp_path, 'core/__init__.py', '')
    _write(tmp_path, 'core/law.py', 'import math\n\n\ndef f():\n'
                                    '    from visual_tracking.nodes import messages\n')
    _write(tmp_path, 'vision/__init__.py', 'from ..core import law\nfrom ..sim import rig\n')
    _write(tmp_path, 'sim/rig.py', 'from rclpy.node import Node\n')
    _write(tmp_path, 'nodes/messages.py', 'from visual_tracking.sim import rig\n')
    _write(tmp_path, 'nodes/sim_robot_node.py', 'from visual_tracking.sim import rig\n')
    _write(tmp_path, 'extra/thing.py', '')
    assert violations(tmp_path / 'visual_tracking') == [
        'visual_tracking.core.law:5 imports visual_tracking.nodes: core may import only core',
        'visual_tracking.extra.thing: in no layer of ARCHITECTURE.md',
        'visual_tracking.nodes.messages:1 imports visual_tracking.sim: nodes may import only '
        'core, files, nodes, vision',
        'visual_tracking.sim.rig:1 imports rclpy.node: sim runs without ROS',
        'visual_tracking.vision:2 imports visual_tracking.sim: vision may import only '
        'core, vision']


#: Packages that a trajectory reader must not pull in.
FORBIDDEN = ('visual_tracking.sim', 'visual_tracking.core.controller')

PROBE = """
import importlib, json, sys
importlib.import_module(sys.argv[1])
print(json.dumps(sorted(name for name in sys.modules if name.startswith('visual_tracking'))))
"""


def imported_modules(module: str) -> list[str]:
    """Return the ``visual_tracking`` modules loaded by importing ``module`` alone."""
    result = subprocess.run([sys.executable, '-c', PROBE, module], capture_output=True,
                            text=True, timeout=120, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize('module', [
    'visual_tracking.file_schema',
    pytest.param('visual_tracking.nodes.trajectory_node', marks=pytest.mark.ros),  # loads rclpy
])
def test_trajectory_readers_import_neither_simulator_nor_controller(module):
    loaded = imported_modules(module)
    assert module in loaded
    offending = [name for name in loaded
                 if any(name == bad or name.startswith(bad + '.') for bad in FORBIDDEN)]
    assert not offending, f'{module} imports {offending}'


def test_the_scenario_reader_does_import_the_simulator():
    # The check above is only meaningful if the probe sees a simulator import when one exists.
    assert 'visual_tracking.sim.simulator' in imported_modules('visual_tracking.sim.scenario')
