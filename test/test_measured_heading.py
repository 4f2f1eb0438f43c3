"""
A measured marker heading never makes tracking worse (the paper's discrete experiment).

Before the held-sample model, a measured (or even a perfect) start heading made SAE worse:
the estimator forgot the first turn, and a wrong heading belief partly cancelled that loss.
The filter now also takes the heading at speed, as the direction of the image velocity.
Against ground truth (the true image point), over seeds, on the paper scenario and three
scenarios the package ships for this (steep and rolled cameras, a far start).
"""

import dataclasses

import numpy as np
import pytest

from visual_tracking.core.limits import CommandLimits, UNLIMITED
from visual_tracking.core.supervisor import TrackingSupervisor
from visual_tracking.paths import config_file
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulator import simulate

SCENARIOS = ['paper_scenario.yaml', 'scenario_steep_camera.yaml',
             'scenario_rolled_camera.yaml', 'scenario_far_start.yaml']
SEEDS = range(5)
#: A two-colour marker's heading noise (rad^2), as in the issue's measurements.
HEADING_NOISE = 0.01


def mean_sae(experiment, heading_noise_variance=None):
    subject = dataclasses.replace(experiment, heading_noise_variance=heading_noise_variance)
    return float(np.mean([simulate(subject, np.random.default_rng(seed)).metrics['SAE']
                          for seed in SEEDS]))


@pytest.mark.parametrize('name', SCENARIOS)
def test_a_measured_heading_never_makes_tracking_worse(name):
    experiment = load_scenario(config_file(name)).experiment
    position_only = mean_sae(experiment)
    measured = mean_sae(experiment, HEADING_NOISE)
    perfect = mean_sae(experiment, 1e-12)
    assert measured <= position_only
    assert perfect <= measured


def test_a_measured_heading_helps_at_speed_on_the_paper_scenario():
    """
    The heading is the velocity's direction at every speed, not only below heading_speed.

    Used at low speed only, a heading did little once the robot moved: a perfect one
    left 77 % of the position-only error, a two-colour marker's 86 % (5 seeds).
    """
    experiment = load_scenario(config_file('paper_scenario.yaml')).experiment
    position_only = mean_sae(experiment)
    assert mean_sae(experiment, HEADING_NOISE) <= 0.85 * position_only
    assert mean_sae(experiment, 1e-12) <= 0.7 * position_only


@pytest.mark.parametrize('limits, at_rest', [(UNLIMITED, False), (CommandLimits(), True)])
def test_a_far_start_is_at_rest_only_with_a_planned_transition(limits, at_rest):
    """
    No transition is planned for an unlimited robot: it starts moving, as the paper's does.

    Started at rest without one, nothing would bring it up to speed. A limited robot starts
    at rest on its transition. The estimate's velocity after the first tick tells which.
    """
    experiment = load_scenario(config_file('scenario_far_start.yaml')).experiment
    supervisor = TrackingSupervisor(experiment.true_camera, experiment.controller, limits)
    supervisor.set_reference(experiment.reference, 0.0)
    start = experiment.true_camera.project(np.array(experiment.initial_pose[:2]))
    supervisor.add_measurement(0.0, tuple(start), 0.0)
    supervisor.tick(0.0)
    assert (supervisor.controller.transition is not None) == at_rest
    _, velocity = supervisor.controller.estimator.present(0)
    _, reference_velocity, _ = experiment.reference.evaluate(np.array([0.0]))
    if at_rest:
        assert np.linalg.norm(velocity) == 0.0
    else:
        assert np.linalg.norm(velocity) > 0.5 * np.linalg.norm(reference_velocity[0])
    run = simulate(dataclasses.replace(experiment, limits=limits), np.random.default_rng(0))
    error = np.hypot(*(run.true_image - run.reference).T)
    assert error[len(error) // 2:].mean() < 1.5
