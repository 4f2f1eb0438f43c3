"""
``vt-simulate --csv`` and the scenario key ``camera.heading_noise_variance`` (no ROS).

The CSV is read back and compared with independent :func:`simulate` calls seeded the way
``simulate_main`` seeds its runs (``seed + run``); the scenario key is parsed from the
shipped paper scenario with the key added, removed or made invalid.
"""

import csv
from pathlib import Path

import numpy as np
import pytest
from visual_tracking.file_schema import ScenarioError
from visual_tracking.paths import config_file
from visual_tracking.sim.cli import simulate_main
from visual_tracking.sim.scenario import load_scenario, parse_scenario
from visual_tracking.sim.simulator import simulate
import yaml

COLUMNS = ['run', 't', 'reference_u', 'reference_v', 'true_u', 'true_v', 'linear_velocity',
           'angular_velocity']
REPEATS = 2
DURATION = 3.0  # s: 30 samples of Ts = 0.1 s
SEED = 7


def _paper_document() -> dict:
    """Return the shipped paper scenario as loaded from YAML."""
    with open(config_file('paper_scenario.yaml'), encoding='utf-8') as stream:
        return yaml.safe_load(stream)


@pytest.fixture
def short_scenario(tmp_path: Path) -> Path:
    """Write the paper scenario with 2 repeats, a 3 s duration and seed 7."""
    document = _paper_document()
    document.update(repeats=REPEATS, duration=DURATION, seed=SEED)
    path = tmp_path / 'short_scenario.yaml'
    path.write_text(yaml.safe_dump(document), encoding='utf-8')
    return path


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline='', encoding='utf-8') as stream:
        rows = list(csv.reader(stream))
    return rows[0], rows[1:]


def test_csv_header_rows_and_values_match_independent_simulations(
        short_scenario, tmp_path, capsys):
    """The CSV holds every run's samples, equal to ``simulate`` with seed ``seed + run``."""
    out = tmp_path / 'runs.csv'
    assert simulate_main([str(short_scenario), '--csv', str(out)]) == 0
    capsys.readouterr()
    header, rows = _read_csv(out)
    assert header == COLUMNS

    scenario = load_scenario(short_scenario)
    assert scenario.repeats == REPEATS and scenario.seed == SEED
    samples = scenario.experiment.sample_count
    assert samples == 30
    assert len(rows) == REPEATS * samples

    table = np.array([[float(value) for value in row] for row in rows])
    for run in range(REPEATS):
        expected = simulate(scenario.experiment, np.random.default_rng(SEED + run))
        block = table[run * samples:(run + 1) * samples]
        assert np.all(block[:, 0] == run)
        columns = (expected.time, expected.reference[:, 0], expected.reference[:, 1],
                   expected.true_image[:, 0], expected.true_image[:, 1],
                   expected.linear_velocity, expected.angular_velocity)
        for index, values in enumerate(columns, start=1):
            np.testing.assert_allclose(block[:, index], values, rtol=0.0, atol=1e-12,
                                       err_msg=COLUMNS[index])
    # The runs see different noise, so the per-run seeding is really checked.
    assert not np.array_equal(table[:samples, 1:], table[samples:, 1:])


def test_csv_run_column_is_an_integer_index(short_scenario, tmp_path, capsys):
    """``run`` is written as 0, 1, ... (not 0.0) and each run starts at t = 0."""
    out = tmp_path / 'runs.csv'
    assert simulate_main([str(short_scenario), '--csv', str(out)]) == 0
    capsys.readouterr()
    _, rows = _read_csv(out)
    assert sorted({row[0] for row in rows}) == [str(run) for run in range(REPEATS)]
    assert [float(row[1]) for row in rows if row[0] == '1'][0] == 0.0


def test_csv_to_an_unwritable_path_is_an_error(short_scenario, tmp_path, capsys):
    """A CSV path in a missing directory gives exit status 2 and a message naming it."""
    out = tmp_path / 'missing' / 'runs.csv'
    assert simulate_main([str(short_scenario), '--csv', str(out)]) == 2
    assert str(out) in capsys.readouterr().err


def test_csv_option_help_names_columns_and_units(capsys):
    """``--help`` documents the CSV columns and their units."""
    with pytest.raises(SystemExit):
        simulate_main(['--help'])
    help_text = ' '.join(capsys.readouterr().out.split())
    assert '--csv OUT' in help_text
    assert ', '.join(COLUMNS) in help_text
    for unit in ('(s)', '(px)', '(m/s, rad/s)'):
        assert unit in help_text


# camera.heading_noise_variance --------------------------------------------------------------

@pytest.mark.parametrize('value', [0.01, 0.0, 2])
def test_heading_noise_variance_present_is_parsed(value):
    """A given ``camera.heading_noise_variance`` (rad^2) reaches the experiment as a float."""
    document = _paper_document()
    document['camera']['heading_noise_variance'] = value
    parsed = parse_scenario(document).experiment.heading_noise_variance
    assert isinstance(parsed, float)
    assert parsed == value


def test_heading_noise_variance_absent_is_none():
    """The shipped scenario (key commented out) gives ``None``: position measurements only."""
    assert 'heading_noise_variance' not in _paper_document()['camera']
    experiment = load_scenario(config_file('paper_scenario.yaml')).experiment
    assert experiment.heading_noise_variance is None


@pytest.mark.parametrize('value', [-0.01, 'abc', float('nan'), True, None])
def test_heading_noise_variance_invalid_names_the_key(value):
    """A negative or non-numeric value is refused with a message naming the key."""
    document = _paper_document()
    document['camera']['heading_noise_variance'] = value
    with pytest.raises(ScenarioError, match=r'^camera\.heading_noise_variance: must be a '):
        parse_scenario(document)


def test_heading_noise_variance_negative_message():
    """The negative case says what is allowed and what was given."""
    document = _paper_document()
    document['camera']['heading_noise_variance'] = -1.5
    with pytest.raises(ScenarioError) as error:
        parse_scenario(document)
    assert str(error.value) == 'camera.heading_noise_variance: must be a number >= 0.0, got -1.5'


def test_set_overrides_a_key_as_the_file_would_give_it(short_scenario, tmp_path):
    """``--set KEY=VALUE`` is the same scenario as a file with that key written in."""
    document = yaml.safe_load(short_scenario.read_text(encoding='utf-8'))
    document['camera']['heading_noise_variance'] = 0.01
    written = tmp_path / 'with_heading.yaml'
    written.write_text(yaml.safe_dump(document), encoding='utf-8')
    assert load_scenario(short_scenario, ['camera.heading_noise_variance=0.01']).experiment \
        .heading_noise_variance == 0.01
    assert simulate_main([str(short_scenario), '--set', 'camera.heading_noise_variance=0.01',
                          '--json', str(tmp_path / 'set.json')]) == 0
    assert simulate_main([str(written), '--json', str(tmp_path / 'file.json')]) == 0
    assert ((tmp_path / 'set.json').read_text(encoding='utf-8')
            == (tmp_path / 'file.json').read_text(encoding='utf-8'))


@pytest.mark.parametrize('override, reason', [
    ('camera.heding_noise_variance=0.01', 'unknown key'),
    ('camera.noise_variance.x=1', 'not a section'),
    ('repeats', 'KEY=VALUE'),
    ('camera.noise_variance=[', 'not valid YAML')])
def test_a_bad_override_is_refused_with_the_reason(short_scenario, override, reason, capsys):
    assert simulate_main([str(short_scenario), '--set', override]) == 2
    assert reason in capsys.readouterr().err
