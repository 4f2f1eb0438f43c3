"""
Two robots swap places at runtime and keep clear of each other, on simulated time.

sim_robot_node runs robots r1 and r2 (the noisy true image point as ``N/marker_pose``,
with a two-colour marker's heading); per robot a trajectory_node (idle, ``keep_clear_of``
the other's reference) and a controller_node in ``/N``. r1 is sent to r2's place first; r2,
sent to r1's a moment later, must give way. The judge is both robots' ground truth.
"""

import dataclasses
import math
import signal
from types import SimpleNamespace

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_harness import rig_arguments, step_team

from visual_tracking.core.hermite import HermiteReference
from visual_tracking.demo.goals import (FIELD, Goal, goal_phases, scripted_goals,
                                        send_while_moving, WHILE_MOVING)
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import (quaternion_yaw, reference_message, seconds_to_stamp,
                                            stamp_to_seconds, yaw_quaternion)
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode

pytestmark = pytest.mark.ros(domain_id=134)

ROBOTS = ('r1', 'r2')
START = {'r1': (-0.4, 0.8, 0.0), 'r2': (0.4, 0.8, math.pi)}
MIN_SEPARATION = 0.2
#: The issue's targets for where the true robots end (m, rad).
END_POSITION, END_HEADING = 0.01, 0.1


def test_a_crossing_swap_keeps_min_separation(ros_session):
    session = ros_session
    overrides = [Parameter('robots', value=list(ROBOTS)), Parameter('real_time_factor', value=0.0),
                 Parameter('publish_marker_pose', value=True),
                 Parameter('publish_image', value=False)]
    for name in ROBOTS:
        overrides.append(Parameter(f'{name}.initial_pose', value=list(START[name])))
    simulator = session.add(SimRobotNode(context=session.context, cli_args=rig_arguments(),
                                         parameter_overrides=overrides))
    simulator.rig.camera_settings = dataclasses.replace(simulator.rig.camera_settings,
                                                        heading_noise_variance=0.05 ** 2)
    nodes, controllers = {}, {}
    for name, other in zip(ROBOTS, reversed(ROBOTS)):
        nodes[name] = session.add(TrajectoryNode(
            context=session.context, namespace=f'/{name}', cli_args=rig_arguments(),
            parameter_overrides=[Parameter('trajectory_file', value=''),
                                 Parameter('keep_clear_of', value=[f'/{other}/reference']),
                                 Parameter('min_separation', value=MIN_SEPARATION)]))
        controllers[name] = session.add(ControllerNode(
            context=session.context, namespace=f'/{name}', cli_args=rig_arguments()))
    probe = session.add(rclpy.create_node('probe', context=session.context))
    truth = {name: [] for name in ROBOTS}
    status = {name: [] for name in ROBOTS}
    goals = {}
    for name in ROBOTS:
        probe.create_subscription(PoseStamped, f'/{name}/ground_truth', lambda m, name=name: (
            truth[name].append((stamp_to_seconds(m.header.stamp), m.pose.position.x,
                                m.pose.position.y, quaternion_yaw(m.pose.orientation)))), 50)
        probe.create_subscription(GoalStatus, f'/{name}/goal_status',
                                  lambda m, name=name: status[name].append(m.status), 10)
        goals[name] = probe.create_publisher(PoseStamped, f'/{name}/goal_pose', 10)
    step_team(session, simulator, 1.0)
    for name, other in zip(ROBOTS, reversed(ROBOTS)):
        goal = PoseStamped()
        goal.header.frame_id = 'floor'
        goal.pose.position.x, goal.pose.position.y = START[other][:2]
        goal.pose.orientation = yaw_quaternion(START[name][2])
        goals[name].publish(goal)
        assert session.spin_until(lambda name=name: status[name], timeout=5.0)
        assert status[name][-1] == GoalStatus.STATUS_ACCEPTED
        step_team(session, simulator, simulator.sim_time + 0.2)
    # Every goal has ended (SUCCEEDED or ABORTED) goal_timeout (5 s) after its plan.
    end = max(node.goal.end for node in nodes.values()) + 5.5
    done = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED)
    while simulator.sim_time < end and not all(s[-1] in done for s in status.values()):
        step_team(session, simulator, simulator.sim_time + 0.2)
    # A goal is judged once the controller's final approach is over (tracking_state): the
    # robot stands where it ends, so the truth now is the truth when it was reached.
    assert all(controller.supervisor.state == 'finished' for controller in controllers.values())
    paths = {name: np.array(truth[name]) for name in ROBOTS}
    times = paths['r1'][:, 0]
    other = np.column_stack([np.interp(times, paths['r2'][:, 0], paths['r2'][:, k])
                             for k in (1, 2)])
    closest = float(np.hypot(*(paths['r1'][:, 1:3] - other).T).min())
    ends = {name: (math.dist(paths[name][-1, 1:3], START[other][:2]),
                   abs(math.remainder(paths[name][-1, 3] - START[name][2], 2.0 * math.pi)))
            for name, other in zip(ROBOTS, reversed(ROBOTS))}
    print(f'swap: closest approach {closest:.3f} m (min_separation {MIN_SEPARATION} m), ends '
          + ', '.join(f'{n} {1e3 * e[0]:.1f} mm, {e[1]:.3f} rad off' for n, e in ends.items()))
    # The targets: at least 0.9 min_separation between the true robots, every goal
    # SUCCEEDED, 1 cm and 0.1 rad against the true robot when its goal was reached.
    assert closest >= 0.9 * MIN_SEPARATION
    assert all(s[-1] == GoalStatus.STATUS_SUCCEEDED for s in status.values())
    assert all(error[0] <= END_POSITION and error[1] <= END_HEADING for error in ends.values())


