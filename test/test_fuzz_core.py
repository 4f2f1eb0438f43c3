"""
Property-based fuzzing of the ROS-free input handlers (issue 6).

Each handler gets at least 1000 generated inputs; none may raise anything but its documented
error, and the supervisor may never output an unsafe command. The handlers of ROS messages
(``reference_from_message`` too) are fuzzed in test_fuzz_nodes.py.
"""

import array
import copy
import math

from hypothesis import event, given, HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
import numpy as np
import pytest
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.supervisor import SafetyConfig, TrackingSupervisor
from visual_tracking.file_schema import ScenarioError
from visual_tracking.paths import config_file
from visual_tracking.sim.scenario import load_scenario, parse_scenario
from visual_tracking.vision.image_conversion import (BYTES_PER_PIXEL, image_fields_to_bgr,
                                                     ImageFormatError)
from visual_tracking.vision.pipeline import MarkerPipeline, PipelineConfig
from visual_tracking.vision.result import Detection
import yaml

FUZZ = settings(max_examples=1000, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
EXPERIMENT = load_scenario(config_file('paper_scenario.yaml')).experiment
LIMITS = CommandLimits()
SAMPLE_TIME = EXPERIMENT.controller.sample_time
TOLERANCE = 1e-9

any_float = st.floats(allow_nan=True, allow_infinity=True)
#: Image coordinates: any float, with the non-finite ones drawn often.
position_float = st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, -math.inf]))
#: Clock times as a ROS clock can give them (int64 ns), forwards, backwards and repeated.
clock_float = st.floats(min_value=-1e10, max_value=1e10, allow_nan=False,
                        allow_infinity=False)


# TrackingSupervisor --------------------------------------------------------------------------

def _reference_point(time):
    position, _, _ = EXPERIMENT.reference.evaluate(np.array(min(max(time, 0.0), 25.0)))
    return position.tolist()


measurement_op = st.tuples(
    st.just('measure'),
    st.one_of(any_float, st.floats(-0.5, 0.1)),       # stamp offset from now, or absolute
    st.booleans(),                                    # offset (True) or absolute stamp
    st.one_of(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),  # near the reference
              st.tuples(position_float, position_float)))
tick_op = st.tuples(st.just('tick'), st.one_of(
    st.just(SAMPLE_TIME), st.floats(0.0, 0.3), st.floats(-1.0, 0.0), clock_float))
operations = st.lists(st.one_of(measurement_op, measurement_op, tick_op), min_size=1,
                      max_size=60)


def _check_command(output, previous):
    if output is None:
        command = (0.0, 0.0)
    else:
        command = (output.linear_velocity, output.angular_velocity)
    assert all(math.isfinite(value) for value in command), output
    assert abs(command[0]) <= LIMITS.max_linear_velocity * (1 + TOLERANCE)
    assert abs(command[1]) <= LIMITS.max_angular_velocity * (1 + TOLERANCE)
    # Each tick moves the command by at most one sample's worth of acceleration, whatever
    # the clock does (a repeated sample repeats the command).
    step_v = LIMITS.max_linear_acceleration * SAMPLE_TIME
    step_w = LIMITS.max_angular_acceleration * SAMPLE_TIME
    assert abs(command[0] - previous[0]) <= step_v * (1 + TOLERANCE) + 1e-12
    assert abs(command[1] - previous[1]) <= step_w * (1 + TOLERANCE) + 1e-12
    return command


