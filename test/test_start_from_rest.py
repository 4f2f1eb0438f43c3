"""
Starts from rest, where the reference gives no heading (no DDS).

The soccer rig's start, as its controller_nodes run it, on the ROS-free rig: each robot of
config/soccer_rig_3.yaml rests at its initial pose until its reference (the shipped lap, as
trajectory_node sends it: knots every 0.05 s) starts; its supervisor takes the rig's
controller settings and aligns its grid to the tick that starts the reference, as
controller_node does; frames come at the rig's 20 fps, 0.2-0.3 s after their capture, as
vt-demo's eight processes on two cores deliver them. A tick up to half a sample before the
reference's start begins tracking there, where the aligned grid reads the reference before
its start, at rest.

The judge is the rig's true pose against the reference. A goal plan from rest, whose
velocity at its start is zero, is started facing the heading it was planned from.
"""

import math

import numpy as np
import pytest

from visual_tracking.core.bezier import ShiftedReference
from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.controller import ControllerConfig, VisualServoController
from visual_tracking.core.goal_planner import FloorState, GoalPlanner, PoseTarget
from visual_tracking.core.hermite import HermiteReference, knot_times
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.supervisor import supervisor_settings, TrackingSupervisor
from visual_tracking.file_schema import load_trajectory
from visual_tracking.parameter_files import PARAMETERS_KEY
from visual_tracking.paths import config_file
from visual_tracking.sim.simulated_rig import (CameraSettings, FrameFaults, RobotSetup,
                                               SimulatedRig, UNLIMITED_DRIVE)
import yaml

RIG = {section: content[PARAMETERS_KEY] for section, content in yaml.safe_load(
    config_file('soccer_rig_3.yaml').read_text(encoding='utf-8')).items()}
SIMULATOR = RIG['sim_robot_node']
ROBOTS = SIMULATOR['robots']
CAMERA = GroundPlaneCamera(np.reshape(RIG['/**']['homography'], (3, 3)))
TS = 0.1
#: The colour detector's noise on the rendered discs (px^2): marker_pose against
#: ground_truth_image in vt-demo's recording of the team in processes (0.0045-0.006 per axis).
MARKER_NOISE = 0.005
#: Frames arrive up to twice this (s) later than the rig's latency: in vt-demo's recording
#: of the team in processes, marker_pose was 0.22-0.25 s old (median) on arrival, from 0.2 s.
LATENCY_JITTER = 0.05
#: Clock time (s) of the tick before the references start.
TICK = 2.0
#: Reference time (s) tracked: the outlier, re-anchoring and rejoin came 0.5-1.0 s in.
TRACKED = 4.0
#: Largest true error (px) of a start from rest that keeps the estimate with the robot.
START_TRANSIENT = 15.0
#: The short lap's criterion in test_team_processes: mean error in the second half (px).
SECOND_HALF_MEAN = 3.0


def received(reference):
    """Return ``reference`` as controller_node receives it from trajectory_node."""
    knots = knot_times(reference.duration, 0.05)
    return HermiteReference(knots, *reference.evaluate(knots))


def start_team(start_time, seed):
    """
    Run the team from rest until ``TRACKED`` s into references starting at ``start_time``.

    Returns per robot its supervisor, and the true error (px) at each tick from the start.
    """
    supervisors, references = [], []
    for robot in ROBOTS:
        values = RIG[f'/{robot}/controller_node']
        supervisor = TrackingSupervisor(CAMERA, *supervisor_settings(values), aligned=True)
        trajectory = RIG[f'/{robot}/trajectory_node']['trajectory_file']
        references.append(received(load_trajectory(config_file(trajectory),
                                                   CAMERA.homography)))
        supervisor.set_reference(references[-1], start_time)
        supervisors.append(supervisor)
    rig = SimulatedRig(
        CAMERA, [RobotSetup(robot, tuple(SIMULATOR[f'{robot}.initial_pose']))
                 for robot in ROBOTS], measure=True,
        camera_settings=CameraSettings(SIMULATOR['camera_rate'],
                                       SIMULATOR['camera_latency'] + LATENCY_JITTER,
                                       MARKER_NOISE),
        faults=FrameFaults(latency_jitter=LATENCY_JITTER), limits=UNLIMITED_DRIVE,
        rng=np.random.default_rng(seed))
    errors = [[] for _ in ROBOTS]
    for tick in np.arange(0.0, start_time + TRACKED + 1e-9, TS):
        for frame in rig.advance(max(tick - rig.time, 0.0)).frames:
            for supervisor, measurement in zip(supervisors, frame.measurements):
                supervisor.add_measurement(frame.stamp, measurement.position, tick)
        for index, (supervisor, reference) in enumerate(zip(supervisors, references)):
            output = supervisor.tick(tick)
            rig.command(index, *((0.0, 0.0) if output is None
                                 else (output.linear_velocity, output.angular_velocity)))
            if tick >= start_time:
                position, _, _ = reference.evaluate(np.array(tick - start_time))
                truth = CAMERA.project_point(*rig.robots[index].pose[:2])
                errors[index].append(math.dist(truth, position))
    return supervisors, errors


@pytest.mark.parametrize('seed', range(2))
@pytest.mark.parametrize('after_tick', [0.01, 0.03, 0.05, 0.07])
def test_every_robot_starts_from_rest_along_its_reference(after_tick, seed):
    # 0.01-0.05 s after a tick: tracking begins on that tick, before the reference starts
    # (r2 and r3 of the processes demo, when they rejoined). 0.07: on the tick after it.
    supervisors, errors = start_team(TICK + after_tick, seed)
    for robot, supervisor, error in zip(ROBOTS, supervisors, errors):
        error = np.array(error)
        second_half = error[len(error) // 2:]
        print(f'{robot}, start {after_tick:.2f} s after a tick: max {error.max():.2f} px, '
              f'second half mean {second_half.mean():.2f} px, '
              f'events {dict(supervisor.counters.events)}, '
              f'outliers {supervisor.counters.dropped["outlier"]}')
        # The estimate stays with the robot: nothing is judged an outlier, nothing re-anchors
        # and nothing rejoins. Turned the wrong way, r2 and r3 were 80-130 px off; starting
        # 4-8 px off and 0.3 rad askew, a robot strays at most 12 px before it closes in.
        assert supervisor.counters.dropped['outlier'] == 0
        assert not supervisor.counters.events
        assert error.max() < START_TRANSIENT
        assert second_half.mean() < SECOND_HALF_MEAN


@pytest.mark.parametrize('heading', [1.0, 2.5, -2.0])
@pytest.mark.parametrize('offset, sample', [(0.0, 0), (0.09, -1)])
def test_a_plan_from_rest_starts_facing_the_heading_it_was_planned_from(heading, offset,
                                                                        sample):
    # A colour disc measures no heading, so the controller starts from the reference's: at
    # its start (offset 0) or 0.01 s before it, as the aligned grid reads it (offset 0.09).
    start, goal = (0.0, 0.6), PoseTarget((0.3, 1.0))
    planned = GoalPlanner(CAMERA, (640, 480), CommandLimits()).plan(
        FloorState(start, heading=heading), [goal])
    controller = VisualServoController(
        CAMERA, ShiftedReference(received(planned.reference), offset), ControllerConfig(),
        CommandLimits())
    controller.start(CAMERA.project(np.array(start)), sample)
    assert math.remainder(controller.heading - heading, 2.0 * math.pi) == pytest.approx(
        0.0, abs=0.02)