@pytest.mark.parametrize('seed', range(12))
def test_the_demo_strategy_crosses_paths_twice_towards_free_places(seed):
    # Seeds 2, 3, 8 and 10 once drew places forever: fail, do not hang, if that comes back.
    previous = signal.signal(signal.SIGALRM,
                             lambda *_: pytest.fail(f'seed {seed}: no places in 5 s'))
    signal.alarm(5)
    try:
        rounds = scripted_goals(np.random.default_rng(seed), ['r1', 'r2', 'r3'])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert [len(goals) for goals in rounds] == [3, 3, 3, 3]
    places = [np.array(goal.position) for goal in rounds[0]]
    centre = np.mean(FIELD, axis=0)
    for goal, place in zip(rounds[1], places):
        np.testing.assert_allclose(goal.position, 2.0 * centre - place)  # the mirror image
    for goal, place in zip(rounds[2], places):
        np.testing.assert_allclose(goal.position, place)  # and back
    for goals in rounds:
        points = [goal.position for goal in goals]
        assert min(math.dist(a, b) for i, a in enumerate(points) for b in points[i + 1:]) > 0.5
    # The last round's goals are apart from where the third's drive to, too.
    assert min(math.dist(last.position, third.position)
               for last in rounds[3] for third in rounds[2]) > 0.5
    # The way there and back of any two robots cross: segments through the centre.
    for goal, place in zip(rounds[1], places):
        middle = 0.5 * (np.array(goal.position) + place)
        np.testing.assert_allclose(middle, centre, atol=1e-12)


def test_the_demo_says_where_a_goal_reached_spent_its_time():
    # A goal accepted at 2.0 s that runs at 2.2 s, whose 3 s plan (t = 0 at 2.2 s) ends at
    # 5.2 s; the controller approaches from 5.1 s to 6.6 s and the goal is heard SUCCEEDED
    # at 6.65 s: 0.2 s waiting, 3 s driving, 1.5 s approaching (0.1 s of it before the end).
    goal_id = bytes(range(16))

    def status(code):
        message = GoalStatus(status=code)
        message.goal_info.goal_id.uuid = list(goal_id)
        return message
    knots = np.array([0.0, 3.0])
    plan = HermiteReference(knots, np.array([[300.0, 300.0], [400.0, 300.0]]), np.zeros((2, 2)),
                            np.zeros((2, 2)))
    team = SimpleNamespace(
        status={'r1': [(2.0, status(GoalStatus.STATUS_ACCEPTED)),
                       (2.2, status(GoalStatus.STATUS_EXECUTING)),
                       (6.65, status(GoalStatus.STATUS_SUCCEEDED))]},
        references={'r1': [(2.0, reference_message(plan, knots, seconds_to_stamp(2.2),
                                                   'camera'))]},
        tracking={'r1': [(0.5, 'finished'), (2.2, 'tracking'), (5.1, 'final_approach'),
                         (6.6, 'finished')]})
    goal = Goal('r1', 0, (0.0, 0.0), 0.0, sent=1.97, accepted=2.0, ended=6.65,
                status=GoalStatus.STATUS_SUCCEEDED, goal_id=goal_id)
    phases = goal_phases(team, goal)
    assert phases.wait == pytest.approx(0.2)
    assert phases.drive == pytest.approx(3.0)
    assert phases.approach_lead == pytest.approx(-0.1)
    assert phases.approach == pytest.approx(1.5)
    assert phases.judged == pytest.approx(0.05)
    # All that is not the plan: the wait, the approach beyond its end, the judging.
    assert phases.overhead == pytest.approx(6.65 - 2.0 - 3.0)


class ScriptedTeam:
    """A strategy's view of a team whose goals' statuses come at scripted times."""

    def __init__(self, script):
        self.now = 0.0
        self.script = {robot: list(events) for robot, events in script.items()}
        self.status = {robot: [] for robot in script}
        self.sent = {}

    def advance(self, until):
        self.now = until
        for robot, events in self.script.items():
            while events and events[0][0] <= self.now:
                time, code = events.pop(0)
                message = GoalStatus(status=code)
                message.goal_info.goal_id.uuid = list(goal_id(robot, 2))
                self.status[robot].append((time, message))

    def send(self, goal):
        self.sent[goal.robot] = self.now
        goal.goal_id = goal_id(goal.robot, goal.round_number)


def goal_id(robot, round_number):
    return bytes([int(robot[1:]), round_number] + [0] * 14)


def test_the_demo_sends_each_robot_its_last_goal_while_it_drives_its_third():
    # r1 drives its third goal from 0.3 s; r2's was delayed to keep clear and drives from
    # 1.8 s (a fixed second after sending, it was still at rest: no replan while moving);
    # r3's was refused, so its last goal goes at once.
    team = ScriptedTeam({'r1': [(0.0, GoalStatus.STATUS_ACCEPTED),
                                (0.3, GoalStatus.STATUS_EXECUTING)],
                         'r2': [(0.0, GoalStatus.STATUS_ACCEPTED),
                                (1.8, GoalStatus.STATUS_EXECUTING)],
                         'r3': [(0.0, GoalStatus.STATUS_ABORTED)]})
    team.advance(0.0)
    third = [Goal(robot, 2, (0.0, 0.0), 0.0, goal_id=goal_id(robot, 2))
             for robot in ('r1', 'r2', 'r3')]
    last = [Goal(robot, 3, (0.0, 0.0), 0.0) for robot in ('r1', 'r2', 'r3')]
    send_while_moving(team, third, last)
    assert team.sent['r1'] == pytest.approx(0.3 + WHILE_MOVING, abs=0.051)
    assert team.sent['r2'] == pytest.approx(1.8 + WHILE_MOVING, abs=0.051)
    assert team.sent['r3'] == 0.0
