"""
config/soccer_rig_3.yaml: three references that keep apart, in view and in limits.

The references are read as the nodes read them: each ``/N/trajectory_node`` section's
``trajectory_file`` with :func:`~visual_tracking.file_schema.load_trajectory` and the
homography the node is given, which yields the image path (px); the rig's
:class:`~visual_tracking.core.camera.GroundPlaneCamera` maps it back to the floor (m), where
distances and speeds are judged. Parameter names are checked against the nodes' spec tables
(ros tests: they import the nodes), the per-robot ``N.*`` keys of camera_node and
sim_robot_node against the multi-robot contract below until those nodes declare them.
"""

import itertools

import cv2
import numpy as np
import pytest

from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.file_schema import load_trajectory
from visual_tracking.nodes.unknown_parameters import ROS_OWN_PARAMETERS
from visual_tracking.parameter_files import PARAMETERS_KEY, section_matches
from visual_tracking.paths import config_file
from visual_tracking.vision.hsv import HsvRange, HsvThreshold
import yaml

RIG = config_file('soccer_rig_3.yaml')
#: Closest the floor references of two robots (discs of ~0.1 m) may come, m.
MIN_SEPARATION = 0.25
#: Largest reference floor speed, m/s: a margin below the controller's max_linear_velocity.
MAX_REFERENCE_SPEED = 0.3
#: Largest reference turn rate, as a fraction of the controller's max_angular_velocity.
TURN_RATE_FRACTION = 0.5
#: Smallest distance of a reference's image point from the image border, px.
IMAGE_MARGIN = 30.0
#: Farthest a robot may start from its reference's start, m.
START_TOLERANCE = 0.05
#: Start-time skews between two references (s) they must tolerate: on wall time the
#: trajectory_nodes start their references up to the launch jitter apart.
SKEWS = (0.0, 1.0, 2.0)
#: Time step of the checks, s.
TIME_STEP = 0.01
#: The multi-robot contract (issue: soccer rig): ``robots`` and the per-robot keys
#: ``N.<key>`` of the nodes that serve several robots at once.
ROBOT_KEYS = {
    'camera_node': {'marker_type', 'hsv_min', 'hsv_max', 'rear_hsv_min', 'rear_hsv_max',
                    'aruco_id'},
    'sim_robot_node': {'initial_pose', 'marker_colour_bgr', 'aruco_id', 'marker_radius'},
}
#: Nodes started once per robot, in namespace ``/N``.
PER_ROBOT_NODES = ('controller_node', 'trajectory_node')


@pytest.fixture(scope='module')
def rig() -> dict:
    """Return the parameter file as loaded: section key -> ``ros__parameters`` mapping."""
    document = yaml.safe_load(RIG.read_text(encoding='utf-8'))
    return {section: content[PARAMETERS_KEY] for section, content in document.items()}


def given_to(rig: dict, node_name: str) -> dict:
    """Return what the file gives the node ``node_name`` (fully qualified), as rclpy merges it."""
    values = {}
    for section, parameters in rig.items():
        if section_matches(section, node_name):
            values.update(parameters)  # a later section overrides an earlier one
    return values


@pytest.fixture(scope='module')
def robots(rig) -> list:
    """Return the robot names the simulator serves."""
    return rig['sim_robot_node']['robots']


@pytest.fixture(scope='module')
def camera(rig) -> GroundPlaneCamera:
    """Return the simulated rig's camera: its TRUE homography, floor m -> image px."""
    return GroundPlaneCamera(np.reshape(given_to(rig, '/sim_robot_node')['homography'], (3, 3)))


@pytest.fixture(scope='module')
def references(rig, robots) -> dict:
    """Return ``{robot: image-frame reference}`` as each robot's trajectory_node loads it."""
    loaded = {}
    for robot in robots:
        values = given_to(rig, f'/{robot}/trajectory_node')
        loaded[robot] = load_trajectory(config_file(values['trajectory_file']),
                                        np.reshape(values['homography'], (3, 3)))
    return loaded


def floor_path(reference, camera: GroundPlaneCamera, times: np.ndarray) -> np.ndarray:
    """Floor positions (m) of ``reference`` at ``times`` (s), shape ``(len(times), 2)``."""
    return camera.back_project(reference.evaluate(times)[0])


