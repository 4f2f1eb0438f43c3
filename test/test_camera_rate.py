"""
Control at the camera rate on the simulated clock (sim/live.py's run_live; no ROS).

``trigger='measurement'`` steps the supervisor as controller_node's ``control_trigger:
measurement`` does: on each frame as it is delivered, and on a watchdog after 1.5 Ts without
a step. The tuning for Ts = 1/30 s is config/sim_rig_30fps.yaml's, read from the file (the
cases of vt-bench-camera-rate): against the paper's timer loop (Ts = 0.1 s, sim_rig.yaml's
tuning) on the same camera (30 fps, 50 ms late), it must start no worse and track to 1 px
over the second half, true image point against the reference.
"""

import dataclasses

import numpy as np
import pytest

from visual_tracking.bench import camera_rate as bench
from visual_tracking.core.control_trigger import CONTROL_TRIGGERS, WATCHDOG_SAMPLES
from visual_tracking.core.controller import ControllerConfig
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.settings import with_settings
from visual_tracking.core.supervisor import SafetyConfig, State
from visual_tracking.paths import config_file
from visual_tracking.sim import live
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulated_rig import FrameFaults
import yaml

TIMER, CAMERA_RATE, _ = bench.CASES
#: Clock time (s) of a 1 s marker loss: after the start transient (the reference starts at 1 s).
LOSS_START = 8.0
#: Two clock instants this close (s) are one.
TOLERANCE = 1e-9


@pytest.fixture(scope='module')
def camera_rate_run():
    """Return the fault-free run of the 30 fps rig in measurement mode (seed 0)."""
    return bench.run_case(CAMERA_RATE, 0)


@pytest.fixture(scope='module')
def timer_run():
    """Return the fault-free run of the paper's timer loop on the same camera (seed 0)."""
    return bench.run_case(TIMER, 0)


@pytest.fixture(scope='module')
def camera():
    """Return the camera rate rig's frame rate (Hz) and latency (s)."""
    section = bench.rig_parameters(bench.CAMERA_RATE_RIG, 'sim_robot_node')
    return section['camera_rate'], section['camera_latency']


def test_the_rigs_give_the_cases_their_triggers():
    assert bench.controller_parameters(CAMERA_RATE)['control_trigger'] == 'measurement'
    assert bench.controller_parameters(TIMER)['control_trigger'] == 'timer'


def test_each_frame_is_stepped_on_as_it_arrives(camera_rate_run, camera):
    frame_rate, latency = camera
    run = camera_rate_run
    arrivals = np.array(run.arrivals)
    # Frames captured at k / rate, delivered latency later. Once they come, a step at each
    # and no other: the watchdog (which stepped before the first) is never due.
    assert arrivals[0] == pytest.approx(latency)
    np.testing.assert_allclose(np.diff(arrivals), 1.0 / frame_rate, atol=TOLERANCE)
    times = np.array(run.time)
    np.testing.assert_array_equal(times[times >= arrivals[0]], arrivals)
    # Each frame is the next sample of the aligned grid: the command is decided for the
    # instant it applies.
    samples = np.array([out.sample for out in run.outputs if out is not None and out.step])
    assert len(samples) > 0.9 * frame_rate * run.supervisor.reference.duration
    assert np.all(np.diff(samples) == 1)


def test_in_timer_mode_the_ticks_keep_the_sample_time(timer_run):
    sample_time = bench.controller_parameters(TIMER)['sample_time']
    np.testing.assert_allclose(np.diff(timer_run.time), sample_time, atol=TOLERANCE)


