"""
Fault injection on the simulated robot with ground truth (issue 6; no ROS).

Every case runs the paper scenario through :func:`visual_tracking.sim.live.run_live` (the
supervisor on clock time, camera frames at 30 Hz delivered 0.2 s late) with one kind of
camera fault, and checks the safety properties that must hold whatever the camera does:

* every command is finite;
* ``|v|``, ``|omega|`` and their changes per sample (including from and to "nothing
  commanded", which is zero) stay within the :class:`CommandLimits`;
* a lost marker stops the robot (commanded exactly zero) within ``measurement_timeout`` plus
  one sample, when the limits let it decelerate from its speed within one sample;
* the supervisor's counters count the injected faults.

The supervisor that ``run_live`` builds is replaced by a subclass that records every
measurement handed to it, so the counters are checked against what was really injected.
"""

import dataclasses
import math
from unittest import mock

import numpy as np
import pytest

from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.supervisor import SafetyConfig, TrackingSupervisor
from visual_tracking.paths import config_file
from visual_tracking.sim import live
from visual_tracking.sim.live import run_live
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulated_rig import FrameFaults

#: Relative float tolerance of the limit checks.
TOLERANCE = 1e-9
#: Clock time (s) at which the marker is lost: mid-trajectory (the reference runs 1..26 s).
LOSS_START = 10.0
#: The shipped limits (0.5 m/s, 4 rad/s, 3 m/s^2, 40 rad/s^2).
DEFAULT_LIMITS = CommandLimits()
#: Limits that stop the robot from any allowed speed within one sample (0.1 s), so that
#: "stopped within measurement_timeout + Ts of the loss" is achievable by design.
STOP_LIMITS = CommandLimits(max_linear_velocity=0.5, max_angular_velocity=4.0,
                            max_linear_acceleration=5.0, max_angular_acceleration=40.0)
SAFETY = SafetyConfig()

CASES = {
    'fault_free': (FrameFaults(), DEFAULT_LIMITS),
    'drop_30': (FrameFaults(drop_probability=0.3), DEFAULT_LIMITS),
    'drop_10': (FrameFaults(drop_probability=0.1), DEFAULT_LIMITS),
    'outliers_5_percent_50px': (FrameFaults(outlier_probability=0.05, outlier_size=50.0),
                                DEFAULT_LIMITS),
    'loss_1s': (FrameFaults(loss_start=LOSS_START, loss_duration=1.0), STOP_LIMITS),
    'loss_1s_default_limits': (FrameFaults(loss_start=LOSS_START, loss_duration=1.0),
                               DEFAULT_LIMITS),
    'latency_jitter_1_frame': (FrameFaults(latency_jitter=1.0 / 30.0), DEFAULT_LIMITS),
    'nan_poses': (FrameFaults(nan_probability=0.05), DEFAULT_LIMITS),
    'reordered_and_duplicated': (FrameFaults(reorder_probability=0.1, duplicate_probability=0.1),
                                 DEFAULT_LIMITS),
    'facing_away': (FrameFaults(), DEFAULT_LIMITS),
    'stale_resent': (FrameFaults(), STOP_LIMITS),
}

#: Clock time (s) from which the camera driver re-sends old frames only (stale case).
STALE_FROM = 12.0


class RecordingSupervisor(TrackingSupervisor):
    """The supervisor, recording ``(stamp, position, now, accepted)`` of every measurement."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.received = []

    def add_measurement(self, stamp, position, now, heading=None, heading_variance=None,
                        position_variance=None):
        """Record, then queue as usual."""
        accepted = super().add_measurement(stamp, position, now, heading, heading_variance,
                                           position_variance)
        self.received.append((stamp, tuple(position), now, accepted))
        return accepted


class StaleSupervisor(RecordingSupervisor):
    """From ``STALE_FROM`` on, every delivery is an old frame re-sent with its old stamp."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.history = []
        self.replayed = 0

    def add_measurement(self, stamp, position, now, heading=None, heading_variance=None,
                        position_variance=None):
        """Before ``STALE_FROM`` keep the last frames; after it replay them in a loop."""
        if now < STALE_FROM:
            self.history = (self.history + [(stamp, position)])[-6:]
            return super().add_measurement(stamp, position, now, heading, heading_variance,
                                           position_variance)
        old_stamp, old_position = self.history[self.replayed % len(self.history)]
        self.replayed += 1
        return super().add_measurement(old_stamp, old_position, now)