@FUZZ
@given(ops=operations, start=st.floats(-1.0, 1.0), ramp=st.integers(0, 20))
def test_supervisor_never_outputs_an_unsafe_command(ops, start, ramp):
    """Arbitrary measurements (nan, inf, huge, stale, future) and clock jumps: always safe."""
    supervisor = TrackingSupervisor(EXPERIMENT.controller_camera, EXPERIMENT.controller,
                                    LIMITS, SafetyConfig())
    supervisor.set_reference(EXPERIMENT.reference, start)
    now, previous, moved = 0.0, (0.0, 0.0), False
    # A stretch of good, timely measurements first, so that the fuzzed part starts while
    # the robot is really being driven.
    for index in range(ramp):
        now = start + index * SAMPLE_TIME
        u, v = _reference_point(now - start)
        supervisor.add_measurement(now - 0.2, (u, v), now)
        previous = _check_command(supervisor.tick(now), previous)
        moved = moved or previous != (0.0, 0.0)
    for op in ops:
        if op[0] == 'measure':
            _, stamp, relative, (du, dv) = op
            stamp = now + stamp if relative else stamp
            u, v = _reference_point(now - start)
            position = (u + du, v + dv) if abs(du) <= 3.0 and abs(dv) <= 3.0 else (du, dv)
            accepted = supervisor.add_measurement(stamp, position, now)
            assert isinstance(accepted, bool)
            if not (math.isfinite(stamp) and all(math.isfinite(p) for p in position)):
                assert not accepted
        else:
            step = op[1]
            now = now + step if abs(step) <= 1.0 else step
            previous = _check_command(supervisor.tick(now), previous)
            moved = moved or previous != (0.0, 0.0)
    event(f'final state: {supervisor.state}')
    event('moved' if moved else 'never moved')


@FUZZ
@given(stamps=st.lists(st.tuples(any_float, any_float, any_float), min_size=1, max_size=30))
def test_non_finite_measurements_are_refused_and_counted(stamps):
    """A NaN or infinite stamp or coordinate is never queued; it is counted as non_finite."""
    supervisor = TrackingSupervisor(EXPERIMENT.controller_camera, EXPERIMENT.controller)
    supervisor.set_reference(EXPERIMENT.reference, 0.0)
    expected = 0
    for stamp, u, v in stamps:
        finite = math.isfinite(stamp) and math.isfinite(u) and math.isfinite(v)
        accepted = supervisor.add_measurement(stamp, (u, v), 1.0)
        if not finite:
            expected += 1
            assert not accepted
    assert supervisor.counters.dropped['non_finite'] == expected
    output = supervisor.tick(1.0)
    assert output is None or (math.isfinite(output.linear_velocity) and
                              math.isfinite(output.angular_velocity))


@pytest.mark.parametrize('now', [math.nan, math.inf, -math.inf, 1.7e308])
def test_supervisor_tick_with_a_non_finite_clock_stops_instead_of_raising(now):
    """A broken clock value must stop the robot (or command nothing), not raise."""
    supervisor = TrackingSupervisor(EXPERIMENT.controller_camera, EXPERIMENT.controller)
    supervisor.set_reference(EXPERIMENT.reference, -1.7e308 if now == 1.7e308 else 0.0)
    output = supervisor.tick(now)
    assert output is None or (output.linear_velocity, output.angular_velocity) == (0.0, 0.0)


def test_huge_finite_measurement_is_refused_not_raised():
    """A 1e200 px measurement while coasting is refused and counted, and tick() goes on."""
    supervisor = TrackingSupervisor(EXPERIMENT.controller_camera, EXPERIMENT.controller,
                                    safety=SafetyConfig(coast_samples=10, gate_warmup=0))
    supervisor.set_reference(EXPERIMENT.reference, 0.0)
    assert supervisor.add_measurement(0.5, _reference_point(0.5), 1.0)
    supervisor.tick(1.0)
    for stamp, now in ((1.05, 1.1), (1.15, 1.2)):
        u, v = _reference_point(stamp)
        supervisor.add_measurement(stamp, (u + 100.0, v), now)  # gated: outlier
        supervisor.tick(now)
    for now in (1.3, 1.4, 1.5):
        assert supervisor.tick(now).state == 'coasting'
    assert not supervisor.add_measurement(1.55, (1e200, _reference_point(1.55)[1]), 1.55)
    assert supervisor.counters.dropped['out_of_range'] == 1
    output = supervisor.tick(1.6)
    assert output is None or math.isfinite(output.linear_velocity)


