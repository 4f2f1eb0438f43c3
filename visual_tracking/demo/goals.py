"""
``vt-demo --robots 3 --goals``: a scripted strategy drives the team by runtime goals.

The soccer rig (config/soccer_rig_3.yaml) in one process on simulated time, stepped as fast
as it computes: sim_robot_node publishes each robot's marker directly (its true image point
with noise, and a two-colour marker's heading), and per robot a trajectory_node, idle (no
file), keeping clear of the others' references, and a controller_node. A seeded strategy
sends each robot four goals: a random place, its mirror image through the field's centre
and the place again (so the paths cross twice, and a later plan gives way to an earlier
one), and a last one that arrives while the robot is still moving (it replaces the third,
which ends CANCELED). Printed per goal: its outcome,
the time from its acceptance to its end, the true robot's position and heading error when it
ended, and at rest (when the robot's next goal came, or at the end of the run: the final
approach may still settle the posture after a goal is reached); then the closest approach of
any two robots. One figure shows every path.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Callable, Optional

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from visual_tracking.demo.stepping import run_ready_callbacks
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import quaternion_yaw, stamp_to_seconds, yaw_quaternion
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode

#: Heading noise (rad^2) of the robots' two-colour markers: 0.05 rad standard deviation.
HEADING_VARIANCE = 0.05 ** 2
#: Where random goals are drawn (floor m): inside the soccer rig's view with a margin.
FIELD = ((-0.6, 0.25), (0.6, 1.35))
#: The last goal arrives this long (s) after the third was accepted: the robot is moving.
WHILE_MOVING = 1.0
#: Simulated seconds a round may take before the demo gives up on it.
ROUND_LIMIT = 30.0
DONE = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)
STATUS_NAMES = {GoalStatus.STATUS_SUCCEEDED: 'SUCCEEDED', GoalStatus.STATUS_ABORTED: 'ABORTED',
                GoalStatus.STATUS_CANCELED: 'CANCELED'}


@dataclasses.dataclass
class Goal:
    """One goal sent, and what became of it."""

    robot: str
    round_number: int
    position: tuple[float, float]
    heading: float
    accepted: float = math.nan
    ended: float = math.nan
    status: int = GoalStatus.STATUS_UNKNOWN
    goal_id: Optional[bytes] = None


class Team:
    """The team's nodes in one process, and a strategy's view of them."""

    def __init__(self, rig: Path) -> None:
        self.context = Context()
        rclpy.init(args=[], context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        arguments = ['--ros-args', '--params-file', str(rig)]
        self.simulator = SimRobotNode(context=self.context, cli_args=arguments,
                                      parameter_overrides=[
                                          Parameter('real_time_factor', value=0.0),
                                          Parameter('publish_marker_pose', value=True),
                                          Parameter('publish_image', value=False)])
        # The node has no parameter for it: the heading a two-colour marker measures.
        self.simulator.rig.camera_settings = dataclasses.replace(
            self.simulator.rig.camera_settings, heading_noise_variance=HEADING_VARIANCE)
        self.robots = list(self.simulator.parameters['robots'])
        self.nodes = [self.simulator]
        for name in self.robots:
            self.nodes.append(TrajectoryNode(
                context=self.context, namespace=f'/{name}', cli_args=arguments,
                parameter_overrides=[Parameter('trajectory_file', value='')]))
            self.nodes.append(ControllerNode(context=self.context, namespace=f'/{name}',
                                             cli_args=arguments))
        self.strategy = rclpy.create_node('strategy', context=self.context)
        self.nodes.append(self.strategy)
        self.truth = {name: [] for name in self.robots}
        # Per robot, every goal_status heard, with the simulated time it was heard at.
        self.status: dict[str, list[tuple[float, GoalStatus]]] = {
            name: [] for name in self.robots}
        self.publishers = {}
        for name in self.robots:
            self.strategy.create_subscription(
                PoseStamped, f'/{name}/ground_truth', lambda m, name=name: self.truth[name]
                .append((stamp_to_seconds(m.header.stamp), m.pose.position.x,
                         m.pose.position.y, quaternion_yaw(m.pose.orientation))), 50)
            self.strategy.create_subscription(
                GoalStatus, f'/{name}/goal_status',
                lambda m, name=name: self.status[name].append((self.now, m)), 10)
            self.publishers[name] = self.strategy.create_publisher(
                PoseStamped, f'/{name}/goal_pose', 10)
        for node in self.nodes:
            self.executor.add_node(node)

    @property
    def now(self) -> float:
        """Return the simulated time (s)."""
        return self.simulator.sim_time

    def advance(self, until: float, step: float = 1.0 / 60.0) -> None:
        """Step the simulated rig to ``until`` s, letting every node react after each step."""
        while self.simulator.sim_time < until:
            self.simulator.advance(step)
            run_ready_callbacks(self.executor)

    def advance_while(self, busy: Callable[[], bool], limit: float) -> None:
        """Step until ``busy()`` is false or ``limit`` s of simulated time have passed."""
        end = self.now + limit
        while busy() and self.now < end:
            self.advance(self.now + 0.1)

    def send(self, goal: Goal) -> None:
        """Publish ``goal`` and wait until its trajectory_node has answered."""
        count = len(self.status[goal.robot])
        message = PoseStamped()
        message.header.frame_id = 'floor'
        message.pose.position.x, message.pose.position.y = goal.position
        message.pose.orientation = yaw_quaternion(goal.heading)
        self.publishers[goal.robot].publish(message)
        answers = (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_ABORTED)
        self.advance_while(lambda: not any(m.status in answers
                                           for _, m in self.status[goal.robot][count:]), 2.0)
        goal.accepted = self.now
        answer = next((m for _, m in self.status[goal.robot][count:] if m.status in answers),
                      None)
        goal.goal_id = None if answer is None else bytes(answer.goal_info.goal_id.uuid)

    def close(self) -> None:
        """Destroy the nodes and shut the context down."""
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


def _outcome(team: Team, goal: Goal) -> tuple[int, float]:
    """Return the newest status of ``goal`` and the simulated time it was heard (or nan)."""
    own = [(time, m.status) for time, m in team.status[goal.robot]
           if goal.goal_id is not None and bytes(m.goal_info.goal_id.uuid) == goal.goal_id]
    if not own:
        return GoalStatus.STATUS_UNKNOWN, math.nan
    time, status = own[-1]
    return status, time


def scripted_goals(rng: np.random.Generator, robots: list[str]) -> list[list[Goal]]:
    """
    Four rounds of goals: random places, their mirror images, the places again, random.

    Mirrored through the field's centre, every robot's way there and back passes the centre
    with the others': their paths cross twice, while every destination is free.
    """
    low, high = np.array(FIELD[0]), np.array(FIELD[1])
    centre = 0.5 * (low + high)

    def apart(count: int) -> list[np.ndarray]:
        points: list[np.ndarray] = []
        while len(points) < count:
            point = rng.uniform(low, high)
            mirrored = 2.0 * centre - point
            if all(min(math.dist(point, other), math.dist(mirrored, other),
                       math.dist(point, 2.0 * centre - other)) > 0.5 for other in points) and (
                    math.dist(point, mirrored) > 0.5):
                points.append(point)
        return points

    places = apart(len(robots))
    rounds = [places, [2.0 * centre - point for point in places], places, apart(len(robots))]
    return [[Goal(robot, index, (float(point[0]), float(point[1])),
                  float(rng.uniform(-math.pi, math.pi)))
             for robot, point in zip(robots, points)] for index, points in enumerate(rounds)]


def run_goals(rig: Path, output: Path, seed: int = 0) -> int:
    """Run the scripted strategy on ``rig``; print and plot; 0 if every goal ended."""
    team = Team(rig)
    try:
        team.advance(1.0)  # the controllers' odometry has the robots before any goal
        rounds = scripted_goals(np.random.default_rng(seed), team.robots)
        sent: list[Goal] = []
        for index, goals in enumerate(rounds):
            for goal in goals:
                team.send(goal)
                sent.append(goal)
            if index == 2:
                # The next round comes while these goals are being driven.
                team.advance(team.now + WHILE_MOVING)
                continue
            team.advance_while(lambda goals=goals: any(_outcome(team, goal)[0] not in DONE
                                                       for goal in goals), ROUND_LIMIT)
        team.advance_while(lambda: any(_outcome(team, goal)[0] not in DONE for goal in sent),
                           ROUND_LIMIT)
        for goal in sent:
            goal.status, goal.ended = _outcome(team, goal)
        _report(team, sent)
        _plot(team, sent, output / 'goals.png')
        print(f'vt-demo: wrote {output / "goals.png"}')
        return 0 if all(goal.status in DONE for goal in sent) else 1
    finally:
        team.close()


def _report(team: Team, goals: list[Goal]) -> None:
    """Print each goal's outcome and errors, then the closest approach of any two robots."""
    paths = {name: np.array(samples) for name, samples in team.truth.items()}
    print('robot round  outcome     time   position error  heading error   at rest')
    for index, goal in enumerate(goals):
        path = paths[goal.robot]
        ended = goal.ended if math.isfinite(goal.ended) else path[-1, 0]
        ended = max(ended, goal.accepted)  # a refusal ends as it is answered
        later = [other.accepted for other in goals[index + 1:]
                 if other.robot == goal.robot and other.accepted > ended]
        errors = []
        for time in (ended, later[0] if later else path[-1, 0]):
            at = path[max(int(np.searchsorted(path[:, 0], time)) - 1, 0)]
            errors += [math.dist(at[1:3], goal.position),
                       abs(math.remainder(at[3] - goal.heading, 2.0 * math.pi))]
        outcome = STATUS_NAMES.get(goal.status, 'UNKNOWN')
        print(f'{goal.robot:>5} {goal.round_number:>5}  {outcome:<10} '
              f'{ended - goal.accepted:5.2f} s  {1e3 * errors[0]:8.1f} mm  {errors[1]:10.3f} rad'
              f'  {1e3 * errors[2]:6.1f} mm {errors[3]:6.3f} rad')
    closest = math.inf
    names = list(paths)
    for index, first in enumerate(names):
        for second in names[index + 1:]:
            times = paths[first][:, 0]
            other = np.column_stack([np.interp(times, paths[second][:, 0], paths[second][:, k])
                                     for k in (1, 2)])
            closest = min(closest, float(np.hypot(*(paths[first][:, 1:3] - other).T).min()))
    print(f'closest approach of any two robots: {closest:.3f} m')


def _plot(team: Team, goals: list[Goal], path: Path) -> None:
    """Draw every robot's true floor path and its goals (arrows: the goal headings)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(figsize=(7, 6))
    for index, (name, samples) in enumerate(team.truth.items()):
        samples = np.array(samples)
        colour = f'C{index}'
        axes.plot(samples[:, 1], samples[:, 2], color=colour, label=name)
        for goal in (g for g in goals if g.robot == name):
            axes.annotate('', xy=(goal.position[0] + 0.08 * math.cos(goal.heading),
                                  goal.position[1] + 0.08 * math.sin(goal.heading)),
                          xytext=goal.position, arrowprops={'arrowstyle': '->', 'color': colour})
            axes.text(*goal.position, str(goal.round_number), color=colour, fontsize=8)
    axes.set_aspect('equal')
    axes.set_xlabel('x (m)')
    axes.set_ylabel('y (m)')
    axes.set_title('runtime goals: true paths, goals numbered by round')
    axes.legend()
    figure.savefig(path, dpi=120)
    plt.close(figure)
