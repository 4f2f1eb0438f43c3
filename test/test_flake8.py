"""The ament flake8 rules (99 columns, Google import order, quotes, pep257) on the package."""

import subprocess
import sys

import pytest

#: flake8 forks a pool of workers. Forked from the test process, which holds DDS threads
#: from the tests before, a worker once crashed (a segfault in ``namedtuple``) and the
#: pool waited for it forever: flake8 runs in a process of its own.
_FLAKE8 = """
import sys
from ament_flake8.main import main_with_errors
rc, errors = main_with_errors(argv=['visual_tracking', 'test', 'launch', 'setup.py'])
print(f'Found {len(errors)} code style errors / warnings:')
print('\\n'.join(errors))
sys.exit(rc)
"""


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    result = subprocess.run([sys.executable, '-c', _FLAKE8], capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
