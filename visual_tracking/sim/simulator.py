"""
Closed loop of Fig. 2 in discrete time: true robot, true camera, noisy delayed measurements.

The controller sees only ``z(k) = H_true(q(k)) + n(k)``, delivered ``delay_steps`` samples
late, and may believe a homography other than the true one (Table 1). With
``heading_noise_variance`` the camera also measures the marker's image heading, as a
two-colour or ArUco marker does. The robot's command limits are the controller's too, as a
node knows its ``max_*`` parameters, and the controller rejoins the reference by the rules of
:mod:`visual_tracking.core.rejoin` when the error is large. Metrics compare the *true*
(noise-free) image position with the reference at the sample instants, and use the commands
actually sent to the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visual_tracking.core.bezier import Reference
from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.controller import ControllerConfig, VisualServoController
from visual_tracking.core.limits import CommandLimits, UNLIMITED
from visual_tracking.core.metrics import paper_metrics
from visual_tracking.core.reanchor import Screening
from visual_tracking.core.rejoin import RejoinConfig, RejoinTrigger
from visual_tracking.core.robot import integrate_unicycle
from visual_tracking.core.supervisor import reanchor_rule, SafetyConfig


class SimulationError(RuntimeError):
    """The closed loop left the conditions it can be simulated in (robot out of view)."""


def true_image_point(camera: GroundPlaneCamera, pose: np.ndarray,
                     time: float) -> tuple[float, float]:
    """Image point (px) where the true camera sees the robot; SimulationError if out of view."""
    try:
        return camera.project_point(pose[0], pose[1])
    except HomographyError:
        raise SimulationError(f'the robot left the camera view at t = {time:.2f} s '
                              f'(floor pose {np.round(pose, 3).tolist()})') from None


@dataclass(frozen=True)
class Experiment:
    """One closed-loop experiment: everything but the random seed."""

    reference: Reference
    true_camera: GroundPlaneCamera
    initial_pose: tuple[float, float, float]
    controller: ControllerConfig = ControllerConfig()
    controller_camera: GroundPlaneCamera | None = None
    noise_variance: float = 2.0
    delay_steps: int = 2
    duration: float | None = None
    limits: CommandLimits = UNLIMITED
    heading_noise_variance: float | None = None
    rejoin: RejoinConfig = RejoinConfig()

    @property
    def sample_count(self) -> int:
        """Count the samples ``k = 0..K-1``: the duration (default: the reference's) over Ts."""
        duration = self.reference.duration if self.duration is None else self.duration
        return int(round(duration / self.controller.sample_time))


@dataclass(frozen=True)
class SimulationResult:
    """Time series of one run, sample ``k`` in row ``k``, and the paper's metrics."""

    time: np.ndarray
    reference: np.ndarray
    true_image: np.ndarray
    measured_image: np.ndarray
    estimated_image: np.ndarray
    pose: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    image_acceleration: np.ndarray
    metrics: dict[str, float]


def true_image_heading(camera: GroundPlaneCamera, pose: np.ndarray) -> float:
    """Image heading (rad, ``atan2(dv, du)``) of the robot's forward axis: ``F [cos, sin]``."""
    u, v = camera.project_point(pose[0], pose[1])
    direction = camera.jacobian(np.array([u, v])) @ np.array([np.cos(pose[2]), np.sin(pose[2])])
    return float(np.arctan2(direction[1], direction[0]))


def simulate(experiment: Experiment, rng: np.random.Generator) -> SimulationResult:
    """
    Run ``experiment`` once with measurement noise drawn from ``rng``.

    Before the start the robot rests at ``initial_pose`` and is seen, so the controller
    starts from a (noisy) measurement of it; afterwards the measurement of sample ``k``
    reaches the controller at sample ``k + delay_steps``. A start farther than
    ``rejoin.distance`` from the reference starts at rest with a transition, if one is feasible
    within the limits, and otherwise moving, as a start near it does.
    """
    ts = experiment.controller.sample_time
    count = experiment.sample_count
    camera = experiment.controller_camera or experiment.true_camera
    controller = VisualServoController(camera, experiment.reference, experiment.controller,
                                       experiment.limits)
    trigger = RejoinTrigger(experiment.rejoin)
    # No gating here (the paper's experiment uses every measurement), but the estimate is
    # re-anchored on a consistent run of disagreeing ones, as in the supervised loop.
    screen = reanchor_rule(SafetyConfig())
    deviation = np.sqrt(experiment.noise_variance)
    noise = (deviation * rng.standard_normal((count, 2))).tolist()
    heading_variance = experiment.heading_noise_variance
    heading_noise = (None if heading_variance is None
                     else (np.sqrt(heading_variance) * rng.standard_normal(count)).tolist())
    pose = np.array(experiment.initial_pose, dtype=float)
    delay = experiment.delay_steps
    # Per-sample rows as lists: element writes into numpy arrays cost more than the step.
    poses, true_image, measured, headings, rows = [], [], [], [], []
    for k in range(count):
        poses.append(pose)
        u, v = true_image_point(experiment.true_camera, pose, k * ts)
        true_image.append((u, v))
        measured.append((u + noise[k][0], v + noise[k][1]))
        if heading_noise is not None:
            headings.append(true_image_heading(experiment.true_camera, pose) + heading_noise[k])
        if k == 0:
            far = trigger.far_from(experiment.reference, 0.0, measured[0])
            heading = (camera.floor_heading(measured[0], headings[0]) if headings else None)
            controller.start(np.array(measured[0]), sample=0, heading=heading, at_rest=far)
            if far:
                trigger.mark(0.0)
                if controller.rejoin(0, experiment.rejoin) is None:
                    # Nothing to bring it up to speed (an unlimited robot needs no transition):
                    # start moving, as the paper's experiment does.
                    controller.start(np.array(measured[0]), sample=0, heading=heading)
        elif k - delay >= 1:
            measurement = measured[k - delay]
            screening = screen.screen(controller, (k - delay) * ts, measurement)
            if screening is not Screening.RE_ANCHORED:
                controller.correct(k - delay, measurement)
            if headings:
                controller.observe_heading(measured[k - delay], headings[k - delay],
                                           (k - delay) * ts, heading_variance,
                                           experiment.noise_variance)
            if trigger.due(k * ts, controller.tracking_error(k)):
                controller.rejoin(k, experiment.rejoin)
        decision = controller.step(k)
        rows.append((decision.linear_velocity, decision.angular_velocity,
                     *decision.estimated_position, *decision.image_acceleration))
        pose = integrate_unicycle(pose, decision.linear_velocity, decision.angular_velocity, ts)
    table = np.array(rows)
    commands, estimated, accelerations = table[:, 0:2], table[:, 2:4], table[:, 4:6]
    # The reference itself, not a transition the controller tracked on the way to it.
    reference, _, _ = experiment.reference.evaluate(np.arange(count) * ts)
    true_image, measured, poses = np.array(true_image), np.array(measured), np.array(poses)
    metrics = paper_metrics(reference[1:], true_image[1:], commands[:, 0], commands[:, 1])
    return SimulationResult(np.arange(count) * ts, reference, true_image, measured, estimated,
                            poses, commands[:, 0], commands[:, 1], accelerations, metrics)
