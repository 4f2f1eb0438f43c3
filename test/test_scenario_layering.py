"""
Module boundaries: reading a trajectory needs neither the simulator nor the controller.

``visual_tracking.file_schema`` holds the schema and the trajectory/camera parsing;
``visual_tracking.sim.scenario`` builds the simulator's ``Experiment`` on top of it. Each
import runs in a fresh interpreter, so modules other tests loaded cannot hide a dependency.
"""

import json
import subprocess
import sys

import pytest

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