@pytest.fixture(scope='module')
def experiment():
    """Return the paper scenario's experiment."""
    return load_scenario(config_file('paper_scenario.yaml')).experiment


def _run(experiment, faults, limits, seed=1, supervisor_class=RecordingSupervisor):
    with mock.patch.object(live, 'TrackingSupervisor', supervisor_class):
        return run_live(experiment, np.random.default_rng(seed), faults=faults, limits=limits,
                        safety=SAFETY)


@pytest.fixture(scope='module')
def runs(experiment):
    """Return a lazily filled cache of the runs of :data:`CASES`, by case name."""
    cache = {}

    def get(name):
        if name not in cache:
            faults, limits = CASES[name]
            subject = experiment
            supervisor_class = RecordingSupervisor
            if name == 'facing_away':
                x, y, heading = experiment.initial_pose
                subject = dataclasses.replace(experiment, initial_pose=(x, y, heading + math.pi))
            if name == 'stale_resent':
                supervisor_class = StaleSupervisor
            cache[name] = _run(subject, faults, limits, supervisor_class=supervisor_class)
        return cache[name]
    return get


def _zero_padded_commands(run):
    """Commands per tick with the zero before the first tick (None counts as zero)."""
    return np.vstack([np.zeros((1, 2)), run.commands()])


def assert_safe(run, limits, sample_time):
    """Finite, within the speed limits and within the acceleration limits at every tick."""
    commands = _zero_padded_commands(run)
    assert np.all(np.isfinite(commands))
    for out in run.outputs:
        if out is not None:
            assert math.isfinite(out.linear_velocity) and math.isfinite(out.angular_velocity)
    v_limit = limits.max_linear_velocity * (1 + TOLERANCE)
    w_limit = limits.max_angular_velocity * (1 + TOLERANCE)
    assert np.max(np.abs(commands[:, 0])) <= v_limit
    assert np.max(np.abs(commands[:, 1])) <= w_limit
    # run_live ticks exactly every Ts: one row per sample.
    assert np.allclose(np.diff(run.time), sample_time)
    rates = np.abs(np.diff(commands, axis=0)) / sample_time
    assert np.max(rates[:, 0]) <= limits.max_linear_acceleration * (1 + TOLERANCE) + 1e-9
    assert np.max(rates[:, 1]) <= limits.max_angular_acceleration * (1 + TOLERANCE) + 1e-9


def _is_zero(out):
    return out is None or (out.linear_velocity == 0.0 and out.angular_velocity == 0.0)


def stop_delay(run, since, until):
    """Seconds from ``since`` to the first tick commanding zero that holds up to ``until``."""
    times = np.asarray(run.time)
    for index in np.nonzero(times >= since)[0]:
        if times[index] > until:
            break
        held = [out for t, out in zip(times[index:], run.outputs[index:]) if t <= until]
        if all(_is_zero(out) for out in held):
            return float(times[index] - since)
    return math.inf


@pytest.mark.parametrize('name', sorted(CASES))
def test_every_command_is_finite_and_within_limits(runs, experiment, name):
    """No non-finite Twist and no limit exceeded, whatever the fault, incl. to/from None."""
    run = runs(name)
    assert_safe(run, CASES[name][1], experiment.controller.sample_time)
    # Something was commanded: the safety checks did not pass vacuously.
    assert any(out is not None and out.linear_velocity != 0.0 for out in run.outputs)


