"""
A simulated rig free of ROS: robots on the floor under one overhead camera, with faults.

Robots: each is a unicycle (eq 2) under its last command ``(v, omega)``, clipped to
``|v| <= drive_max_linear_velocity`` (m/s) and ``|omega| <= drive_max_angular_velocity``
(rad/s) and integrated exactly by :func:`~visual_tracking.core.robot.integrate_unicycle`
(constant inputs give a circular arc). A command older than ``cmd_timeout`` s stops the
robot at that very instant, as diff_drive_controller does. Robots pass through each other:
there are no collisions, and where two markers overlap in the image the later robot's is drawn
on top.

Camera: frames are captured at ``t_k = t_0 + k / camera_rate`` (s), all robots at once,
through the TRUE homography ``H``. A capture's truth is every robot's floor pose and image
point ``H (x, y)`` (px; None when the robot is behind the camera). A frame arrives
``camera_latency + latency_jitter * U(-1, 1)`` s after its capture, stamped with the capture
time, and holds the image of all markers (with a renderer) and, when measuring, each robot's
direct marker measurement ``H (x, y) + n`` with ``n ~ N(0, marker_noise_variance I)`` (px),
plus its image heading with ``N(0, heading_noise_variance)`` (rad) noise when that is given.

Faults (:class:`FrameFaults`): a frame is lost with ``drop_probability`` and throughout the
marker loss ``[loss_start, loss_start + loss_duration)``; a measurement is moved
``outlier_size`` px in a random direction with ``outlier_probability``, or gets a NaN
coordinate with ``nan_probability``; a frame shows up again 0.25 s later stamped 0.2 s
earlier (out of order) with ``reorder_probability``, or 0.01 s later unchanged (a duplicate)
with ``duplicate_probability``. Frames on their way wait in a heap ordered by arrival, then
by capture.

sim_robot_node publishes this rig, and :mod:`visual_tracking.sim.live` runs the supervisor on
it with one measured robot (the fault tests), so both exercise the same code.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import heapq
import math
from typing import NamedTuple, Optional, Sequence

import numpy as np

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.robot import integrate_unicycle
from visual_tracking.core.settings import setting
from visual_tracking.sim.simulator import true_image_heading
from visual_tracking.vision.render import DiscMarker, Marker, SceneRenderer

#: Two instants closer than this (s) are one: float sums of steps miss a frame time by ulps.
SAME_INSTANT = 1e-12
#: An out-of-order frame: re-delivered this much later (s), stamped this much earlier (s).
_REORDER_DELAY, _REORDER_AGE = 0.25, 0.2
#: A duplicated frame arrives this much after the original (s).
_DUPLICATE_DELAY = 0.01


@dataclass(frozen=True)
class RobotSetup:
    """One robot: its name, start pose ``(x m, y m, phi rad)`` and the marker it carries."""

    name: str
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    marker: Marker = DiscMarker()


@dataclass(frozen=True)
class DriveLimits:
    """What the robots' drives do with a command: speed limits and the command timeout."""

    cmd_timeout: float = setting(0.5, 'robot stops when cmd_vel is older than this', 's',
                                 1e-3, 60.0)
    #: The drive's own clip, named apart from controller_node's command limits
    #: (``max_linear_velocity``), which a shared parameter file section gives the controller.
    drive_max_linear_velocity: float = setting(2.0, 'robot speed limit', 'm/s', 1e-3, 100.0)
    drive_max_angular_velocity: float = setting(20.0, 'robot turn-rate limit', 'rad/s', 1e-3,
                                                1000.0)

    def clip(self, linear: float, angular: float) -> tuple[float, float]:
        """Return ``(v, omega)`` clipped to the speed limits (m/s, rad/s)."""
        return (min(max(linear, -self.drive_max_linear_velocity), self.drive_max_linear_velocity),
                min(max(angular, -self.drive_max_angular_velocity),
                    self.drive_max_angular_velocity))


#: An ideal drive: every command held until the next, at any speed (the supervised loop).
UNLIMITED_DRIVE = DriveLimits(math.inf, math.inf, math.inf)


@dataclass(frozen=True)
class CameraSettings:
    """The camera's frame rate and latency, and the noise of direct marker measurements."""

    camera_rate: float = setting(30.0, 'frames per second', 'Hz', 0.1, 1000.0,
                                 read_only=True)
    camera_latency: float = setting(0.2, 'capture-to-publication delay', 's', 0.0, 10.0)
    marker_noise_variance: float = setting(2.0, 'noise of the direct marker_pose', 'px^2', 0.0,
                                           1e6)
    #: Noise of a measured image heading (rad^2); None: no heading is measured.
    heading_noise_variance: Optional[float] = None


