"""
A measured marker heading never makes tracking worse (the paper's discrete experiment).

Before the held-sample model, a measured (or even a perfect) start heading made SAE worse:
the estimator forgot the first turn, and a wrong heading belief partly cancelled that loss.
The filter now also takes the heading at speed, as the direction of the image velocity.
Against ground truth (the true image point), over seeds, on the paper scenario and three
scenarios the package ships for this (steep and rolled cameras, a far start), and on the
soccer rig through the supervisor on simulated time, with an ArUco tag's accuracy.
"""

import dataclasses

import numpy as np
import pytest

from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.controller import ControllerConfig
from visual_tracking.core.limits import CommandLimits, UNLIMITED
from visual_tracking.core.supervisor import TrackingSupervisor
from visual_tracking.file_schema import load_trajectory
from visual_tracking.paths import config_file
from visual_tracking.sim.live import run_live
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulator import Experiment, simulate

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


#: The soccer rig's camera (config/soccer_rig_3.yaml) and r1's lap and start on it.
RIG_HOMOGRAPHY = np.reshape([249.5670992, 94.11764706, 320.0, 0.0, -105.8823529, 416.4705882,
                             0.0, 0.2941176471, 1.0], (3, 3))
RIG_START = (0.02, 0.12, 0.3)
#: An ArUco tag on the simulated rig, measured against its ground truth in a vt-demo run:
#: its centre is good to 0.3 px and 0.17 px (u, v), its heading to 0.021 rad.
TAG_POSITION_NOISE = 0.06
TAG_HEADING_NOISE = 0.021 ** 2


def rig_sae(heading_variance_scale):
    """Mean SAE (px, against the true robot) of r1's lap on the rig, through the supervisor."""
    camera = GroundPlaneCamera(RIG_HOMOGRAPHY)
    experiment = Experiment(load_trajectory(config_file('soccer_r1.yaml'), RIG_HOMOGRAPHY),
                            camera, RIG_START,
                            ControllerConfig(heading_variance_scale=heading_variance_scale),
                            noise_variance=TAG_POSITION_NOISE,
                            heading_noise_variance=TAG_HEADING_NOISE)
    return float(np.mean([run_live(experiment, np.random.default_rng(seed), frame_rate=20.0,
                                   latency=0.2, trigger='measurement').tracking_sae()
                          for seed in range(4)]))


def test_an_accurate_tag_s_heading_never_makes_tracking_worse_on_the_rig():
    """
    The filter weighs a tag's heading in its own units, not the camera's (issue 17, live).

    Its covariance grows from N = 3 px^2, where the tag's centre is good to 0.06 px^2: taken
    in the camera's units, the heading outweighed a velocity that 20 accurate frames a second
    on an exact drive already knew ten times better, and SAE rose by 16 % over a heading
    used at a start and at low speed only (in effect an enormous scale).
    """
    low_speed_only = rig_sae(1e6)
    assert rig_sae(ControllerConfig().heading_variance_scale) <= 1.02 * low_speed_only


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
