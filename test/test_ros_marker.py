"""
The ``ros`` mark is honest: a test module that does not carry it as a whole loads no ROS.

A module marked ``ros`` by its ``pytestmark`` may import rclpy and ROS messages at its top.
Any other module, and conftest.py, must not, so that ``-m "not ros"`` needs no ROS: its few
tests that do need ROS import it inside and carry the mark themselves. The modules are
imported one after the other in a fresh interpreter, and each one is charged with the ROS
packages that appeared while it was imported, so modules that other tests loaded cannot
hide an import (nor can an earlier offender: see ros_loaded_by).
"""

import ast
import json
from pathlib import Path
import subprocess
import sys

import pytest

TESTS = Path(__file__).parent

#: argv: the directory to import from, then the modules in order; prints what each loaded.
PROBE = """
import importlib, json, sys
import pytest
sys.path.insert(0, sys.argv[1])


def ros_packages():
    tops = {name.partition('.')[0] for name in sys.modules}
    return {top for top in tops
            if top == 'rclpy' or top.endswith(('_msgs', '_srvs', '_interfaces'))}


loaded = {}
for module in sys.argv[2:]:
    before = ros_packages()
    try:
        importlib.import_module(module)
    except pytest.skip.Exception:
        pass  # a module-level importorskip (an absent linter) is not a ROS import
    if ros_packages() - before:
        loaded[module] = sorted(ros_packages() - before)
print(json.dumps(loaded))
"""


def marked_ros(source: str) -> bool:
    """Whether the module ``source`` assigns a ``pytestmark`` that carries the ros mark."""
    for statement in ast.parse(source).body:
        if isinstance(statement, ast.Assign) and any(
                isinstance(target, ast.Name) and target.id == 'pytestmark'
                for target in statement.targets):
            return any(isinstance(node, ast.Attribute) and node.attr == 'ros'
                       for node in ast.walk(statement.value))
    return False


def probe(modules: list, directory: Path) -> dict:
    """Import ``modules`` in order in one fresh interpreter; return what each loaded of ROS."""
    result = subprocess.run([sys.executable, '-c', PROBE, str(directory), *modules],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def ros_loaded_by(modules: list, directory: Path = TESTS) -> dict:
    """
    Return ``{module: [ROS packages]}`` for those of ``modules`` whose import loads ROS.

    Once one module has loaded rclpy, a later one importing it adds nothing: each offender
    found is left out and the rest probed again, so one run suffices when all are clean.
    """
    loaded = {}
    while found := probe([module for module in modules if module not in loaded], directory):
        loaded.update(found)
    return loaded


def test_modules_not_marked_ros_load_no_ros():
    modules = ['conftest'] + sorted(
        path.stem for path in TESTS.glob('test_*.py')
        if not marked_ros(path.read_text(encoding='utf-8')))
    loaded = ros_loaded_by(modules)
    assert not loaded, (f'imported at the top of modules not marked ros: {loaded}; mark the '
                        f'module (pytestmark = pytest.mark.ros) or import inside a ros test')


def test_the_probe_charges_each_module_that_imports_ros(tmp_path):
    # The check above is only meaningful if the probe sees a ROS import when one is made.
    (tmp_path / 'example_msgs').mkdir()
    (tmp_path / 'example_msgs' / '__init__.py').write_text('')
    (tmp_path / 'plain.py').write_text('import json\n')
    (tmp_path / 'with_messages.py').write_text('import example_msgs\n')
    (tmp_path / 'after.py').write_text('import example_msgs\n')
    assert ros_loaded_by(['plain', 'with_messages', 'after'], tmp_path) == {
        'with_messages': ['example_msgs'], 'after': ['example_msgs']}


@pytest.mark.parametrize('source, marked', [
    ('pytestmark = pytest.mark.ros\n', True),
    ('pytestmark = pytest.mark.ros(domain_id=61)\n', True),
    ('pytestmark = [pytest.mark.linter, pytest.mark.ros]\n', True),
    ('pytestmark = pytest.mark.linter\n', False),
    ('@pytest.mark.ros\ndef test_one():\n    pass\n', False),
    ('import rclpy\n', False),
], ids=['mark', 'mark_with_domain', 'in_a_list', 'other_mark', 'one_test_only', 'unmarked'])
def test_module_marks_are_read_from_pytestmark(source, marked):
    assert marked_ros(source) == marked
