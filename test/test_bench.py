"""The benchmarks' package: every vt-bench-* in the README's table, the old names, the ending."""

import json
from pathlib import Path
import re

import pytest

from visual_tracking.bench import controller
from visual_tracking.bench.report import report

ROOT = Path(__file__).resolve().parents[1]


def _benchmark_commands() -> dict[str, str]:
    """setup.py's vt-bench* console scripts: command -> module:function."""
    text = (ROOT / 'setup.py').read_text(encoding='utf-8')
    return dict(re.findall(r"'(vt-bench[\w-]*) = ([\w.]+:\w+)'", text))


def test_every_benchmark_is_a_module_of_the_bench_package_in_the_readme_table():
    commands = _benchmark_commands()
    assert set(commands) >= {'vt-bench-controller', 'vt-bench-detect', 'vt-bench-latency',
                             'vt-bench-camera-rate', 'vt-bench-team', 'vt-bench-goals'}
    assert all(target.startswith('visual_tracking.bench.') for target in commands.values())
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    table = readme[readme.index('## Benchmarks'):]
    rows = re.findall(r'^\| `(vt-bench[\w-]*)` \| `bench/(\w+)\.py` \|', table, re.MULTILINE)
    new_names = {name for name, target in commands.items() if target.endswith(':main')}
    assert {name for name, _ in rows} == new_names
    for name, module in rows:
        assert commands[name] == f'visual_tracking.bench.{module}:main'


@pytest.mark.parametrize('old, new', [('vt-bench', 'vt-bench-controller'),
                                      ('vt-bench-rig', 'vt-bench-team')])
def test_an_old_name_runs_the_new_command(old, new):
    commands = _benchmark_commands()
    module, function = commands[old].split(':')
    assert function == 'old_name_main'
    assert commands[new] == f'{module}:main'


def test_the_old_name_says_it_was_renamed_and_shows_the_new_help(capsys):
    with pytest.raises(SystemExit) as finished:
        controller.old_name_main(['--help'])
    assert finished.value.code == 0
    captured = capsys.readouterr()
    assert 'vt-bench is now vt-bench-controller' in captured.err
    assert captured.out.startswith('usage: vt-bench-controller')


def test_the_report_prints_one_json_line_and_writes_the_file(tmp_path, capsys):
    figures = {'step_median_us': 12.5, 'runs': 3}
    output = tmp_path / 'figures.json'
    assert report('vt-bench-x', figures, output) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == figures
    assert json.loads(output.read_text(encoding='utf-8')) == figures


def test_a_file_that_cannot_be_written_is_said_and_fails(tmp_path, capsys):
    assert report('vt-bench-x', {'a': 1}, tmp_path / 'missing' / 'figures.json') == 1
    assert 'vt-bench-x: cannot write' in capsys.readouterr().err