def test_restarted_reference_runs_the_controller_again():
    """Restart at once (start_delay 0) after 10 s of tracking: the controller steps again."""
    supervisor = TrackingSupervisor(EXPERIMENT.controller_camera, EXPERIMENT.controller)
    supervisor.set_reference(EXPERIMENT.reference, 0.0)
    for index in range(101):
        now = index * SAMPLE_TIME
        supervisor.add_measurement(now - 0.2, _reference_point(now - 0.2), now)
        supervisor.tick(now)
    supervisor.set_reference(EXPERIMENT.reference, 10.0)
    outputs = []
    for index in range(1, 21):
        now = 10.0 + index * SAMPLE_TIME
        supervisor.add_measurement(now - 0.2, _reference_point(now - 10.2), now)
        outputs.append(supervisor.tick(now))
    assert sum(out is not None and out.step is not None for out in outputs) >= 15


# image_fields_to_bgr ------------------------------------------------------------------------

encodings = st.one_of(st.sampled_from(sorted(BYTES_PER_PIXEL)), st.text(max_size=12),
                      st.sampled_from(['BGR8', 'bgr16', '16UC1', '32FC1', 'bayer_rggb8', '']))


@st.composite
def image_fields(draw):
    """Consistent small images, then possibly each field broken."""
    encoding = draw(encodings)
    height = draw(st.integers(1, 6))
    width = draw(st.integers(1, 6)) * 2
    row = width * BYTES_PER_PIXEL.get(encoding, 3)
    step = row + draw(st.integers(0, 5))
    data = draw(st.binary(min_size=step * height, max_size=step * height))
    if draw(st.booleans()):
        height = draw(st.one_of(st.integers(-5, 10), st.integers(-2 ** 32, 2 ** 32)))
    if draw(st.booleans()):
        width = draw(st.one_of(st.integers(-5, 20), st.integers(-2 ** 32, 2 ** 32)))
    if draw(st.booleans()):
        step = draw(st.one_of(st.integers(-5, 100), st.integers(-2 ** 32, 2 ** 32)))
    if draw(st.booleans()):
        data = draw(st.one_of(
            st.binary(max_size=300), st.lists(st.integers(-300, 300), max_size=300),
            st.lists(st.integers(), max_size=20), st.lists(any_float, max_size=20),
            st.text(max_size=20), st.none(),
            st.binary(max_size=300).map(lambda raw: array.array('B', raw)),
            st.binary(max_size=300).map(bytearray)))
    return height, width, encoding, step, data, draw(st.integers(0, 255))


@FUZZ
@given(fields=image_fields())
def test_image_fields_to_bgr_raises_only_image_format_error(fields):
    """Any Image field combination decodes to height x width x 3 uint8, or ImageFormatError."""
    height, width, encoding, step, data, is_bigendian = fields
    try:
        image = image_fields_to_bgr(height, width, encoding, step, data, is_bigendian)
    except ImageFormatError as error:
        assert str(error)
        event('refused')
        return
    event('decoded')
    assert image.dtype == np.uint8 and image.shape == (height, width, 3)
    assert image.flags['C_CONTIGUOUS'] and image.flags['OWNDATA']


# MarkerPipeline.process ---------------------------------------------------------------------

dtypes = st.sampled_from([np.uint8, np.int8, np.uint16, np.int32, np.int64, np.float32,
                          np.float64, np.bool_, np.complex64])
shapes = st.one_of(hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=9),
                   st.tuples(st.integers(0, 64), st.integers(0, 64), st.sampled_from([1, 3, 4])))
arrays = st.one_of(
    hnp.arrays(dtypes, shapes),
    hnp.arrays(np.uint8, st.tuples(st.integers(1, 48), st.integers(1, 48), st.just(3))),
    hnp.arrays(np.float64, shapes, elements=any_float))