def test_the_watchdog_steps_through_a_blackout_and_stops_the_robot(camera):
    frame_rate, latency = camera
    run = bench.run_case(CAMERA_RATE, 0, FrameFaults(loss_start=LOSS_START, loss_duration=1.0))
    sample_time = bench.controller_parameters(CAMERA_RATE)['sample_time']
    times, arrivals = np.array(run.time), np.array(run.arrivals)
    during = LOSS_START + 0.5
    last, back = arrivals[arrivals < during][-1], arrivals[arrivals > during][0]
    assert back - last > 1.0
    blind = (times > last) & (times < back)
    watchdog = times[blind]
    # Checked every Ts / 2, the watchdog steps 1.5-2 Ts after the last frame, then every 1.5 Ts.
    assert 1.5 * sample_time - TOLERANCE <= watchdog[0] - last <= 2.0 * sample_time + TOLERANCE
    np.testing.assert_allclose(np.diff(watchdog), WATCHDOG_SAMPLES * sample_time,
                               atol=TOLERANCE)
    outputs = [out for out, inside in zip(run.outputs, blind) if inside]
    assert outputs[0].state is State.COASTING
    assert outputs[-1].state in (State.MARKER_LOST, State.MEASUREMENT_TIMEOUT)
    assert (outputs[-1].linear_velocity, outputs[-1].angular_velocity) == (0.0, 0.0)
    # With the frames back, the steps follow them again.
    assert set(arrivals[arrivals > back + 0.5]) <= set(times)


def test_the_30fps_tuning_starts_no_worse_than_the_timer_and_tracks_to_1px(
        camera_rate_run, timer_run, camera):
    frame_rate, _ = camera
    timer = bench.simulated_figures(timer_run)
    ours = bench.simulated_figures(camera_rate_run)
    print(f'timer Ts=0.1 s: {timer}\nmeasurement Ts=1/30 s: {ours}')
    assert ours.second_half_mean <= 1.0
    assert ours.start_sae <= timer.start_sae
    assert ours.settled_max <= timer.settled_max
    # The largest error is the start offset, grown while the robot gets under way. The timer
    # loop steps at the reference's start; stepping on frames waits for the next one (up to
    # a frame period, while the reference runs on) and then speeds up within the same
    # acceleration limits, applied per frame instead of per 0.1 s.
    _, velocity, _ = camera_rate_run.supervisor.reference.evaluate(np.array(0.0))
    assert ours.start_max <= timer.start_max + float(np.hypot(*velocity)) / frame_rate


@pytest.mark.ros
def test_the_trigger_rules_are_controller_nodes():
    """The node and the simulated loop use the one definition in core/control_trigger.py."""
    from visual_tracking.nodes import controller_node
    assert live.CONTROL_TRIGGERS is controller_node.CONTROL_TRIGGERS is CONTROL_TRIGGERS
    assert live.WATCHDOG_SAMPLES == controller_node.WATCHDOG_SAMPLES == WATCHDOG_SAMPLES


def test_a_latency_longer_than_the_coast_window_still_starts_tracking():
    """
    At 30 fps, 0.2 s late and coast_samples 5 (0.17 s), the frames in flight at the start.

    They are older than the start and dropped; before the fix the supervisor counted them as
    blind samples, lost the marker before the first usable frame arrived, and restarted
    forever (625 frames dropped, 6.3 px). Against ground truth: the robot tracks.
    """
    values = dict(bench.controller_parameters(CAMERA_RATE), coast_samples=5)
    experiment = dataclasses.replace(
        load_scenario(config_file('paper_scenario.yaml')).experiment,
        controller=with_settings(ControllerConfig(), values))
    run = live.run_live(experiment, np.random.default_rng(0), frame_rate=30.0, latency=0.2,
                        start_time=1.0, limits=with_settings(CommandLimits(), values),
                        safety=with_settings(SafetyConfig(), values), trigger='measurement')
    errors = np.linalg.norm(np.array(run.true_image) - np.array(run.reference), axis=1)
    assert errors[len(errors) // 2:].mean() < 1.0
    assert run.supervisor.counters.dropped['too_old'] <= 6  # the 0.2 s in flight at the start
    assert State.MARKER_LOST not in {output.state for output in run.outputs if output}


def test_a_case_reads_the_shared_homography_as_the_node_does():
    shared = yaml.safe_load(config_file(bench.CAMERA_RATE_RIG).read_text())['/**']
    assert bench.controller_parameters(CAMERA_RATE)['homography'] == \
        shared['ros__parameters']['homography']


def test_a_value_the_node_would_refuse_stops_the_case(monkeypatch):
    values = dict(bench.controller_parameters(CAMERA_RATE), horizon=0)
    monkeypatch.setattr(bench, 'controller_parameters', lambda case: values)
    with pytest.raises(ValueError, match='horizon must be >= 1'):
        bench.run_case(CAMERA_RATE, 0)
