"""
package.xml declares every package the installed code imports.

So ``rosdep install`` and ``colcon build`` on a full ROS 2 install give a package that runs.

Here the ROS packages come from PyPI wheels, so a missing ``<exec_depend>`` would go
unnoticed (``std_msgs`` once did). Each top-level import of ``visual_tracking/`` is
classified by the distribution that provides it: a ROS package (a ``ros-*`` wheel) must be
an ``exec_depend`` by its own name, any other third-party one by its rosdep key.
"""

from __future__ import annotations

import ast
from importlib.metadata import packages_distributions
from pathlib import Path
import sys
import xml.etree.ElementTree as ElementTree

ROOT = Path(__file__).resolve().parents[1]
#: rosdep keys of the non-ROS imports (python3-*-pip: no system package, pip installs it).
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'cv2': 'python3-opencv', 'yaml': 'python3-yaml',
               'ruamel': 'python3-ruamel.yaml', 'matplotlib': 'python3-matplotlib',
               'scipy': 'python3-scipy', 'mcap': 'python3-mcap-pip'}


def imported_top_level_names() -> set[str]:
    names = set()
    for path in list((ROOT / 'visual_tracking').rglob('*.py')) + list(
            (ROOT / 'launch').glob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                names |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names - set(sys.stdlib_module_names) - {'visual_tracking'}


def exec_depends() -> set[str]:
    tree = ElementTree.parse(ROOT / 'package.xml')
    return {element.text.strip() for element in tree.getroot().iter('exec_depend')}


def test_every_import_is_declared_in_package_xml():
    providers = packages_distributions()
    declared = exec_depends()
    missing = []
    for name in sorted(imported_top_level_names()):
        distributions = providers.get(name, [])
        ros = any(distribution.startswith('ros-') for distribution in distributions)
        key = name if ros or name in ('launch', 'launch_ros') else ROSDEP_KEYS.get(name)
        if key is None:
            missing.append(f'{name}: no rosdep key known (add it to ROSDEP_KEYS and package.xml)')
        elif key not in declared:
            missing.append(f'{name}: <exec_depend>{key}</exec_depend> missing')
    assert missing == []


def test_the_check_sees_the_ros_packages_the_nodes_import():
    """The classification works here: the wheels say they are ROS packages."""
    names = imported_top_level_names()
    assert {'rclpy', 'std_msgs', 'geometry_msgs', 'numpy', 'cv2'} <= names
    assert any(distribution.startswith('ros-')
               for distribution in packages_distributions()['std_msgs'])