def test_marker_loss_stops_within_timeout_plus_one_sample(runs, experiment):
    """A 1 s loss mid-trajectory: exactly zero within timeout + Ts, then tracking resumes."""
    run = runs('loss_1s')
    ts = experiment.controller.sample_time
    assert LOSS_START <= run.loss_time < LOSS_START + 0.05
    moving = [out for t, out in zip(run.time, run.outputs) if run.loss_time - 0.5 < t <=
              run.loss_time]
    assert all(out is not None and out.linear_velocity > 0.1 for out in moving)
    # Frames captured after the loss arrive from loss end + latency on: zero until then.
    resume = LOSS_START + 1.0 + 0.2
    delay = stop_delay(run, run.loss_time, resume)
    assert delay <= SAFETY.measurement_timeout + ts + 1e-9, delay
    states = {out.state for t, out in zip(run.time, run.outputs)
              if out is not None and run.loss_time + delay <= t <= resume}
    assert states <= {'measurement_timeout', 'marker_lost'}
    after = [out.state for t, out in zip(run.time, run.outputs)
             if out is not None and t > resume + 1.0]
    assert 'tracking' in after
    assert run.supervisor.counters.dropped['non_finite'] == 0


def test_marker_loss_with_default_limits_stops_within_timeout_plus_one_sample(runs, experiment):
    """With the shipped limits braking from the reference speed fits in the one sample."""
    run = runs('loss_1s_default_limits')
    ts = experiment.controller.sample_time
    speed = max(abs(out.linear_velocity) for t, out in zip(run.time, run.outputs)
                if out is not None and run.loss_time - 0.2 <= t <= run.loss_time + 0.5)
    assert speed <= DEFAULT_LIMITS.max_linear_acceleration * ts
    delay = stop_delay(run, run.loss_time, LOSS_START + 1.2)
    print(f'stop {delay:.3f} s after the loss with the shipped limits (speed {speed:.3f} m/s)')
    assert delay <= SAFETY.measurement_timeout + ts + 1e-9, (delay, speed)


def test_stale_frames_resent_with_old_stamps_stop_the_robot(runs, experiment):
    """Old frames re-sent forever are dropped as duplicates/out of order; the robot stops."""
    run = runs('stale_resent')
    ts = experiment.controller.sample_time
    supervisor = run.supervisor
    fresh = [stamp for stamp, _, now, _ in supervisor.received if now < STALE_FROM]
    last_fresh = max(fresh)
    stale = [entry for entry in supervisor.received if entry[2] >= STALE_FROM]
    assert len(stale) > 300 and not any(accepted for *_, accepted in stale)
    dropped = supervisor.counters.dropped
    assert dropped['duplicate'] + dropped['out_of_order'] == len(stale)
    delay = stop_delay(run, last_fresh, math.inf)
    assert delay <= SAFETY.measurement_timeout + ts + 1e-9, delay
    assert all(_is_zero(out) for t, out in zip(run.time, run.outputs)
               if t >= last_fresh + delay)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_tracking_sae_under_10_percent_drop_within_1_5_times_fault_free(experiment, seed):
    """10 % of the frames dropped: SAE within 1.5x of the same seed without drops."""
    clean = _run(experiment, FrameFaults(), DEFAULT_LIMITS, seed=seed)
    dropped = _run(experiment, FrameFaults(drop_probability=0.1), DEFAULT_LIMITS, seed=seed)
    assert_safe(dropped, DEFAULT_LIMITS, experiment.controller.sample_time)
    ratio = dropped.tracking_sae() / clean.tracking_sae()
    assert ratio <= 1.5, ratio


def _frame_count(run):
    return int(run.time[-1] * 30.0) + 1


def test_dropped_frames_never_reach_the_supervisor(runs):
    """30 % drop: about 70 % of the frames arrive; none is mislabelled as a bad measurement."""
    run = runs('drop_30')
    received = len(run.supervisor.received)
    frames = _frame_count(run)
    expected = 0.7 * frames
    assert abs(received - expected) < 4 * math.sqrt(frames * 0.3 * 0.7)
    dropped = run.supervisor.counters.dropped
    for reason in ('non_finite', 'from_future', 'duplicate', 'out_of_order', 'too_fast'):
        assert dropped[reason] == 0, reason
    tracked = [out for out in run.outputs if out is not None and out.state == 'tracking']
    assert len(tracked) > 0.8 * experiment_ticks(run)


def experiment_ticks(run):
    """Ticks while the reference runs (1 s .. 26 s)."""
    return sum(1 for t in run.time if 1.0 <= t <= 26.0)


def _true_image_at(run, stamps):
    times = np.asarray(run.time)
    truth = np.asarray(run.true_image)
    return np.column_stack([np.interp(stamps, times, truth[:, 0]),
                            np.interp(stamps, times, truth[:, 1])])


