"""Scenario keys come from the core's settings: one name, one default, one range."""

import math

import pytest
from visual_tracking.core.controller import ControllerConfig
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.rejoin import RejoinConfig
from visual_tracking.file_schema import ScenarioError
from visual_tracking.paths import config_file
from visual_tracking.sim.scenario import load_scenario, parse_scenario
import yaml


def paper_document():
    return yaml.safe_load(config_file('paper_scenario.yaml').read_text())


def test_the_shipped_scenario_gives_the_papers_tuning():
    experiment = parse_scenario(paper_document()).experiment
    assert experiment.controller == ControllerConfig(sample_time=0.1)
    assert experiment.rejoin == RejoinConfig()
    assert all(math.isinf(value) for value in vars(experiment.limits).values())


def test_every_setting_is_a_key_under_its_own_name():
    document = paper_document()
    document['controller'].update(horizon=7, state_weight=[2.0, 0.2], forward_only=False)
    document['rejoin'] = {'distance': 12.5, 'policy': 'pause'}
    document['robot']['max_linear_velocity'] = 0.7
    experiment = parse_scenario(document).experiment
    assert experiment.controller.horizon == 7
    assert experiment.controller.state_weight == (2.0, 0.2)
    assert experiment.controller.forward_only is False
    assert (experiment.rejoin.distance, experiment.rejoin.policy) == (12.5, 'pause')
    assert experiment.limits.max_linear_velocity == 0.7
    assert math.isinf(experiment.limits.max_angular_velocity)


@pytest.mark.parametrize('section, key, value, reason', [
    ('controller', 'horizon', 0, 'controller.horizon: must be >= 1'),
    ('controller', 'horizon', 2.5, 'controller.horizon: must be an integer'),
    ('controller', 'state_weight', [1.0], 'controller.state_weight: must be a list of 2'),
    ('controller', 'reference_model', [0.5, math.nan], 'controller.reference_model: must be '
     'finite'),
    ('rejoin', 'policy', 'wait', 'rejoin.policy: must be one of transition, pause'),
    ('robot', 'max_linear_velocity', -1.0, 'robot.max_linear_velocity: must be >= 1e-06'),
])
def test_a_bad_value_is_refused_naming_its_key(section, key, value, reason):
    document = paper_document()
    document.setdefault(section, {})[key] = value
    with pytest.raises(ScenarioError, match=reason.replace('(', r'\(')):
        parse_scenario(document)


@pytest.mark.parametrize('section, old, new', [
    ('controller', 'Q', 'controller.state_weight'), ('kalman', 'N',
                                                     'controller.measurement_variance')])
def test_an_old_name_says_the_new_one(section, old, new):
    document = paper_document()
    document.setdefault(section, {})[old] = 1.0
    with pytest.raises(ScenarioError, match=f'renamed to {new}'):
        parse_scenario(document)


def test_the_robot_limits_are_the_command_limits_fields():
    document = paper_document()
    document['robot'].update(dict.fromkeys(vars(CommandLimits()), 1.0))
    assert parse_scenario(document).experiment.limits == CommandLimits(1.0, 1.0, 1.0, 1.0)


@pytest.mark.ros
@pytest.mark.parametrize('section, key, value', [
    ('controller', 'horizon', 0),
    ('controller', 'state_weight', [1.0]),
    ('controller', 'reference_model', [0.5, math.nan]),
    ('rejoin', 'policy', 'wait'),
    ('robot', 'max_linear_velocity', -1.0),
])
def test_a_parameter_is_refused_with_the_scenario_keys_words(section, key, value):
    """One rule, one message: controller_node says what the scenario file says, by name."""
    from visual_tracking.nodes.controller_node import CONTROLLER_PARAMETERS, REJOIN_PREFIX
    name = REJOIN_PREFIX + key if section == 'rejoin' else key
    spec = next(spec for spec in CONTROLLER_PARAMETERS if spec.name == name)
    document = paper_document()
    document.setdefault(section, {})[key] = value
    with pytest.raises(ScenarioError) as refused:
        parse_scenario(document)
    in_scenario = str(refused.value).split(f'{section}.{key}: ', 1)[1]
    assert spec.reason_to_refuse(value) == f'{name} {in_scenario}'


@pytest.mark.parametrize('text, value', [('1e-12', 1e-12), ('2E-3', 0.002), ('.5e-1', 0.05),
                                         ('+1e+0', 1.0), ('0.01', 0.01)])
def test_a_number_in_exponent_form_is_a_number_in_a_file_and_in_an_override(tmp_path, text,
                                                                            value):
    # PyYAML alone reads 1e-12 as the string '1e-12' (YAML 1.1), which was refused as not a
    # number; a ROS params file and YAML 1.2 read it as the number.
    document = paper_document()
    document.setdefault('camera', {})['heading_noise_variance'] = 'PLACEHOLDER'
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(document).replace('PLACEHOLDER', text))
    from_file = load_scenario(path).experiment.heading_noise_variance
    overridden = load_scenario(config_file('paper_scenario.yaml'),
                               [f'camera.heading_noise_variance={text}'])
    assert from_file == overridden.experiment.heading_noise_variance == pytest.approx(value)
