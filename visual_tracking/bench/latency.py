"""
``vt-bench-latency``: time from an image's capture stamp to the ``cmd_vel`` it leads to.

The shipped nodes in one process, talking over DDS, configured only through their
parameters: a source publishes 640x480 frames (``--size``: the paper scenario's camera and
reference scaled to another image size) of the robot moving along the reference
(rendered as the simulated rig renders them) at ``--rate``, stamped when they are made, and
the reference on ``reference`` (latched) as trajectory_node does; ``camera_node`` detects the
marker and publishes ``marker_pose``; ``controller_node`` runs with ``sample_time`` = the frame
period, once with ``control_trigger: measurement`` (a step on each marker_pose) and once with
``control_trigger: timer`` (a step every sample: the wait for the timer is part of the
figure). A probe receives ``cmd_vel``. Per mode: capture stamp -> the first ``cmd_vel``
received after the controller took the frame, median and 95th percentile, and the
controller's own image age at command. Every other frame skips the raw image on DDS and is
handed to ``camera_node.process_frame``, which is what the node does with a frame it captured
itself (``source:=0``).
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Sequence

from geometry_msgs.msg import TwistStamped
import numpy as np

from visual_tracking.bench.report import add_json_option, report
from visual_tracking.paths import config_file


#: The paper scenario's image size (px): ``--size`` scales its camera and reference to another.
SCENARIO_SIZE = (640, 480)


class ScaledReference:
    """The paper scenario's image reference seen by a camera with ``scale`` times the pixels."""

    def __init__(self, reference, scale: np.ndarray) -> None:
        self.reference, self.scale, self.duration = reference, scale, reference.duration

    def evaluate(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (px), velocity (px/s), acceleration (px/s^2), each scaled per axis."""
        return tuple(values * self.scale for values in self.reference.evaluate(times))


def _scenario(size: tuple[int, int]):
    """Return the floor -> image homography and the image reference at image ``size``."""
    from visual_tracking.sim.scenario import load_scenario
    experiment = load_scenario(config_file('paper_scenario.yaml')).experiment
    scale = np.array(size, dtype=float) / SCENARIO_SIZE
    return (np.diag([*scale, 1.0]) @ experiment.true_camera.homography,
            ScaledReference(experiment.reference, scale))


def _frames(count: int, rate: float, size: tuple[int, int]):
    """Yield ``(time_s, image)`` of the robot following the paper scenario's reference."""
    from visual_tracking.core.camera import GroundPlaneCamera
    from visual_tracking.vision.render import DiscMarker, SceneRenderer
    homography, reference = _scenario(size)
    camera = GroundPlaneCamera(homography)
    renderer = SceneRenderer(homography, size, blur_sigma_px=0.7, noise_sigma=2.0)
    times = np.arange(count) / rate
    positions, velocities, _ = reference.evaluate(times)
    for time_s, position, velocity in zip(times, positions, velocities):
        floor = camera.back_project(position)
        heading = float(camera.heading(position, velocity))
        yield time_s, renderer.render([floor[0], floor[1], heading], DiscMarker()).image


def _run(trigger: str, frames: int, rate: float, size: tuple[int, int]) -> dict:
    """Run the nodes with ``control_trigger: trigger``; latencies (s) by path, image ages."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from visual_tracking.nodes.camera_node import CameraNode
    from visual_tracking.nodes.controller_node import ControllerNode, LATCHED
    from visual_tracking.nodes.image_messages import image_message
    from visual_tracking.nodes.messages import (reference_message,
                                                seconds_to_stamp)

    homography, reference = _scenario(size)
    rig = ['--ros-args', '--params-file', str(config_file('sim_rig.yaml'))]
    # Overrides, not -p: the rig file's own values for a node win over -p.
    wall_clock = [Parameter('use_sim_time', value=False),
                  Parameter('homography', value=homography.ravel().tolist())]
    context = Context()
    rclpy.init(context=context)
    camera = CameraNode(context=context, cli_args=rig, parameter_overrides=wall_clock)
    controller = ControllerNode(context=context, cli_args=rig, parameter_overrides=wall_clock + [
        Parameter('sample_time', value=1.0 / rate), Parameter('control_trigger', value=trigger)])
    source = rclpy.create_node('latency_source', context=context)
    images = source.create_publisher(Image, 'image_raw', 5)
    references = source.create_publisher(MultiDOFJointTrajectory, 'reference', LATCHED)
    received: list[float] = []
    source.create_subscription(TwistStamped, 'cmd_vel',
                               lambda _: received.append(time.perf_counter()), 10)
    executor = SingleThreadedExecutor(context=context)
    for node in (camera, controller, source):
        executor.add_node(node)

    def clock_now() -> float:
        return source.get_clock().now().nanoseconds * 1e-9

    start = clock_now() + 0.5
    knots = np.arange(0.0, reference.duration + 1e-9, 0.05)
    references.publish(reference_message(reference, knots, seconds_to_stamp(start), 'camera'))
    latencies: dict[str, list[float]] = {'image_raw_over_dds': [], 'local_camera': []}
    detection: list[float] = []
    for index, (offset, image) in enumerate(_frames(frames, rate, size)):
        while clock_now() < start + offset:
            executor.spin_once(timeout_sec=0.001)
        stamp_wall, stamp = time.perf_counter(), seconds_to_stamp(clock_now())
        taken = controller.timing.commands
        if index % 2 == 0:
            images.publish(image_message(image, stamp, 'camera'))
            path = 'image_raw_over_dds'
        else:
            camera.process_frame(image, stamp)
            path = 'local_camera'
        # The frame is taken when the controller commands from it (its image age is then at
        # most the time since the stamp); that command is the next cmd_vel the probe receives,
        # as the probe's callback runs in a later spin of the same executor.
        deadline = stamp_wall + 0.5
        before = None
        while time.perf_counter() < deadline:
            executor.spin_once(timeout_sec=0.001)
            timing = controller.timing
            if before is None and timing.commands > taken and (
                    timing.latest_age <= time.perf_counter() - stamp_wall + 1e-3):
                before = len(received)
            if before is not None and len(received) > before:
                if index >= 10:
                    latencies[path].append(received[before] - stamp_wall)
                break
        begin = time.perf_counter()
        camera.pipeline.process(image)
        detection.append(time.perf_counter() - begin)
    ages = list(controller.timing.image_ages)  # the last ones: the run has settled
    executor.shutdown()
    for node in (camera, controller, source):
        node.destroy_node()
    context.try_shutdown()
    return {**latencies, 'image_age_at_command': ages, 'detection_alone': detection}


def main(argv: Sequence[str] | None = None) -> int:
    """Print latency figures for both trigger modes; ``--json OUT`` writes them."""
    parser = argparse.ArgumentParser(prog='vt-bench-latency',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--frames', type=int, default=300)
    parser.add_argument('--rate', type=float, default=20.0, help='frames per second')
    parser.add_argument('--size', default='640x480', help='image size WIDTHxHEIGHT (px); '
                        "the paper scenario's camera and reference are scaled to it")
    add_json_option(parser)
    args = parser.parse_args(argv)
    size = tuple(int(side) for side in args.size.lower().split('x'))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    os.environ.setdefault('ROS_DOMAIN_ID', '97')
    figures: dict[str, float] = {'frames': args.frames, 'rate_hz': args.rate,
                                 'width': size[0], 'height': size[1]}
    for trigger in ('measurement', 'timer'):
        results = _run(trigger, args.frames, args.rate, size)
        if not results['image_raw_over_dds'] or not results['local_camera']:
            print(f'vt-bench-latency: no cmd_vel was received ({trigger} mode)')
            return 1
        for name, values in results.items():
            if name == 'detection_alone' and trigger == 'timer':
                continue
            median, p95 = np.median(values) * 1e3, np.percentile(values, 95) * 1e3
            key = name if name == 'detection_alone' else f'{trigger}_{name}'
            figures[f'{key}_median_ms'], figures[f'{key}_p95_ms'] = float(median), float(p95)
            print(f'{key.replace("_", " ")}: median {median:.2f} ms, p95 {p95:.2f} ms '
                  f'over {len(values)}')
    print('(capture stamp -> cmd_vel received through camera_node and controller_node as '
          'shipped; timer mode includes the wait for the control timer)')
    return report('vt-bench-latency', figures, args.json)