def test_every_robot_has_camera_simulator_and_own_nodes(rig, robots):
    assert robots == ['r1', 'r2', 'r3']
    assert rig['camera_node']['robots'] == robots
    for robot, node in itertools.product(robots, PER_ROBOT_NODES):
        assert f'/{robot}/{node}' in rig, f'no section /{robot}/{node}'


def test_the_references_last_equally_long(references):
    durations = {robot: reference.duration for robot, reference in references.items()}
    assert len(set(durations.values())) == 1, durations


@pytest.mark.parametrize('skew', SKEWS)
def test_no_two_references_come_closer_than_the_separation(references, camera, skew):
    # Before its start and after its end a reference holds its end point: the grid covers
    # both, for either robot of a pair starting `skew` s later.
    duration = max(reference.duration for reference in references.values())
    times = np.arange(-skew - 1.0, duration + skew + 1.0, TIME_STEP)
    for (first, one), (second, other) in itertools.permutations(references.items(), 2):
        gap = np.linalg.norm(floor_path(one, camera, times)
                             - floor_path(other, camera, times - skew), axis=1)
        assert gap.min() > MIN_SEPARATION, (
            f'{first} and {second} ({skew} s later) come {gap.min():.3f} m close at '
            f't = {times[np.argmin(gap)]:.2f} s')


def test_the_references_stay_inside_the_image(rig, references):
    size = np.array([rig['sim_robot_node']['image_width'],
                     rig['sim_robot_node']['image_height']], dtype=float)
    for robot, reference in references.items():
        image = reference.evaluate(np.arange(0.0, reference.duration, TIME_STEP))[0]
        assert image.min() >= IMAGE_MARGIN, robot
        assert np.all(image <= size - IMAGE_MARGIN), robot


def test_the_references_keep_within_the_controllers_limits(rig, references, camera):
    for robot, reference in references.items():
        limits = given_to(rig, f'/{robot}/controller_node')
        assert MAX_REFERENCE_SPEED < limits['max_linear_velocity']
        times = np.arange(0.0, reference.duration, TIME_STEP)
        image, image_velocity, _ = reference.evaluate(times)
        velocity = np.array([camera.floor_velocity(point, rate)
                             for point, rate in zip(image, image_velocity)])
        speed = np.linalg.norm(velocity, axis=1)
        assert speed.max() <= MAX_REFERENCE_SPEED, f'{robot}: {speed.max():.3f} m/s'
        turn_rate = np.gradient(np.unwrap(np.arctan2(velocity[:, 1], velocity[:, 0])), times)
        assert np.abs(turn_rate).max() <= TURN_RATE_FRACTION * limits['max_angular_velocity']


def test_every_robot_starts_a_few_cm_from_its_reference(rig, references, camera):
    for robot, reference in references.items():
        start = floor_path(reference, camera, np.array([0.0]))[0]
        pose = rig['sim_robot_node'][f'{robot}.initial_pose']
        assert np.hypot(*(np.array(pose[:2]) - start)) <= START_TOLERANCE, robot


def test_each_simulated_disc_passes_its_own_colour_range_only(rig, robots):
    # One pixel per robot's disc colour, thresholded as camera_node thresholds a frame.
    pixels = np.array([[rig['sim_robot_node'][f'{robot}.marker_colour_bgr']
                        for robot in robots]], dtype=np.uint8)
    hsv = cv2.cvtColor(pixels, cv2.COLOR_BGR2HSV)
    camera_node = rig['camera_node']
    for index, robot in enumerate(robots):
        low, high = camera_node[f'{robot}.hsv_min'], camera_node[f'{robot}.hsv_max']
        threshold = HsvThreshold(HsvRange(low[0], high[0], low[1], high[1], low[2], high[2]))
        mask = threshold(hsv, np.empty(hsv.shape[:2], np.uint8))
        assert mask[0].tolist() == [255 if other == index else 0
                                    for other in range(len(robots))], robot


def test_every_robot_has_the_simulated_rigs_controller_tuning(rig, robots):
    sim_rig = yaml.safe_load(config_file('sim_rig.yaml').read_text(encoding='utf-8'))
    tuning = sim_rig['controller_node'][PARAMETERS_KEY]
    for robot in robots:
        assert rig[f'/{robot}/controller_node'] == tuning, robot


# --- the names and values against the nodes' own tables (these import the nodes) ------------