@dataclass(frozen=True)
class FrameFaults:
    """What goes wrong with the frames (probabilities per frame, sizes in px, times in s)."""

    drop_probability: float = setting(0.0, 'chance that a frame is lost', '', 0.0, 1.0)
    outlier_probability: float = 0.0
    outlier_size: float = 50.0
    loss_start: float = math.inf
    loss_duration: float = 0.0
    latency_jitter: float = 0.0
    nan_probability: float = 0.0
    reorder_probability: float = 0.0
    duplicate_probability: float = 0.0


@dataclass(frozen=True)
class Measurement:
    """A direct marker measurement: image point (px) and heading (rad, or None), variances."""

    position: tuple[float, float]
    position_variance: float
    heading: Optional[float] = None
    heading_variance: float = 0.0


@dataclass(frozen=True)
class Capture:
    """The truth at a capture: time (s), floor poses (m, m, rad), image points (px or None)."""

    stamp: float
    poses: tuple[np.ndarray, ...]
    image_points: tuple[Optional[tuple[float, float]], ...]


@dataclass(frozen=True)
class Frame:
    """
    A delivered frame: capture stamp and arrival (s), image, measurements per robot.

    ``image`` is None without a renderer; ``measurements`` is empty unless the rig measures,
    and holds None for a robot behind the camera.
    """

    stamp: float
    arrival: float
    image: Optional[np.ndarray]
    measurements: tuple[Optional[Measurement], ...]


class Advance(NamedTuple):
    """What one :meth:`SimulatedRig.advance` produced: captures, and frames that arrived."""

    captures: list[Capture]
    frames: list[Frame]


class SimulatedRobot:
    """One robot's state: floor pose (m, m, rad), last command (m/s, rad/s) and its time."""

    def __init__(self, setup: RobotSetup) -> None:
        self.setup = setup
        self.pose = np.array(setup.initial_pose, dtype=float)
        self.command = (0.0, 0.0)
        self.command_time: Optional[float] = None

    def drive(self, start: float, end: float, limits: DriveLimits) -> None:
        """Integrate from ``start`` to ``end`` (s); the command lapses ``cmd_timeout`` s old."""
        if self.command_time is None:
            return
        until = min(end, self.command_time + limits.cmd_timeout)
        if until > start:
            # A new array each time: captures keep the poses they were given.
            self.pose = integrate_unicycle(self.pose, *limits.clip(*self.command),
                                           until - start)


