"""
``vt-bench-latency``: time from an image's capture stamp to the ``cmd_vel`` it leads to.

Real nodes in one process, talking over DDS: a source publishes 640x480 frames of the
robot moving along the reference (rendered as the simulated rig renders them), stamped
when they are made; ``camera_node`` detects the marker and publishes ``marker_pose``;
``controller_node`` runs its control step as soon as a measurement arrives (the timer
normally adds up to one sample time of waiting, reported separately); a probe receives
``cmd_vel``. Per frame: stamp -> ``cmd_vel`` received, median and 99th percentile. Every
other frame skips the raw image on DDS and is handed to ``camera_node`` as a frame it
captured itself, which is what it does with a local camera (``source:=0``).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import time
from typing import Sequence

from geometry_msgs.msg import Twist
import numpy as np

from visual_tracking.paths import config_file


def _frames(count: int, rate: float):
    """Yield ``(time_s, image)`` of the robot following the paper scenario's reference."""
    from visual_tracking.sim.scenario import load_scenario
    from visual_tracking.vision.render import DiscMarker, SceneRenderer
    experiment = load_scenario(config_file('paper_scenario.yaml')).experiment
    camera = experiment.true_camera
    renderer = SceneRenderer(camera.homography, (640, 480), blur_sigma_px=0.7,
                             noise_sigma=2.0)
    times = np.arange(count) / rate
    positions, velocities, _ = experiment.reference.evaluate(times)
    for time_s, position, velocity in zip(times, positions, velocities):
        floor = camera.back_project(position)
        heading = float(camera.heading(position, velocity))
        yield time_s, renderer.render([floor[0], floor[1], heading], DiscMarker()).image


def main(argv: Sequence[str] | None = None) -> int:
    """Print latency figures; ``--json OUT`` writes them."""
    parser = argparse.ArgumentParser(prog='vt-bench-latency',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--frames', type=int, default=300)
    parser.add_argument('--rate', type=float, default=20.0, help='frames per second')
    parser.add_argument('--json', metavar='OUT')
    args = parser.parse_args(argv)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    os.environ.setdefault('ROS_DOMAIN_ID', '97')
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image

    from visual_tracking.nodes.camera_node import CameraNode
    from visual_tracking.nodes.controller_node import ControllerNode
    from visual_tracking.nodes.messages import (image_message, reference_message,
                                                seconds_to_stamp)

    class ImmediateController(ControllerNode):
        """The controller node with its control step run on each measurement."""

        def _on_marker(self, message) -> None:
            super()._on_marker(message)
            self._on_tick()

    rig = ['--ros-args', '--params-file', str(config_file('sim_rig.yaml')),
           '-p', 'use_sim_time:=false']
    context = Context()
    rclpy.init(context=context)
    camera = CameraNode(context=context, cli_args=rig)
    controller = ImmediateController(context=context, cli_args=rig)
    source = rclpy.create_node('latency_source', context=context)
    images = source.create_publisher(Image, 'image_raw', 5)
    received: list[float] = []
    source.create_subscription(Twist, 'cmd_vel', lambda _: received.append(time.perf_counter()),
                               10)
    executor = SingleThreadedExecutor(context=context)
    for node in (camera, controller, source):
        executor.add_node(node)

    def clock_now() -> float:
        return source.get_clock().now().nanoseconds * 1e-9

    from visual_tracking.sim.scenario import load_scenario
    reference = load_scenario(config_file('paper_scenario.yaml')).experiment.reference
    start = clock_now() + 0.5
    knots = np.arange(0.0, reference.duration + 1e-9, 0.05)
    controller._on_reference(reference_message(reference, knots, seconds_to_stamp(start),
                                               'camera'))
    over_dds, local_camera, in_process = [], [], []
    pipeline = camera.pipeline
    for index, (offset, image) in enumerate(_frames(args.frames, args.rate)):
        while clock_now() < start + offset:
            executor.spin_once(timeout_sec=0.001)
        before = len(received)
        stamp_wall, stamp = time.perf_counter(), seconds_to_stamp(clock_now())
        if index % 2 == 0:
            images.publish(image_message(image, stamp, 'camera'))
            latencies = over_dds
        else:
            # What camera_node does with a frame it captured itself (source:=0).
            camera._process(image, stamp)
            latencies = local_camera
        deadline = stamp_wall + 0.5
        while len(received) == before and time.perf_counter() < deadline:
            executor.spin_once(timeout_sec=0.005)
        if len(received) > before and index >= 10:
            latencies.append(received[before] - stamp_wall)
        begin = time.perf_counter()
        pipeline.process(image)
        in_process.append(time.perf_counter() - begin)
    executor.shutdown()
    for node in (camera, controller, source):
        node.destroy_node()
    context.try_shutdown()
    if not over_dds or not local_camera:
        print('vt-bench-latency: no cmd_vel was received')
        return 1
    figures = {'frames': len(over_dds) + len(local_camera),
               'timer_wait_up_to_ms': controller.parameters['sample_time'] * 1e3}
    for name, values, label in (
            ('image_raw_over_dds', over_dds, 'image_raw over DDS -> camera_node'),
            ('local_camera', local_camera, 'frame captured in camera_node (source:=0)'),
            ('detection_alone', in_process, 'detection alone, in the capturing process')):
        median, p99 = np.median(values) * 1e3, np.percentile(values, 99) * 1e3
        figures[f'{name}_median_ms'], figures[f'{name}_p99_ms'] = float(median), float(p99)
        print(f'{label}: median {median:.2f} ms, p99 {p99:.2f} ms over {len(values)} frames')
    print('(the first two: capture stamp -> cmd_vel received, through camera_node and '
          'controller_node with the control step run on arrival; add up to '
          f"{figures['timer_wait_up_to_ms']:.0f} ms of waiting for the controller's timer)")
    print(json.dumps(figures))
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0