def node_specs() -> dict:
    """Return ``{node name: {parameter name: ParameterSpec}}`` of the four nodes."""
    from visual_tracking.nodes.camera_node import CAMERA_PARAMETERS
    from visual_tracking.nodes.controller_node import CONTROLLER_PARAMETERS
    from visual_tracking.nodes.sim_robot_node import SIM_PARAMETERS
    from visual_tracking.nodes.trajectory_node import TRAJECTORY_PARAMETERS
    tables = {'camera_node': CAMERA_PARAMETERS, 'controller_node': CONTROLLER_PARAMETERS,
              'sim_robot_node': SIM_PARAMETERS, 'trajectory_node': TRAJECTORY_PARAMETERS}
    return {node: {spec.name: spec for spec in specs} for node, specs in tables.items()}


def refusal(spec, value) -> str | None:
    """Why the node would refuse ``value`` for ``spec``: wrong ROS type or its own rules."""
    from rclpy.parameter import Parameter

    from visual_tracking.nodes.parameters import as_declared_float
    # An integer for a float is that float (nodes/parameters.py).
    given = as_declared_float(Parameter(spec.name, value=value), spec.parameter_type()).type_
    if given != spec.parameter_type():
        return f'{spec.name} is {spec.parameter_type().name}, given {given.name} {value!r}'
    return spec.reason_to_refuse(value)


def unknown_or_refused(node: str, parameters: dict, specs: dict, robots: list) -> list:
    """
    Return the problems of one node's section: names it does not declare, values it refuses.

    ``robots`` and the ``N.<key>`` keys of the contract are taken as declared; an ``N.<key>``
    value must still satisfy the spec of the single-robot parameter ``<key>``, if there is one.
    """
    problems = []
    for name, value in parameters.items():
        robot, _, key = name.partition('.')
        if name in ROS_OWN_PARAMETERS or (name == 'robots' and node in ROBOT_KEYS):
            continue
        if robot in robots and key in ROBOT_KEYS.get(node, ()):
            name = key
        elif name not in specs:
            problems.append(f'{node}: {name!r} is not a parameter it declares')
            continue
        reason = refusal(specs[name], value) if name in specs else None
        if reason is not None:
            problems.append(f'{node}: {reason}')
    return problems


@pytest.mark.ros
def test_every_section_names_parameters_its_node_declares_with_values_it_accepts(rig, robots):
    specs = node_specs()
    shared = {name: spec for table in specs.values() for name, spec in table.items()}
    problems = unknown_or_refused('/**', rig['/**'], shared, robots)
    for section, parameters in rig.items():
        node = section.rpartition('/')[2]
        if section != '/**':
            problems += unknown_or_refused(node, parameters, specs[node], robots)
    assert not problems, '\n'.join(problems)


@pytest.mark.ros
def test_the_checker_catches_an_unknown_key_a_wrong_type_and_a_stray_robot(robots):
    specs = node_specs()
    assert unknown_or_refused('controller_node', {'sample_tme': 0.1}, specs['controller_node'],
                              robots) == ["controller_node: 'sample_tme' is not a parameter "
                                          'it declares']
    assert 'DOUBLE' in unknown_or_refused('controller_node', {'sample_time': 'fast'},
                                          specs['controller_node'], robots)[0]
    assert unknown_or_refused('camera_node', {'r4.hsv_min': [0, 0, 0]}, specs['camera_node'],
                              robots)
    assert unknown_or_refused('sim_robot_node', {'r1.marker_radius': -1.0},
                              specs['sim_robot_node'], robots)


@pytest.mark.ros(domain_id=93)
def test_each_robots_nodes_start_in_its_namespace_with_its_reference(ros_session, robots):
    from visual_tracking.nodes.controller_node import ControllerNode
    from visual_tracking.nodes.trajectory_node import TrajectoryNode
    from visual_tracking.nodes.unknown_parameters import check_node_parameters
    cli_args = ['--ros-args', '--params-file', str(RIG)]
    for robot in robots:
        for node_class in (ControllerNode, TrajectoryNode):
            node = ros_session.add(node_class(context=ros_session.context, namespace=robot,
                                              cli_args=cli_args))
            check_node_parameters(node, [], cli_args)  # raises on an undeclared name
            assert node.get_fully_qualified_name() == f'/{robot}/{node.get_name()}'
        assert node.get_parameter('trajectory_file').value == f'soccer_{robot}.yaml'
        assert node.reference.duration == pytest.approx(20.0)