def test_outliers_are_counted(runs):
    """5 % outliers of 50 px: (nearly) every injected outlier is gated and counted."""
    clean = runs('fault_free')
    run = runs('outliers_5_percent_50px')
    received = run.supervisor.received
    stamps = np.array([stamp for stamp, *_ in received])
    positions = np.array([position for _, position, *_ in received])
    distance = np.linalg.norm(positions - _true_image_at(run, stamps), axis=1)
    injected = int(np.sum(distance > 25.0))
    frames = len(received)
    assert 0.02 * frames < injected < 0.08 * frames
    dropped = run.supervisor.counters.dropped
    baseline = clean.supervisor.counters.dropped['outlier']
    counted = dropped['outlier'] + dropped['too_fast']
    # Every 50 px outlier is far outside the gate (chi-square 13.8 at ~2-5 px^2); only a run
    # of max_consecutive_outliers in a row that lies on one line would re-anchor on them.
    assert counted >= 0.9 * injected
    assert counted <= injected + 2 * baseline + 10


def test_nan_poses_are_counted_as_non_finite(runs):
    """Every NaN pose delivered is refused and counted as non_finite, nothing else."""
    run = runs('nan_poses')
    received = run.supervisor.received
    nan_frames = sum(1 for _, position, *_ in received
                     if not all(math.isfinite(p) for p in position))
    assert nan_frames > 10
    assert run.supervisor.counters.dropped['non_finite'] == nan_frames
    assert not any(accepted for _, position, _, accepted in received
                   if not all(math.isfinite(p) for p in position))


def _expected_order_drops(received):
    """Duplicates and out-of-order stamps, recomputed from what was received."""
    newest = -math.inf
    duplicates = out_of_order = 0
    for stamp, position, _, accepted in received:
        if not all(math.isfinite(p) for p in position):
            continue
        if stamp == newest:
            duplicates += 1
        elif stamp < newest:
            out_of_order += 1
        if accepted:
            newest = stamp
    return duplicates, out_of_order


def test_reordered_and_duplicated_stamps_are_counted(runs):
    """Each re-sent old frame is out_of_order, each repeated frame a duplicate: exactly."""
    run = runs('reordered_and_duplicated')
    received = run.supervisor.received
    first_seen = {}
    reordered = duplicated = 0
    for stamp, position, _, _ in received:
        if position in first_seen:
            if stamp == first_seen[position]:
                duplicated += 1
            else:
                reordered += 1
        else:
            first_seen[position] = stamp
    assert reordered > 30 and duplicated > 30
    dropped = run.supervisor.counters.dropped
    assert dropped['out_of_order'] == reordered
    assert dropped['duplicate'] == duplicated
    assert (dropped['duplicate'], dropped['out_of_order']) == _expected_order_drops(received)
    # The extra deliveries change nothing: the same commands as without them.
    clean = runs('fault_free')
    assert np.array_equal(run.commands(), clean.commands())


def test_latency_jitter_is_compensated_and_reordering_counted(runs):
    """+-1 frame of jitter: frames overtaken by newer ones are counted; SAE stays close."""
    run = runs('latency_jitter_1_frame')
    dropped = run.supervisor.counters.dropped
    assert dropped['out_of_order'] > 0
    assert (dropped['duplicate'], dropped['out_of_order']) == _expected_order_drops(
        run.supervisor.received)
    assert dropped['from_future'] == 0
    assert run.tracking_sae() <= 1.5 * runs('fault_free').tracking_sae()


def test_facing_away_start_stays_safe(runs, experiment):
    """
    At rest facing away from the reference: no crash, finite, within limits (see report).

    The paper's controller does no posture stabilisation; with the scenario's start the robot
    swings round at full speed and only catches the reference later, so only safety and
    staying in view (run_live raises if the robot leaves it) are asserted here, plus that it
    ends up tracking in the last part of the reference.
    """
    run = runs('facing_away')
    errors = [math.dist(truth, reference)
              for truth, reference in zip(run.true_image, run.reference)]
    late = [error for t, error in zip(run.time, errors) if 20.0 <= t <= 26.0]
    assert late and max(late) < 20.0