@FUZZ
@given(images=st.lists(arrays, min_size=1, max_size=3),
       marker_type=st.sampled_from(['colour_patch', 'two_colour', 'aruco']),
       tracking=st.booleans())
def test_marker_pipeline_process_never_raises(images, marker_type, tracking):
    """Arrays of any dtype and shape: a Detection (found or with a reason), never an error."""
    pipeline = MarkerPipeline(PipelineConfig(marker_type=marker_type, tracking=tracking))
    for image in images:
        detection = pipeline.process(image)
        assert isinstance(detection, Detection)
        if detection.found:
            assert np.all(np.isfinite(detection.position))
        else:
            assert detection.reason


@FUZZ
@given(image=arrays)
def test_default_marker_pipeline_process_never_raises(image):
    """``MarkerPipeline(PipelineConfig()).process`` with an arbitrary array."""
    detection = MarkerPipeline(PipelineConfig()).process(image)
    assert isinstance(detection, Detection)


# parse_scenario -----------------------------------------------------------------------------

yaml_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 6, 10 ** 6), st.integers(),
                         any_float, st.text(max_size=10))
yaml_values = st.recursive(
    yaml_scalars,
    lambda children: st.one_of(st.lists(children, max_size=6),
                               st.dictionaries(st.text(max_size=8), children, max_size=5)),
    max_leaves=20)
with open(config_file('paper_scenario.yaml'), encoding='utf-8') as stream:
    BASE_SCENARIO = yaml.safe_load(stream)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, prefix + (index,))


SCENARIO_PATHS = [path for path in _paths(BASE_SCENARIO) if path]
#: Numbers that stress the numerics without being absurd for a file (large orders would
#: only measure how long a huge Bernstein basis takes).
numeric_edges = st.one_of(st.sampled_from([0, -1, 1, 2, 1e-300, 1e300, -0.0, 0.5]), any_float)


@st.composite
def scenario_documents(draw):
    """Return the paper scenario with a few values replaced or deleted, or anything at all."""
    if draw(st.integers(0, 9)) == 0:
        return draw(yaml_values)
    document = copy.deepcopy(BASE_SCENARIO)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(SCENARIO_PATHS))
        parent = document
        try:
            for key in path[:-1]:
                parent = parent[key]
            parent[path[-1]]
        except (KeyError, IndexError, TypeError):
            continue
        if not isinstance(parent, (dict, list)):
            continue
        action = draw(st.integers(0, 3))
        if action == 0 and isinstance(parent, dict):
            del parent[path[-1]]
        elif action == 1:
            parent[path[-1]] = draw(numeric_edges)
        else:
            parent[path[-1]] = draw(yaml_values)
    if draw(st.integers(0, 9)) == 0:
        document[draw(st.text(max_size=8))] = draw(yaml_values)
    return document


def _without_huge_orders(document):
    """Reject documents whose curve order would take minutes to build (order > 60)."""
    trajectory = document.get('trajectory') if isinstance(document, dict) else None
    if not isinstance(trajectory, dict):
        return True
    order = trajectory.get('order')
    return not (isinstance(order, int) and not isinstance(order, bool) and order > 60)


@FUZZ
@given(document=scenario_documents().filter(_without_huge_orders))
def test_parse_scenario_raises_only_scenario_error(document):
    """Malformed scenario documents raise ScenarioError (naming the key), nothing else."""
    try:
        scenario = parse_scenario(document)
    except ScenarioError as error:
        assert str(error)
        event('refused')
        return
    event('parsed')
    assert scenario.experiment.reference.duration > 0.0
    assert scenario.repeats >= 1


def test_parse_scenario_with_a_huge_segment_duration_raises_scenario_error():
    """``segment_durations: [1e300, ...]`` is a malformed file: ScenarioError, not a crash."""
    document = copy.deepcopy(BASE_SCENARIO)
    document['trajectory']['segment_durations'][0] = 1e300
    with pytest.raises(ScenarioError):
        parse_scenario(document)
