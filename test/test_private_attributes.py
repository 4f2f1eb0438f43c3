"""
No module of the package reads another object's private attributes.

A private attribute of rclpy (``node._parameter_overrides``, ``executor._executor``) or of
another module of ours can be renamed without notice; the code then breaks, or, worse,
fails open. Only ``self``/``cls`` may be followed by ``._name``, besides the documented
underscore APIs of the standard library.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'visual_tracking'
#: Public APIs that start with an underscore: ``os._exit`` and namedtuple's methods.
UNDERSCORE_APIS = {'_exit', '_replace', '_asdict', '_fields', '_make'}


def private_reads(source: str) -> list[str]:
    found = []  # (line, what)
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Attribute) and node.attr.startswith('_')
                and not node.attr.startswith('__') and node.attr not in UNDERSCORE_APIS
                and not (isinstance(node.value, ast.Name) and node.value.id in ('self', 'cls'))):
            found.append((node.lineno, ast.unparse(node)))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and any(
                alias.name.startswith('_') for alias in node.names):
            found.append((node.lineno, f'from {node.module} import a private name'))
    return [f'{line}: {what}' for line, what in sorted(found)]


def test_no_module_reads_a_private_attribute_of_another_object():
    found = {str(path.relative_to(PACKAGE)): private_reads(path.read_text(encoding='utf-8'))
             for path in sorted(PACKAGE.rglob('*.py'))}
    assert {path: lines for path, lines in found.items() if lines} == {}


def test_the_check_finds_what_it_forbids():
    source = ('overrides = node._parameter_overrides\nself._mine = 1\nos._exit(0)\n'
              'from rclpy.node import _helper\n')
    assert private_reads(source) == ['1: node._parameter_overrides',
                                     '4: from rclpy.node import a private name']
