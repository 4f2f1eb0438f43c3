"""
``vt-demo --robots 3 --goals``: a scripted strategy drives the team by runtime goals.

The soccer rig (config/soccer_rig_3.yaml) in one process on simulated time, stepped as fast
as it computes: sim_robot_node publishes each robot's marker directly (its true image point
with noise, and a two-colour marker's heading), and per robot a trajectory_node, idle (no
file), keeping clear of the others' references, and a controller_node. A seeded strategy
sends each robot four goals: a random place, its mirror image through the field's centre and
the place again (so the paths cross twice, and a later plan gives way to an earlier one),
and a last one sent 1 s after the robot's third began EXECUTING (it is moving: the last
replaces the third, which ends CANCELED). Printed per goal: the time until it was answered,
its outcome, the time from its acceptance to its end and its ratio to the straight-line
time-optimal bound (:func:`~visual_tracking.core.goal_planner.straight_line_time` from where
the true robot was at the acceptance, at the trajectory_node's ``limit_fraction``), the true
robot's final position and heading error; then the closest approach of any two robots, the
true tracking error around each replan while moving, and the issue's targets beside the
figures. One figure shows every path.

``vt-demo --robots 3 --goals --processes`` runs the same strategy as an outsider would on the
rig: every node a process of its own (:mod:`visual_tracking.demo.processes`), the markers
measured by camera_node's vision in the simulated camera's images, the simulated clock paced
to the wall clock (``--real-time-factor``), and this process only a client of the contract
topics (``goal_pose``, ``goal_status``) and of the simulator's ``ground_truth``, which it
records to MCAP as vt-record does.
"""

from __future__ import annotations

import abc
import dataclasses
import math
import os
from pathlib import Path
import signal
import time
from typing import Callable, Optional

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from visual_tracking.core.bezier import Reference
from visual_tracking.core.goal_planner import straight_line_time
from visual_tracking.demo.params_file import node_parameter
from visual_tracking.demo.processes import robot_prefixes, start_nodes, stop_nodes
from visual_tracking.demo.record import TopicRecorder
from visual_tracking.demo.stepping import run_ready_callbacks
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import (quaternion_yaw, reference_from_message,
                                            reference_start, seconds_to_stamp, SETTLING_STATE,
                                            stamp_to_seconds, yaw_quaternion)
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import LATCHED, TRAJECTORY_PARAMETERS, TrajectoryNode

#: Heading noise (rad^2) of the robots' two-colour markers: 0.05 rad standard deviation.
HEADING_VARIANCE = 0.05 ** 2
#: Where random goals are drawn (floor m): inside the soccer rig's view with a margin.
FIELD = ((-0.6, 0.25), (0.6, 1.35))
#: Random places tried for one goal before the round's places are drawn again.
PLACE_TRIES = 1000
#: A robot's last goal arrives this long (s) after its third began EXECUTING: it is moving.
WHILE_MOVING = 1.0
#: Simulated seconds a round may take before the demo gives up on it.
ROUND_LIMIT = 30.0
#: Simulated seconds trajectory_node may take to answer a goal.
ANSWER_LIMIT = 2.0
DONE = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)
STATUS_NAMES = {GoalStatus.STATUS_SUCCEEDED: 'SUCCEEDED', GoalStatus.STATUS_ABORTED: 'ABORTED',
                GoalStatus.STATUS_CANCELED: 'CANCELED'}
#: The issue's targets, reported (not enforced).
TARGET_POSITION = 0.01
TARGET_HEADING = 0.1
TARGET_RATIO = 1.5
TARGET_SEPARATION = 0.9
#: No transient at a replan: the true tracking error (px) in the second after it may exceed
#: the error in the second before by this much (the issue's test).
TARGET_TRANSIENT = 0.5
#: The windows (s) before a replan is sent and after it is answered that are compared.
TRANSIENT_WINDOW = 1.0
TRAJECTORY_DEFAULTS = {spec.name: spec.default for spec in TRAJECTORY_PARAMETERS}


@dataclasses.dataclass
class Goal:
    """One goal sent, and what became of it."""

    robot: str
    round_number: int
    position: tuple[float, float]
    heading: float
    sent: float = math.nan
    accepted: float = math.nan
    ended: float = math.nan
    status: int = GoalStatus.STATUS_UNKNOWN
    goal_id: Optional[bytes] = None


class RunIncomplete(RuntimeError):
    """The team's processes stopped, or the run outlasted its wall-clock limit."""


