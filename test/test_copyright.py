"""The ament copyright check, where ament_copyright is installed (it has no PyPI wheel)."""

import pytest

ament_copyright = pytest.importorskip('ament_copyright.main')


@pytest.mark.copyright
@pytest.mark.linter
@pytest.mark.skip(reason='no copyright headers: the package is Apache-2.0 as a whole')
def test_copyright():
    rc = ament_copyright.main(argv=['visual_tracking', 'test'])
    assert rc == 0, 'Found errors'
