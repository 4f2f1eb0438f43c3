"""
Every ``vt-*`` command the README and ARCHITECTURE.md name is installed and answers ``--help``.

Commands move (the benchmarks went to ``visual_tracking/bench/``, ``vt-bench`` became
``vt-bench-controller``): a name left behind in the documents, or an entry point whose
module moved, is found here rather than by a user following the README.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from pathlib import Path
import re
import subprocess

from visual_tracking.demo.processes import node_command

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = ('README.md', 'ARCHITECTURE.md')
#: ``vt-bench-<name>`` is the benchmarks' naming scheme, not a command.
COMMAND = re.compile(r'\bvt-[a-z]+(?:-[a-z]+)*\b(?!-?<)')


def documented_commands() -> set[str]:
    return {name for document in DOCUMENTS
            for name in COMMAND.findall((ROOT / document).read_text(encoding='utf-8'))}


def installed_commands() -> set[str]:
    return {point.name for point in entry_points(group='console_scripts')
            if point.value.startswith('visual_tracking.')}


def test_every_documented_command_is_an_entry_point_of_the_package():
    documented = documented_commands()
    assert {'vt-demo', 'vt-bench-controller', 'vt-rig'} <= documented
    assert sorted(documented - installed_commands()) == []


def test_every_documented_command_answers_help():
    commands = sorted(documented_commands() & installed_commands())
    # Found as the demo finds a node (next to this interpreter first): the venv's commands
    # need not be on PATH.
    runs = {name: subprocess.Popen(node_command(name) + ['--help'], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True) for name in commands}
    failed = {}
    for name, run in runs.items():
        out, err = run.communicate(timeout=120)
        if run.returncode != 0 or not out.strip():
            failed[name] = (run.returncode, err[-300:])
    assert failed == {}
