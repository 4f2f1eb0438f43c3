"""
``vt-bench-goals``: what planning a goal costs, and how long the plans take to drive.

On the simulated rig's camera (config/sim_rig.yaml, 640 x 480 px) with the default command
limits and planner settings, seeded random requests inside the view:

* **planning time** of a path of 5 waypoints to a goal, from rest and from a running
  reference (a replan while moving); the issue's target is 20 ms, since planning sits
  between a game decision and the robot's reaction;
* **time to goal**: each single goal's planned duration against the time-optimal
  straight-line drive at the same ``limit_fraction`` (accelerate, cruise, brake along the
  straight line from start to goal), which no plan can beat;
* **replans while moving**: a single goal planned from a running reference (a plan from
  rest to a random pose, 40 % of the way along): the same ratio (the bound from rest, the
  start's speed left out), refusals, and what planning one costs. Drawn from their own
  generator, so the figures above do not change with them.

Figures are medians (and the worst), because single timings on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Optional, Sequence

import numpy as np

from visual_tracking.bench.report import add_json_option, report
from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.goal_planner import (floor_state, FloorState, GoalPlanner,
                                               GoalRefused, PlannerConfig, PoseTarget,
                                               straight_line_time)
from visual_tracking.core.limits import CommandLimits
from visual_tracking.parameter_files import file_parameters
from visual_tracking.paths import config_file

IMAGE_SIZE = (640, 480)


def rig_camera() -> GroundPlaneCamera:
    """Return the camera trajectory_node believes on config/sim_rig.yaml (the soccer rig's too)."""
    values = file_parameters([config_file('sim_rig.yaml')], '/trajectory_node')['homography']
    return GroundPlaneCamera(np.reshape(values, (3, 3)))


def random_pose(rng: np.random.Generator, planner: GoalPlanner) -> PoseTarget:
    """Return a pose in view (with the margin), with a random heading."""
    while True:
        point = rng.uniform((-0.9, 0.1), (0.9, 1.6))
        if planner.in_view(point):
            return PoseTarget((float(point[0]), float(point[1])),
                              float(rng.uniform(-math.pi, math.pi)))


def summary(values: Sequence[float], scale: float = 1.0,
            percentiles: Sequence[int] = ()) -> Optional[dict]:
    """Return the median and the worst of ``values`` (times ``scale``), and percentiles."""
    if not values:
        return None
    figures = {'median': float(np.median(values)) * scale, 'max': float(np.max(values)) * scale}
    figures.update({f'p{q}': float(np.percentile(values, q)) * scale for q in percentiles})
    return figures


def moving_replans(planner: GoalPlanner, requests: int, seed: int) -> dict:
    """Plan single goals from running references; return the figures of the replans."""
    rng = np.random.default_rng([seed, 1])
    limits, fraction = planner.limits, planner.config.limit_fraction
    ratios, costs, refused = [], [], 0
    for _ in range(requests):
        start, first_goal, goal = (random_pose(rng, planner) for _ in range(3))
        try:
            first = planner.plan(FloorState(start.position, heading=start.heading),
                                 [first_goal])
        except GoalRefused:
            continue
        moving = floor_state(planner.camera, first.reference, 0.4 * first.duration,
                             start.heading)
        try:
            began = time.perf_counter()
            replan = planner.plan(moving, [goal])
            costs.append(time.perf_counter() - began)
        except GoalRefused:
            refused += 1
            continue
        ratios.append(replan.duration / straight_line_time(
            math.dist(moving.position, goal.position), fraction * limits.max_linear_velocity,
            fraction * limits.max_linear_acceleration))
    return {'replans': len(costs) + refused, 'refused': refused,
            'duration_over_straight_line_bound': summary(ratios, percentiles=(90,)),
            'planning_ms': summary(costs, 1e3)}


def bench(requests: int, seed: int) -> dict:
    """Run the benchmark; return its figures."""
    rng = np.random.default_rng(seed)
    limits, config = CommandLimits(), PlannerConfig()
    camera = rig_camera()
    planner = GoalPlanner(camera, IMAGE_SIZE, limits, config)
    fraction = config.limit_fraction
    from_rest, while_moving, ratios, refused = [], [], [], 0
    for _ in range(requests):
        start = random_pose(rng, planner)
        state = FloorState(start.position, heading=start.heading)
        path = [PoseTarget(random_pose(rng, planner).position) for _ in range(4)]
        path.append(random_pose(rng, planner))
        goal = random_pose(rng, planner)
        try:
            began = time.perf_counter()
            first = planner.plan(state, path)
            from_rest.append(time.perf_counter() - began)
            moving = floor_state(camera, first.reference, 0.4 * first.duration, start.heading)
            began = time.perf_counter()
            planner.plan(moving, path[2:])
            while_moving.append(time.perf_counter() - began)
        except GoalRefused:
            refused += 1
        # The single goal is timed whatever became of the path: a refused path must not
        # choose which goals the ratio is taken over.
        try:
            single = planner.plan(state, [goal])
        except GoalRefused:
            refused += 1
            continue
        bound = straight_line_time(math.dist(start.position, goal.position),
                                   fraction * limits.max_linear_velocity,
                                   fraction * limits.max_linear_acceleration)
        ratios.append(single.duration / bound)

    return {'requests': requests, 'refused': refused, 'limit_fraction': fraction,
            'plan_5_waypoints_from_rest_ms': summary(from_rest, 1e3),
            'plan_5_waypoints_while_moving_ms': summary(while_moving, 1e3),
            'time_to_goal_over_straight_line_bound': summary(ratios),
            'single_goal_replans_while_moving': moving_replans(planner, requests, seed)}


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``vt-bench-goals [--requests N] [--seed S] [--json OUT]``."""
    parser = argparse.ArgumentParser(prog='vt-bench-goals',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--requests', type=int, default=50, help='random requests (default 50)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    add_json_option(parser)
    options = parser.parse_args(argv)
    if options.requests < 1:
        parser.error('--requests must be >= 1')
    figures = bench(options.requests, options.seed)
    rest, moving = (figures['plan_5_waypoints_from_rest_ms'],
                    figures['plan_5_waypoints_while_moving_ms'])
    ratio = figures['time_to_goal_over_straight_line_bound']
    print(f'{figures["requests"]} requests ({figures["refused"]} plans refused), limit_fraction '
          f'{figures["limit_fraction"]}')
    if rest is not None:
        print(f'planning 5 waypoints from rest:   median {rest["median"]:.1f} ms, '
              f'worst {rest["max"]:.1f} ms (target <= 20 ms)')
        print(f'planning while moving (3 poses):  median {moving["median"]:.1f} ms, '
              f'worst {moving["max"]:.1f} ms')
    if ratio is not None:
        print(f'time to goal / straight-line time-optimal bound: median {ratio["median"]:.2f}, '
              f'worst {ratio["max"]:.2f} (target: median <= 1.5)')
    replans = figures['single_goal_replans_while_moving']
    ratio, cost = replans['duration_over_straight_line_bound'], replans['planning_ms']
    print(f'single goals replanned while moving: {replans["replans"]} '
          f'({replans["refused"]} refused)')
    if ratio is not None:
        print(f'  planned time / straight-line bound: median {ratio["median"]:.2f}, '
              f'p90 {ratio["p90"]:.2f}, worst {ratio["max"]:.2f}')
        print(f'  planning: median {cost["median"]:.1f} ms, worst {cost["max"]:.1f} ms')
    return report('vt-bench-goals', figures, options.json)
