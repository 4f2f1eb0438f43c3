"""
The final approach: at the end of a reference that comes to rest, settle the robot's posture.

The servo loop drives a point (the marker's image position). Where the reference crawls to
rest, its feedback only makes the robot spin: the compensator is singular at ``zeta = 0``
(eq 12), so a few millimetres of position error become a turn on the spot towards them, and
the heading the robot ends with is whatever that turn left. Nav2's rotation shim and its
regulated pure pursuit stop chasing the position there too and turn to the goal yaw. So,
once the reference's floor speed stays below ``heading_speed`` to its end (it *crawls*), the
feedback stops and the posture is settled by moves of their own, each from rest to rest:

* **turn** on the spot to the end heading, and **creep** straight, forwards or backwards, by
  the distance to the end point along it if that is more than ``position_tolerance`` (the
  robot overshoots the end of a plan along its approach, by about the distance its
  estimate lagged it): both sized on the estimate, without a stop between them;
* **settle**: hold still until ``settle_measurements`` frames captured at rest (from the
  first zero command sent) are in (the camera's latency has passed), or from
  ``settle_min_measurements`` on as soon as their means are precise enough (the standard
  errors within half the tolerances: a quiet camera), and take the position
  as the mean of the positions they measured and the heading as the circular mean of their
  headings (a point marker measures none: the heading is the one the turns carried). The
  estimator's position lags the robot to the end of a plan by millimetres and converges at
  rest only over a second: the mean of the frames of a robot known to be at rest has no
  such bias;
* **correct** once, on those means: turn to the end heading if it is more than
  ``heading_tolerance`` off and creep along it if the end point is more than
  ``position_tolerance`` ahead or behind; more than ``SIDEWAYS`` tolerances to the side,
  face the end point, creep there and turn back first. Then **done**: zero (no settle
  after the correction: nothing would be done with what it measured).

Each move is sized when it starts and run open loop on what was commanded (``remaining =
size - Ts sum(command)``), at most ``limit_fraction`` of the rate and acceleration limits,
braking on ``sqrt(2 a remaining)``: the heading measured during a turn is a camera latency
old, and feeding it back would overshoot. A creep goes no faster than ``heading_speed``, so
the compensator keeps carrying the heading rather than reading it from a noisy image
velocity. The end heading is the reference's: the direction of its end deceleration (a goal's
heading is its direction of approach, by construction), so no separate goal message is
needed. After ``timeout`` s the approach only turns to the end heading, if it is off, and is
done: a heading off by a sideways correction's turn, cut short before the turn back, was
left 1.27 rad off (``vt-demo --goals`` seed 7), where a position error is left within
millimetres.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import Enum
import math
from typing import Optional

import numpy as np

from visual_tracking.core.bezier import map_derivatives, Reference
from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.settings import setting

#: Floor accelerations (m/s^2) and speeds (m/s) below this give no direction.
_NO_DIRECTION = 1e-6


@dataclass(frozen=True)
class FinalApproachConfig:
    """How the posture is settled at the end of a reference that comes to rest (m, rad, s)."""

    enabled: bool = setting(True, 'at the end of a reference that comes to rest, stop the '
                            'position feedback and turn to its end heading, creep to its end '
                            'point, hold still')
    position_tolerance: float = setting(0.004, 'creep along the heading if the estimate '
                                        'is farther than this from the end point', 'm',
                                        1e-4, 1.0)
    heading_tolerance: float = setting(0.03, 'turn again if the heading is farther than this '
                                       'from the end heading', 'rad', 1e-4, math.pi)
    limit_fraction: float = setting(1.0, 'fraction of the rate and acceleration limits the '
                                    'turns and creeps use', '', 0.01, 1.0)
    settle_measurements: int = setting(16, 'frames captured at rest that are waited for '
                                       'before the posture is judged', '', 1, 1000)
    settle_min_measurements: int = setting(
        6, 'a settle ends after this many frames (but settle_measurements at most) once the '
        'standard errors of their means are within half of position_tolerance and of '
        'heading_tolerance', '', 2, 1000)
    entry_distance: float = setting(0.02, 'while the reference brakes to its end, the '
                                    'approach begins once the robot is this close to the end '
                                    'point and slower than heading_speed', 'm', 0.0, 1.0)
    timeout: float = setting(4.0, 'this long after it began, the approach only turns to the '
                             'end heading (if it is off) and ends', 's', 0.0, 600.0)


@dataclass(frozen=True)
class ReferenceEnd:
    """Where a reference comes to rest on the floor, and from when it only crawls there."""

    position: tuple[float, float]
    """Floor m."""
    heading: float
    """Floor rad: the direction of approach."""
    crawl_start: float
    """Reference time (s) from which it only crawls to its end (see :func:`reference_end`)."""
    braking_start: float
    """Reference time (s) from which its floor speed only falls, to rest at its end."""


def reference_end(camera: GroundPlaneCamera, reference: Reference, heading_speed: float,
                  sample_time: float) -> Optional[ReferenceEnd]:
    """
    Return how ``reference`` (image) ends, or None if it does not end at rest with a direction.

    It crawls from the time on which its floor speed stays below ``heading_speed`` and it is
    less than ``heading_speed`` times ``sample_time`` from its end point (a plan slowed to
    a crawl to keep clear of another robot still has its way to go). It brakes from the
    time on which its floor speed only falls.

    The end heading is the direction opposite the floor acceleration at the end: a curve
    that stops along a direction decelerates along it (for a BB leg ending at rest
    ``r''(T)`` is along ``p_{b-2} - p_b``), and eq 61 maps it with ``F`` alone where the
    velocity is zero. Without an end acceleration, the direction it moved in last.
    Raises ``ValueError`` where the end is not seen on the floor.
    """
    duration = reference.duration
    times = duration - 0.25 * sample_time * np.arange(int(math.ceil(4.0 * duration
                                                                    / sample_time)) + 1)
    times = np.maximum(times, 0.0)
    position, velocity, acceleration = map_derivatives(camera.inverse, *reference.evaluate(times))
    if math.hypot(*velocity[0]) > _NO_DIRECTION:
        return None
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    moving = np.flatnonzero(speed >= heading_speed)
    away = np.flatnonzero((speed >= heading_speed) | (
        np.hypot(*(position - position[0]).T) > heading_speed * sample_time))
    if math.hypot(*acceleration[0]) > _NO_DIRECTION:
        direction = -acceleration[0]
    elif moving.size:
        direction = velocity[moving[0]]
    else:
        return None
    crawl_start = float(times[away[0] - 1]) if away.size else 0.0
    # times run backwards from the end: the speed rises along them until the braking starts.
    rising = np.flatnonzero(np.diff(speed) < 0.0)
    braking_start = float(times[rising[0]]) if rising.size else 0.0
    return ReferenceEnd((float(position[0, 0]), float(position[0, 1])),
                        math.atan2(direction[1], direction[0]), crawl_start, braking_start)


class RecentHeadings:
    """
    The heading now from the marker's recent measured headings, carried over their latency.

    A measured heading is a camera latency old; the robot has turned since by the turn rate
    it was commanded (held from each command's time to the next). Each of the last
    ``count`` measurements, carried to now that way, is averaged (circular mean), so the
    first turn of the final approach starts from the heading the robot has, not the one it
    had, and without stopping to measure it.
    """

    def __init__(self, count: int) -> None:
        self._headings: deque[tuple[float, float]] = deque(maxlen=count)
        self._turns: deque[tuple[float, float]] = deque()

    def measured(self, stamp: float, floor_heading: float) -> None:
        """Take a heading (rad, floor) measured at ``stamp`` (s, newest last)."""
        self._headings.append((stamp, floor_heading))
        self._forget_turns()

    def commanded(self, time: float, omega: float) -> None:
        """Take the turn rate (rad/s) held from ``time`` (s) on."""
        self._turns.append((time, omega))
        self._forget_turns()

    def _forget_turns(self) -> None:
        """Drop the turns that ended before the oldest heading kept (all, without one)."""
        oldest = self._headings[0][0] if self._headings else math.inf
        while len(self._turns) > 1 and self._turns[1][0] <= oldest:
            self._turns.popleft()

    def heading_at(self, now: float) -> Optional[float]:
        """Return the heading (rad) at ``now`` (s), or None without a measured one."""
        if not self._headings:
            return None
        sines = cosines = 0.0
        for stamp, heading in self._headings:
            turned = 0.0
            ends = [*list(self._turns)[1:], (now, 0.0)]
            for (start, omega), (end, _) in zip(self._turns, ends):
                turned += omega * max(0.0, min(end, now) - max(start, stamp))
            sines += math.sin(heading + turned)
            cosines += math.cos(heading + turned)
        return math.atan2(sines, cosines)


class Phase(str, Enum):
    """What the final approach is doing."""

    TURN = 'turn'
    SETTLE = 'settle'
    CREEP = 'creep'
    DONE = 'done'


#: Rounds of corrections, each planned on the means of a settle, after the moves that begin
#: the approach (planned on the estimate, which lags the robot to the end of its plan). A
#: mean is itself uncertain by millimetres (a frame is 7-11 mm noisy on the floor far from
#: the camera, the mean of 16 about 2-3 mm): further rounds mostly chased that noise
#: (creeps of 5-8 mm, alternating in sign) and ran out the timeout, once mid-turn with the
#: robot 0.9 rad off (issue 18). The last round's moves end the approach without a settle
#: after them: nothing would be done with what it measured.
MAX_CORRECTIONS = 1
#: Sideways of the end point by more than this many position tolerances (8 mm by default),
#: the correction faces it, creeps there and turns back (two more turns); less is left.
SIDEWAYS = 2.0
#: A move is spread over at least this many samples: a command held a little longer or
#: shorter than a sample (the ticks jitter) then costs a part of it, which the next sample
#: takes back (a move counts what was held). Three samples made every move, however small,
#: last 0.3 s: over 32 approaches on the ROS-free rig 1.70 s median against 1.50 s for
#: two, as accurate (one: 1.40 s, with a whole move riding on one tick's timing).
_MOVE_SAMPLES = 2
#: A move is over when less than this fraction of its tolerance is left.
_MOVE_LEFT = 0.1


class _Move:
    """A rest-to-rest move of ``size`` (rad or m), counted on what was commanded."""

    def __init__(self, size: float, rate: float, acceleration: float, tolerance: float,
                 sample_time: float) -> None:
        self.remaining = size
        self.rate = min(rate, abs(size) / (_MOVE_SAMPLES * sample_time))
        self.acceleration = acceleration
        self.tolerance = _MOVE_LEFT * tolerance

    def command(self, sample_time: float) -> float:
        """Return the rate to hold over the next sample."""
        left = abs(self.remaining)
        return math.copysign(min(self.rate, math.sqrt(2.0 * self.acceleration * left),
                                 left / sample_time), self.remaining)

    @property
    def finished(self) -> bool:
        """Whether what is left is within a fraction of the tolerance."""
        return abs(self.remaining) <= self.tolerance


class FinalApproach:
    """
    Settles the posture at ``end`` (see the module doc): one decision per control sample.

    :meth:`observe` takes each measurement used (its capture time, floor position and
    heading or None); :meth:`decide` returns the command ``(v, omega)`` wanted from now on;
    :meth:`sent` is told the command really sent (after the limits) and when. A move counts
    each command over the time it was really held, to the next decision: a tick may come a
    little early or late, or repeat a sample's command.

    Moves are planned in runs from rest to rest: each is sized from the posture the moves
    before it leave (``_pose``: carried open loop, a turn on the spot ends on the heading
    it turned to, a creep moves the position along its heading), so a turn and the creep
    after it need no settle between them.
    """

    def __init__(self, end: ReferenceEnd, config: FinalApproachConfig, limits: CommandLimits,
                 heading_speed: float, now: float) -> None:
        self.end = end
        self.config = config
        self.limits = limits
        self.heading_speed = heading_speed
        self.began = now
        self.phase = Phase.SETTLE
        self._move: Optional[_Move] = None
        self._planned: deque[Phase] = deque()
        self._pose: tuple[tuple[float, float], float] = (end.position, end.heading)
        self._rest_since: Optional[float] = None
        self._headings: list[float] = []
        self._positions: list[tuple[float, float]] = []
        self._sent: Optional[tuple[float, float, float]] = None
        self._turn_to: deque[float] = deque()
        self._overtime = False
        self.corrections = 0
        self.turns = 0
        self.creeps = 0

    @property
    def done(self) -> bool:
        """Whether the posture is settled (or the time is up): hold zero."""
        return self.phase is Phase.DONE

    def observe(self, stamp: float, floor_position: tuple[float, float],
                floor_heading: Optional[float]) -> None:
        """Take a measurement captured at ``stamp`` (s): floor m, and rad if it has a heading."""
        if self._rest_since is None or stamp < self._rest_since:
            return
        self._positions.append(floor_position)
        if floor_heading is not None and math.isfinite(floor_heading):
            self._headings.append(floor_heading)

    def measured_position(self) -> Optional[tuple[float, float]]:
        """Return the mean of the positions measured at rest, or None."""
        if not self._positions:
            return None
        mean = np.mean(self._positions, axis=0)
        return float(mean[0]), float(mean[1])

    def settled_pose(self) -> Optional[tuple[tuple[float, float], Optional[float]]]:
        """
        Return the posture measured at rest (floor m, rad or None), once it is settled.

        The means of the frames of a settle are a better estimate of a robot at rest than
        the filter's, which lags, or a single frame's heading.
        """
        if self.phase not in (Phase.SETTLE, Phase.DONE) or not self._settled():
            return None
        return self.measured_position(), self.measured_heading()

    def _settled(self) -> bool:
        """
        Say whether the frames at rest are enough to judge the posture on their means.

        A correction inherits the error of the means, and up to a tolerance is left
        uncorrected: with the means' standard errors within half the tolerances, a posture
        judged on target is within twice the tolerances (8 mm, 0.06 rad) with a margin of
        three standard errors to the issue's 1 cm and 0.1 rad. A quiet camera gets there in
        a few frames; a noisy one (7-11 mm a frame far from the soccer rig's camera) needs
        all of ``settle_measurements``.
        """
        count = len(self._positions)
        if count >= self.config.settle_measurements:
            return True
        if count < self.config.settle_min_measurements:
            return False
        spread = np.std(self._positions, axis=0, ddof=1)
        if math.hypot(*spread) / math.sqrt(count) > 0.5 * self.config.position_tolerance:
            return False
        if len(self._headings) < 2:
            return True
        mean = self.measured_heading()
        spread = np.std([math.remainder(heading - mean, 2.0 * math.pi)
                         for heading in self._headings], ddof=1)
        return spread / math.sqrt(len(self._headings)) <= 0.5 * self.config.heading_tolerance

    def measured_heading(self) -> Optional[float]:
        """Return the circular mean of the headings measured at rest, or None."""
        if not self._headings:
            return None
        return math.atan2(sum(map(math.sin, self._headings)),
                          sum(map(math.cos, self._headings)))

    def decide(self, now: float, position: tuple[float, float], heading: float,
               command: tuple[float, float], sample_time: float) -> tuple[float, float]:
        """
        Return ``(v, omega)`` for the sample from ``now``; ``command`` is the one held now.

        ``position`` (floor m) and ``heading`` (floor rad) are the estimate at ``now``.
        """
        if self._move is not None and self._sent is not None:
            since, speed, omega = self._sent
            self._move.remaining -= (speed if self.phase is Phase.CREEP else omega) * (
                now - since)
            if self._move.finished:
                self._next_planned(sample_time)
        self._sent = None
        if now - self.began > self.config.timeout and not self._overtime:
            self._last_turn(sample_time)
        if self.phase is Phase.DONE:
            return 0.0, 0.0
        if self.phase is Phase.SETTLE:
            if command != (0.0, 0.0) or self._rest_since is None or not self._settled():
                return 0.0, 0.0
            self._correct(position, heading, sample_time)
            if self.phase in (Phase.SETTLE, Phase.DONE):
                return 0.0, 0.0
        wanted = self._move.command(sample_time)
        return (wanted, 0.0) if self.phase is Phase.CREEP else (0.0, wanted)

    def sent(self, now: float, command: tuple[float, float]) -> None:
        """Take the command ``(v, omega)`` sent at ``now`` (s), held to the next decision."""
        self._sent = (now, command[0], command[1])
        if self.phase is Phase.SETTLE and self._rest_since is None and command == (0.0, 0.0):
            # At rest from the first zero sent: the frames captured from now on count.
            self._rest_since = now

    def begin(self, position: tuple[float, float], heading: float, sample_time: float) -> None:
        """
        Begin from the estimate, ``position`` (floor m) and ``heading`` (rad), without a stop.

        A turn to the end heading, then a creep to the end point along it (the estimated
        position is not changed by a turn on the spot). Only then does the robot stop to
        measure its posture: at rest it is reached (trajectory_node judges a goal on the
        estimate of a robot at rest), so it should not stop before.
        """
        self._plan((position, heading), [self.end.heading], sample_time)

    def _plan(self, pose: tuple[tuple[float, float], float], turns: list[float],
              sample_time: float) -> None:
        """From ``pose``, turn to each of ``turns`` and creep abreast of the end after each."""
        self._pose = pose
        self._turn_to = deque(turns)
        self._planned = deque([Phase.TURN, Phase.CREEP] * len(turns))
        self._next_planned(sample_time)

    def _next_planned(self, sample_time: float) -> None:
        """Start the next planned move not within its tolerance; none left: settle, or done."""
        self._move = None
        while self._planned:
            kind = self._planned.popleft()
            if kind is Phase.TURN:
                self._turn(self._turn_to.popleft(), sample_time)
            else:
                self._creep(sample_time)
            if self._move is not None:
                return
        # The frames of the settle before were of the robot before these moves: forgotten.
        self._settle()
        if self.corrections >= MAX_CORRECTIONS or self._overtime:
            self.phase = Phase.DONE

    def _last_turn(self, sample_time: float) -> None:
        """Out of time: drop what is planned, turn to the end heading from where it is, end."""
        self._overtime = True
        position, heading = self._pose
        if self._move is not None and self.phase is Phase.TURN:
            heading -= self._move.remaining  # the turn under way was sized to end at _pose
        self._pose = (position, heading)
        self._turn_to = deque([self.end.heading])
        self._planned = deque([Phase.TURN])
        self._next_planned(sample_time)

    def _settle(self) -> None:
        self.phase = Phase.SETTLE
        self._move = None
        self._rest_since = None
        self._headings = []
        self._positions = []

    def _turn(self, towards: float, sample_time: float) -> None:
        angle = math.remainder(towards - self._pose[1], 2.0 * math.pi)
        if abs(angle) <= self.config.heading_tolerance:
            return
        fraction = self.config.limit_fraction
        self.phase = Phase.TURN
        self.turns += 1
        self._pose = (self._pose[0], towards)
        self._move = _Move(angle, fraction * self.limits.max_angular_velocity,
                           fraction * self.limits.max_angular_acceleration,
                           self.config.heading_tolerance, sample_time)

    def _correct(self, position: tuple[float, float], heading: float,
                 sample_time: float) -> None:
        """At rest and settled: plan a round of corrections, or be done."""
        measured = self.measured_heading()
        heading = heading if measured is None else measured
        position = self.measured_position() or position
        self.corrections += 1
        offset = np.subtract(self.end.position, position)
        sideways = abs(offset[1] * math.cos(heading) - offset[0] * math.sin(heading))
        turns = [self.end.heading]
        if sideways > SIDEWAYS * self.config.position_tolerance and self.corrections == 1:
            # Off to the side: face the end point (or away, backing up), creep, turn back.
            facing = math.atan2(offset[1], offset[0])
            if abs(math.remainder(facing - heading, 2.0 * math.pi)) > 0.5 * math.pi:
                facing += math.pi
            turns = [facing, self.end.heading]
        self._plan((position, heading), turns, sample_time)

    def _creep(self, sample_time: float) -> None:
        """Creep along the heading to abreast of the end point, if farther than tolerated."""
        (x, y), heading = self._pose
        direction = (math.cos(heading), math.sin(heading))
        along = ((self.end.position[0] - x) * direction[0]
                 + (self.end.position[1] - y) * direction[1])
        if abs(along) <= self.config.position_tolerance:
            return
        fraction = self.config.limit_fraction
        self.phase = Phase.CREEP
        self.creeps += 1
        self._pose = ((x + along * direction[0], y + along * direction[1]), heading)
        self._move = _Move(along, min(self.heading_speed,
                                      fraction * self.limits.max_linear_velocity),
                           fraction * self.limits.max_linear_acceleration,
                           self.config.position_tolerance, sample_time)