class Strategy(abc.ABC):
    """A strategy's view of the team: goals out on ``goal_pose``, ``goal_status`` and truth in."""

    def __init__(self, node: Node, robots: list[str], rig: Path) -> None:
        self.strategy = node
        self.robots = robots
        self.rig = rig
        self.truth: dict[str, list[tuple[float, float, float, float]]] = {
            name: [] for name in robots}
        # Per robot, every goal_status and reference heard, with the time it was heard at.
        self.status: dict[str, list[tuple[float, GoalStatus]]] = {name: [] for name in robots}
        self.references: dict[str, list[tuple[float, MultiDOFJointTrajectory]]] = {
            name: [] for name in robots}
        self.truth_image: dict[str, list[tuple[float, float, float]]] = {
            name: [] for name in robots}
        # Per robot, each controller state (tracking_state) with the time it was heard at.
        self.tracking: dict[str, list[tuple[float, str]]] = {name: [] for name in robots}
        self.publishers = {}
        for name in robots:
            node.create_subscription(
                PoseStamped, f'/{name}/ground_truth', lambda m, name=name: self.truth[name]
                .append((stamp_to_seconds(m.header.stamp), m.pose.position.x,
                         m.pose.position.y, quaternion_yaw(m.pose.orientation))), 50)
            node.create_subscription(
                GoalStatus, f'/{name}/goal_status',
                lambda m, name=name: self.status[name].append((self.now, m)), 10)
            node.create_subscription(
                MultiDOFJointTrajectory, f'/{name}/reference',
                lambda m, name=name: self.references[name].append((self.now, m)), LATCHED)
            node.create_subscription(
                PointStamped, f'/{name}/ground_truth_image',
                lambda m, name=name: self.truth_image[name].append(
                    (stamp_to_seconds(m.header.stamp), m.point.x, m.point.y)), 50)
            node.create_subscription(
                String, f'/{name}/tracking_state',
                lambda m, name=name: self.tracking[name].append((self.now, m.data)), LATCHED)
            self.publishers[name] = node.create_publisher(PoseStamped, f'/{name}/goal_pose', 10)

    @property
    @abc.abstractmethod
    def now(self) -> float:
        """Return the team's time (s): the simulated clock."""

    @abc.abstractmethod
    def advance(self, until: float) -> None:
        """Let the team run until its time is ``until`` s."""

    @abc.abstractmethod
    def ready(self) -> None:
        """Return once every robot's nodes are up and have an estimate of the robot."""

    @abc.abstractmethod
    def close(self) -> Optional[str]:
        """Stop the team; return what went wrong in stopping it, or None."""

    def advance_while(self, busy: Callable[[], bool], limit: float) -> None:
        """Run until ``busy()`` is false or ``limit`` s of the team's time have passed."""
        end = self.now + limit
        while busy() and self.now < end:
            self.advance(self.now + 0.1)

    def send(self, goal: Goal) -> None:
        """
        Publish ``goal`` and wait until its trajectory_node has answered.

        The goal is stamped now, and its answer is the first status with that stamp: a
        status of an older goal is not mistaken for it. Any status counts, since
        ``goal_status`` keeps only its newest (depth 1) and ACCEPTED may be overtaken.
        """
        message = PoseStamped()
        message.header.stamp = seconds_to_stamp(self.now)
        message.header.frame_id = 'floor'
        message.pose.position.x, message.pose.position.y = goal.position
        message.pose.orientation = yaw_quaternion(goal.heading)
        stamp = (message.header.stamp.sec, message.header.stamp.nanosec)

        def answer() -> Optional[tuple[float, GoalStatus]]:
            return next(((time, m) for time, m in self.status[goal.robot]
                         if (m.goal_info.stamp.sec, m.goal_info.stamp.nanosec) == stamp), None)
        goal.sent = self.now
        self.publishers[goal.robot].publish(message)
        self.advance_while(lambda: answer() is None, ANSWER_LIMIT)
        heard = answer()
        if heard is None:
            goal.accepted = self.now
        else:
            goal.accepted, status = heard
            goal.goal_id = bytes(status.goal_info.goal_id.uuid)

    def trajectory_parameter(self, robot: str, name: str) -> float:
        """Return parameter ``name`` of ``robot``'s trajectory_node: the rig's, else default."""
        return float(node_parameter(self.rig, f'/{robot}/trajectory_node', name,
                                    TRAJECTORY_DEFAULTS[name]))

    def straight_line_bound(self, robot: str, distance: float) -> float:
        """Return the time-optimal straight drive (s) over ``distance`` at robot's limits."""
        fraction = self.trajectory_parameter(robot, 'limit_fraction')
        return straight_line_time(
            distance, fraction * self.trajectory_parameter(robot, 'max_linear_velocity'),
            fraction * self.trajectory_parameter(robot, 'max_linear_acceleration'))


