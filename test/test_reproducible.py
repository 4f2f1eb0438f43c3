"""The suite gives the same answer for the same commit: property tests draw no new examples."""

from hypothesis import given, settings, strategies as st
import pytest

DRAWN = []


@pytest.fixture(autouse=True)
def default_profile(request):
    """Skip under an explicit ``--hypothesis-profile`` (random runs explore on purpose)."""
    if request.config.getoption('hypothesis_profile', None) not in (None, 'derandomized'):
        pytest.skip('an explicit Hypothesis profile was asked for')


def test_hypothesis_is_derandomized_without_a_database():
    assert settings.default.derandomize
    assert settings.default.database is None


@settings(max_examples=20)
@given(value=st.floats(allow_nan=False))
def _draw(value):
    DRAWN.append(value)


def test_two_runs_of_a_property_test_draw_the_same_examples():
    _draw()
    first = list(DRAWN)
    DRAWN.clear()
    _draw()
    assert DRAWN == first