class SimulatedRig:
    """
    Robots under one camera on simulated time: commands in, captures and frames out.

    ``camera`` is the TRUE camera. With a ``renderer`` every frame holds the image of all
    markers; with ``measure`` it holds each robot's direct measurement. ``camera_settings``,
    ``faults`` and ``limits`` may be replaced between calls; they act from the next capture
    (a frame on its way keeps its arrival) or the next step. ``rng`` draws noise and faults
    (None: seeded with 0, so runs repeat); the renderer has its own. Time starts at
    ``start_time`` (s) with a capture.
    """

    def __init__(self, camera: GroundPlaneCamera, robots: Sequence[RobotSetup],
                 renderer: Optional[SceneRenderer] = None, measure: bool = False,
                 camera_settings: CameraSettings = CameraSettings(),
                 faults: FrameFaults = FrameFaults(), limits: DriveLimits = DriveLimits(),
                 rng: Optional[np.random.Generator] = None, start_time: float = 0.0) -> None:
        if not robots:
            raise ValueError('a rig needs at least one robot')
        self.camera = camera
        self.robots = tuple(SimulatedRobot(setup) for setup in robots)
        self.renderer = renderer
        self.measure = measure
        self.camera_settings = camera_settings
        self.faults = faults
        self.limits = limits
        self.rng = np.random.default_rng(0) if rng is None else rng
        self.time = float(start_time)
        self._next_capture = self.time
        self._deliveries: list[tuple[float, int, Frame]] = []
        self._sequence = 0

    @property
    def next_capture(self) -> float:
        """Return the time (s) of the next capture."""
        return self._next_capture

    @property
    def next_arrival(self) -> float:
        """Return the arrival time (s) of the next frame on its way; inf if there is none."""
        return self._deliveries[0][0] if self._deliveries else math.inf

    def image_point(self, pose: np.ndarray) -> Optional[tuple[float, float]]:
        """Return where the camera sees floor pose ``pose`` (px), or None behind it."""
        try:
            return self.camera.project_point(pose[0], pose[1])
        except HomographyError:
            return None

    def command(self, robot: int, linear: float, angular: float) -> bool:
        """
        Give robot number ``robot`` the command ``(v, omega)`` (m/s, rad/s) from now on.

        A non-finite command is refused (False) and stops the robot: never integrate NaN.
        """
        target = self.robots[robot]
        if not (math.isfinite(linear) and math.isfinite(angular)):
            target.command = (0.0, 0.0)
            return False
        target.command = (float(linear), float(angular))
        target.command_time = self.time
        return True

    def advance(self, duration: float) -> Advance:
        """
        Advance time by ``duration`` s: drive, capture every frame due, deliver those arrived.

        Frames due at the end of the step are captured in it; frames arrive in order of
        arrival, then of capture.
        """
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ValueError(f'duration must be finite and >= 0 s, got {duration!r}')
        end = self.time + duration
        captures = []
        while self._next_capture <= end + SAME_INSTANT:
            self._drive(min(self._next_capture, end))
            captures.append(self._capture())
            self._next_capture += 1.0 / self.camera_settings.camera_rate
        self._drive(end)
        frames = []
        while self._deliveries and self._deliveries[0][0] <= end + SAME_INSTANT:
            frames.append(heapq.heappop(self._deliveries)[2])
        return Advance(captures, frames)

    def _drive(self, until: float) -> None:
        if until > self.time:
            for robot in self.robots:
                robot.drive(self.time, until, self.limits)
            self.time = until

    def _capture(self) -> Capture:
        """Record the truth now; send the frame on its way unless it is lost."""
        stamp = self.time
        points = tuple(self.image_point(robot.pose) for robot in self.robots)
        capture = Capture(stamp, tuple(robot.pose for robot in self.robots), points)
        faults, rng = self.faults, self.rng
        in_loss = faults.loss_start <= stamp < faults.loss_start + faults.loss_duration
        if in_loss or rng.random() < faults.drop_probability:
            return capture
        measurements = (tuple(self._measure(robot, point)
                              for robot, point in zip(self.robots, points))
                        if self.measure else ())
        image = None
        if self.renderer is not None:
            image = self.renderer.render_scene(
                [(robot.pose, robot.setup.marker) for robot in self.robots]).image
        arrival = (stamp + self.camera_settings.camera_latency
                   + faults.latency_jitter * rng.uniform(-1.0, 1.0))
        frame = Frame(stamp, arrival, image, measurements)
        self._send(frame)
        if rng.random() < faults.reorder_probability:
            # An old frame shows up again, late: a user must drop it as out of order.
            self._send(replace(frame, stamp=stamp - _REORDER_AGE,
                               arrival=arrival + _REORDER_DELAY))
        if rng.random() < faults.duplicate_probability:
            self._send(replace(frame, arrival=arrival + _DUPLICATE_DELAY))
        return capture

    def _measure(self, robot: SimulatedRobot,
                 point: Optional[tuple[float, float]]) -> Optional[Measurement]:
        """Measure one robot's marker: the true image point plus noise and faults."""
        if point is None:
            return None
        settings, faults, rng = self.camera_settings, self.faults, self.rng
        position = np.array(point) + math.sqrt(settings.marker_noise_variance) * (
            rng.standard_normal(2))
        if rng.random() < faults.outlier_probability:
            angle = rng.uniform(0.0, 2.0 * math.pi)
            position += faults.outlier_size * np.array([math.cos(angle), math.sin(angle)])
        if rng.random() < faults.nan_probability:
            position[rng.integers(2)] = math.nan
        heading_variance = settings.heading_noise_variance
        if heading_variance is None:
            return Measurement((float(position[0]), float(position[1])),
                               settings.marker_noise_variance)
        heading = (true_image_heading(self.camera, robot.pose)
                   + math.sqrt(heading_variance) * rng.standard_normal())
        return Measurement((float(position[0]), float(position[1])),
                           settings.marker_noise_variance, heading, heading_variance)

    def _send(self, frame: Frame) -> None:
        heapq.heappush(self._deliveries, (frame.arrival, self._sequence, frame))
        self._sequence += 1