class Team(Strategy):
    """The team's nodes in one process, stepped on simulated time as fast as they compute."""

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
        robots = list(self.simulator.parameters['robots'])
        self.nodes = [self.simulator]
        for name in robots:
            self.nodes.append(TrajectoryNode(
                context=self.context, namespace=f'/{name}', cli_args=arguments,
                parameter_overrides=[Parameter('trajectory_file', value='')]))
            self.nodes.append(ControllerNode(context=self.context, namespace=f'/{name}',
                                             cli_args=arguments))
        self.nodes.append(rclpy.create_node('strategy', context=self.context))
        super().__init__(self.nodes[-1], robots, rig)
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

    def ready(self) -> None:
        """Run 1 s: the controllers' odometry has the robots before any goal."""
        self.advance(1.0)

    def close(self) -> None:
        """Destroy the nodes and shut the context down."""
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


class ProcessTeam(Strategy):
    """
    The rig's nodes as processes of their own, and this process a client of their topics.

    Its time is the simulated clock (``/clock``), which sim_robot_node paces to the wall
    clock at ``real_time_factor``; it records every robot's topics to ``output/run.mcap``.
    """

    def __init__(self, rig: Path, output: Path, real_time_factor: float,
                 timeout: float) -> None:
        prefixes = robot_prefixes(rig)
        self.processes = start_nodes(rig, dict(os.environ), output, real_time_factor,
                                     prefixes, idle=True)
        self.deadline = time.monotonic() + timeout
        self.context = Context()
        rclpy.init(args=[], context=self.context)
        node = rclpy.create_node('vt_demo_strategy', context=self.context, parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        # The demo's output is its goals, not the topics the recorder finds.
        node.get_logger().set_level(LoggingSeverity.WARN)
        super().__init__(node, [prefix.rstrip('/') for prefix in prefixes], rig)
        self.estimated = set()
        for name in self.robots:
            node.create_subscription(Odometry, f'/{name}/odometry',
                                     lambda _, name=name: self.estimated.add(name), 10)
        self.recorder = TopicRecorder(node, output / 'run.mcap', prefixes)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(node)

    @property
    def now(self) -> float:
        """Return the simulated time (s) of ``/clock``; 0 before it arrives."""
        return self.strategy.get_clock().now().nanoseconds * 1e-9

    def _spin(self) -> None:
        stopped = [name for name, process in self.processes.items()
                   if process.poll() is not None]
        if stopped:
            raise RunIncomplete(f'{", ".join(stopped)} stopped')
        if time.monotonic() > self.deadline:
            raise RunIncomplete('the wall-clock limit (--timeout) passed')
        self.executor.spin_once(timeout_sec=0.05)

    def advance(self, until: float) -> None:
        """Take the team's messages until ``/clock`` reaches ``until`` s."""
        while self.now < until:
            self._spin()

    def ready(self) -> None:
        """Wait until every robot takes goals, answers them and has an estimate."""
        def connected(name: str) -> bool:
            # The robot's trajectory_node refuses a goal from rest until it has the
            # controller's estimate: it must be among the odometry's subscribers.
            readers = self.strategy.get_subscriptions_info_by_topic(f'/{name}/odometry')
            return (self.strategy.count_subscribers(f'/{name}/goal_pose') >= 1
                    and self.strategy.count_publishers(f'/{name}/goal_status') >= 1
                    and any((reader.node_namespace, reader.node_name)
                            == (f'/{name}', 'trajectory_node') for reader in readers)
                    and name in self.estimated and bool(self.truth[name]))
        while not all(connected(name) for name in self.robots):
            self._spin()
        settled = time.monotonic() + 0.5  # let DDS match the endpoints it has discovered
        while time.monotonic() < settled:
            self._spin()

    def close(self) -> Optional[str]:
        """Finish the recording, stop the nodes; say which did not stop cleanly."""
        self.recorder.close()
        self.executor.shutdown()
        self.strategy.destroy_node()
        self.context.try_shutdown()
        codes = stop_nodes(self.processes)
        failed = {name: code for name, code in codes.items()
                  if code not in (0, -signal.SIGINT)}
        return f'exit codes {failed}' if failed else None


def _outcome(team: Strategy, goal: Goal) -> tuple[int, float]:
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
    with the others': their paths cross twice, while every destination is free. The last
    round's places are also apart from the third's, where the others are still driving to
    or stand (a goal beside one was refused, rightly: the plan that came first has right
    of way, and a robot parks at its goal).
    """
    low, high = np.array(FIELD[0]), np.array(FIELD[1])
    centre = 0.5 * (low + high)

    def apart(count: int, taken: tuple[np.ndarray, ...] = ()) -> list[np.ndarray]:
        points: list[np.ndarray] = []
        misses = 0
        while len(points) < count:
            if misses == PLACE_TRIES:
                # The first places can leave no room for the others (seeds 2 and 3 drew
                # forever): start the round's places afresh.
                points, misses = [], 0
            point = rng.uniform(low, high)
            mirrored = 2.0 * centre - point
            if all(min(math.dist(point, other), math.dist(mirrored, other),
                       math.dist(point, 2.0 * centre - other)) > 0.5 for other in points) and (
                    math.dist(point, mirrored) > 0.5) and all(
                    math.dist(point, other) > 0.5 for other in taken):
                points.append(point)
                misses = 0
            else:
                misses += 1
        return points

    places = apart(len(robots))
    rounds = [places, [2.0 * centre - point for point in places], places,
              apart(len(robots), tuple(places))]
    return [[Goal(robot, index, (float(point[0]), float(point[1])),
                  float(rng.uniform(-math.pi, math.pi)))
             for robot, point in zip(robots, points)] for index, points in enumerate(rounds)]


def run_goals(team: Strategy, output: Path, seed: int = 0,
              rounds: Optional[int] = None) -> int:
    """
    Run the scripted strategy (its first ``rounds``, or all) on ``team``; print, plot, close.

    Return 0 when the run completed (every goal ended; the targets are reported, not
    enforced), else 1.
    """
    sent: list[Goal] = []
    try:
        team.ready()
        plan = scripted_goals(np.random.default_rng(seed), team.robots)[:rounds]
        for index, goals in enumerate(plan):
            if index == 3:
                send_while_moving(team, plan[2], goals)
            else:
                for goal in goals:
                    team.send(goal)
            sent.extend(goals)
            if index == 2 and index + 1 < len(plan):
                continue  # the next round comes while these goals are being driven
            team.advance_while(lambda goals=goals: any(_outcome(team, goal)[0] not in DONE
                                                       for goal in goals), ROUND_LIMIT)
        team.advance_while(lambda: any(_outcome(team, goal)[0] not in DONE for goal in sent),
                           ROUND_LIMIT)
    except RunIncomplete as error:
        print(f'vt-demo: the run did not complete: {error}', flush=True)
        team.close()
        return 1
    problem = team.close()
    for goal in sent:
        goal.status, goal.ended = _outcome(team, goal)
    _report(team, sent)
    _plot(team, sent, output / 'goals.png')
    print(f'vt-demo: wrote {output / "goals.png"}')
    if problem is not None:
        print(f'vt-demo: the nodes did not stop cleanly ({problem}); see {output}/', flush=True)
        return 1
    return 0 if all(goal.status in DONE for goal in sent) else 1


def send_while_moving(team: Strategy, driven: list[Goal], goals: list[Goal]) -> None:
    """
    Send each robot's goal of ``goals`` once it has driven its goal of ``driven`` for a while.

    ``WHILE_MOVING`` s after that goal began EXECUTING, or at once if it has ended (refused,
    or reached): a fixed time after sending them all, a robot whose goal was delayed to keep
    clear was still at rest (seed 0: no replan while moving at all).
    """
    waiting = list(zip(driven, goals))
    end = team.now + ROUND_LIMIT
    while waiting:
        for old, goal in list(waiting):
            began = _executing_at(team, old)
            if (_outcome(team, old)[0] in DONE or team.now >= end
                    or (began is not None and team.now >= began + WHILE_MOVING)):
                waiting.remove((old, goal))
                team.send(goal)
        if waiting:
            team.advance(team.now + 0.05)


def _executing_at(team: Strategy, goal: Goal) -> Optional[float]:
    """Return the time ``goal`` was heard EXECUTING, or None."""
    return next((time for time, m in team.status[goal.robot]
                 if bytes(m.goal_info.goal_id.uuid) == goal.goal_id
                 and m.status == GoalStatus.STATUS_EXECUTING), None)


def _at(path: np.ndarray, time: float) -> np.ndarray:
    """Return the newest true sample ``(t, x, y, phi)`` of ``path`` at or before ``time``."""
    return path[max(int(np.searchsorted(path[:, 0], time, side='right')) - 1, 0)]


def _goal_reference(team: Strategy, goal: Goal) -> Optional[tuple[float, Reference]]:
    """Return the clock time of ``t = 0`` and the reference the goal's answer published."""
    heard = [message for time, message in team.references[goal.robot]
             if goal.sent <= time <= goal.accepted + 0.5]
    start = None if not heard else reference_start(heard[0])
    return None if start is None else (start, reference_from_message(heard[0]))


@dataclasses.dataclass(frozen=True)
class Phases:
    """Where a goal's time went (s): from its acceptance to its plan and beyond it."""

    wait: float
    """From the acceptance to EXECUTING: replan_lead and any delay to keep clear."""
    drive: float
    """From EXECUTING to the end of the plan."""
    approach_lead: float
    """From the end of the plan to the final approach's start (negative: before the end)."""
    approach: float
    """The final approach (tracking_state ``final_approach``), 0 without one."""
    judged: float
    """From the end of the plan, or of the approach if later, to SUCCEEDED heard."""

    @property
    def overhead(self) -> float:
        """Return the time not spent driving the plan."""
        return self.wait + max(self.approach_lead + self.approach, 0.0) + self.judged


def goal_phases(team: Strategy, goal: Goal) -> Optional[Phases]:
    """Return where a SUCCEEDED goal's time went, from its statuses, plan and controller."""
    planned = _goal_reference(team, goal)
    executing = _executing_at(team, goal)
    if goal.status != GoalStatus.STATUS_SUCCEEDED or planned is None or executing is None:
        return None
    plan_end = planned[0] + planned[1].duration
    states = [(time, state) for time, state in team.tracking[goal.robot]
              if executing <= time <= goal.ended]
    begin = next((time for time, state in states if state == SETTLING_STATE), None)
    end = None if begin is None else next(
        (time for time, state in states if time > begin and state != SETTLING_STATE),
        goal.ended)
    approach = 0.0 if begin is None else end - begin
    finished = plan_end if end is None else max(plan_end, end)
    return Phases(executing - goal.accepted, plan_end - executing,
                  0.0 if begin is None else begin - plan_end, approach,
                  goal.ended - finished)


def _replan_errors(team: Strategy, goal: Goal) -> Optional[tuple[float, float]]:
    """
    Return the true tracking errors (px, worst) around a replan while moving, else None.

    A goal's reference continues the running one when its ``t = 0`` is before the goal was
    sent; it equals the old one until the switch, so the error is taken against it in the
    second before the goal was sent and in the second after it was answered.
    """
    planned = _goal_reference(team, goal)
    if planned is None or planned[0] >= goal.sent:
        return None
    start, reference = planned
    truth = np.array(team.truth_image[goal.robot])

    def worst(begin: float, end: float) -> float:
        inside = truth[(truth[:, 0] >= begin) & (truth[:, 0] < end)]
        if not len(inside):
            return math.nan
        position = reference.evaluate(inside[:, 0] - start)[0]
        return float(np.hypot(*(inside[:, 1:3] - position).T).max())
    return (worst(goal.sent - TRANSIENT_WINDOW, goal.sent),
            worst(goal.accepted, goal.accepted + TRANSIENT_WINDOW))


def _report(team: Strategy, goals: list[Goal]) -> None:
    """
    Print each goal's outcome, time and errors, the closest approach, and the targets.

    The answer is the time from sending the goal to hearing its first status: on the wall
    clock it holds the planning, which ``replan_lead`` must cover. The time to goal runs from
    its acceptance to its end; its bound is the time-optimal straight drive from where the
    true robot was at the acceptance.
    """
    paths = {name: np.array(samples) for name, samples in team.truth.items()}
    print('robot round  goal x, y (m), phi (rad)  answer  outcome     time   bound  ratio  '
          'position error  heading error')
    reached = []
    ratios = []
    late = []
    for goal in goals:
        path = paths[goal.robot]
        ended = goal.ended if math.isfinite(goal.ended) else path[-1, 0]
        ended = max(ended, goal.accepted)  # a refusal ends as it is answered
        at = _at(path, ended)
        error = math.dist(at[1:3], goal.position)
        heading = abs(math.remainder(at[3] - goal.heading, 2.0 * math.pi))
        bound = team.straight_line_bound(
            goal.robot, math.dist(_at(path, goal.accepted)[1:3], goal.position))
        outcome = STATUS_NAMES.get(goal.status, 'UNKNOWN')
        taken = ended - goal.accepted
        answer = goal.accepted - goal.sent
        if answer > team.trajectory_parameter(goal.robot, 'replan_lead'):
            late.append(answer)
        if goal.status == GoalStatus.STATUS_SUCCEEDED:
            reached.append((error, heading))
            ratios.append(taken / bound)
        print(f'{goal.robot:>5} {goal.round_number:>5}  {goal.position[0]:6.3f} '
              f'{goal.position[1]:6.3f} {goal.heading:6.3f}   {answer:4.2f} s  {outcome:<10} '
              f'{taken:5.2f} s {bound:5.2f} s {taken / bound:5.2f}'
              f'  {1e3 * error:8.1f} mm  {heading:10.3f} rad')
    phases = [(goal, goal_phases(team, goal)) for goal in goals]
    phases = [(goal, phase) for goal, phase in phases if phase is not None]
    if phases:
        print('where the time of each goal reached went (s): wait (acceptance to EXECUTING), '
              'drive (the plan), approach lead (plan end to final approach), approach, judged '
              '(to SUCCEEDED), overhead (all but the drive)')
        for goal, phase in phases:
            print(f'{goal.robot:>5} {goal.round_number:>5}  wait {phase.wait:5.2f}  drive '
                  f'{phase.drive:5.2f}  approach lead {phase.approach_lead:5.2f}  approach '
                  f'{phase.approach:5.2f}  judged {phase.judged:5.2f}  overhead '
                  f'{phase.overhead:5.2f}')
        medians = {name: float(np.median([getattr(phase, name) for _, phase in phases]))
                   for name in ('wait', 'drive', 'approach_lead', 'approach', 'judged',
                                'overhead')}
        print('median ' + ', '.join(f'{name.replace("_", " ")} {value:.2f}'
                                    for name, value in medians.items()))
    closest = math.inf
    names = list(paths)
    for index, first in enumerate(names):
        for second in names[index + 1:]:
            times = paths[first][:, 0]
            other = np.column_stack([np.interp(times, paths[second][:, 0], paths[second][:, k])
                                     for k in (1, 2)])
            closest = min(closest, float(np.hypot(*(paths[first][:, 1:3] - other).T).min()))
    print(f'closest approach of any two robots: {closest:.3f} m')
    transients = []
    for goal in goals:
        errors = _replan_errors(team, goal)
        if errors is not None:
            transients.append(errors[1] - errors[0])
            print(f'replan while moving, {goal.robot} round {goal.round_number}: true tracking '
                  f'error {errors[0]:.2f} px (worst, {TRANSIENT_WINDOW:.0f} s before it was '
                  f'sent), {errors[1]:.2f} px ({TRANSIENT_WINDOW:.0f} s after its answer)')
    if late:
        print(f'answered after replan_lead (its plan starts before it is published): '
              f'{len(late)} of {len(goals)} goals, up to {max(late):.2f} s')
    separation = min(team.trajectory_parameter(name, 'min_separation') for name in team.robots)
    median = f'{np.median(ratios):.2f}' if ratios else 'n/a'
    print(f'targets: SUCCEEDED {len(reached)} of {len(goals)} (all); of those within '
          f'{1e3 * TARGET_POSITION:.0f} mm and {TARGET_HEADING} rad '
          f'{sum(e <= TARGET_POSITION and h <= TARGET_HEADING for e, h in reached)}; '
          f'time to goal / bound median {median} (<= {TARGET_RATIO}); closest approach '
          f'{closest:.3f} m (>= {TARGET_SEPARATION * separation:.3f} m); replans while moving '
          f'{len(transients)}, worst rise of the error '
          + (f'{max(transients):.2f} px' if transients else 'n/a')
          + f' (<= {TARGET_TRANSIENT} px)')


def _plot(team: Strategy, goals: list[Goal], path: Path) -> None:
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
