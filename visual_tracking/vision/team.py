"""
Several robots under one camera: every robot's marker found in one frame.

:class:`TeamPipeline` runs one :class:`~visual_tracking.vision.pipeline.MarkerPipeline` per
robot (its own marker, gates, tracking window and point correction, as its
:class:`~visual_tracking.vision.pipeline.PipelineConfig` says) on one shared
:class:`~visual_tracking.vision.hsv.Frame` per image, so the per-frame work is done once for
the team: the HSV pixels, converted only where some robot searches and kept for the
others; the small HSV frame of the full-frame search (once per ``coarse_factor``, whichever
robots are lost); the ArUco tags of a dictionary (one detection for all ids). Each robot
first searches its own tracking window, then, when its marker is not there, the full
frame. A robot's numbers are those of its own MarkerPipeline on the same frames: the same
code reads the same pixels. In tracking mode the cost still grows with the number of
robots, each searching its own window (0.75 ms median per robot at 1280 x 720 on the 2 GHz
machine here, ``vt-bench-detect --robots``); sharing saves the full-frame searches most.

Identity. A robot only ever accepts blobs of its own colours or a tag with its own id, so
robots that cross in the image keep their names and a marker hidden (by another robot) is
lost for that robot only. That needs markers no other robot's detector can take, which the
constructor checks (``ValueError`` naming both robots):

* colour markers (``colour_patch``, both patches of ``two_colour``): no HSV range of one
  robot may overlap one of another robot's, i.e. have hue (with the red wrap), saturation
  and value intervals that all intersect. Identical colours are the extreme case; ranges
  that merely overlap would accept both markers where the colours meet (lighting, blur),
  and a detector takes the largest blob in range, so a robot whose marker is hidden would
  take the other's. A colour shared by two two-colour markers (red-blue, red-green) is
  refused as well: the front search takes the largest red patch, which may be the other
  robot's, and then misses its own rear patch.
* ArUco markers: one id >= 0 per robot (-1, "any tag", would take another robot's tag),
  distinct across the team whatever the dictionary (DICT_4X4_50 is the start of
  DICT_4X4_100 and larger ones, so one printed tag has the same id in several).

Not checked: a colour range loose enough to accept the black and white of a tag.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from visual_tracking.vision.hsv import Frame, HsvRange, shared_frame
from visual_tracking.vision.pipeline import marker_colours, MarkerPipeline, PipelineConfig
from visual_tracking.vision.result import Detection

#: The settings prefix of each range marker_colours returns, in its order.
_COLOUR_SETTINGS = ('hsv', 'rear_hsv')


def _colours(name: str, config: PipelineConfig) -> list[tuple[str, HsvRange]]:
    """Return the robot's HSV ranges, each with its settings in words for error messages."""
    return [(f'{name!r} {prefix}_min {list(getattr(config, prefix + "_min"))} .. '
             f'{prefix}_max {list(getattr(config, prefix + "_max"))}', colour)
            for prefix, colour in zip(_COLOUR_SETTINGS, marker_colours(config))]


def _check_identities(robots: Mapping[str, PipelineConfig]) -> None:
    """Refuse two robots whose detectors could accept the same blob or tag (module doc)."""
    seen: list[tuple[str, PipelineConfig]] = []
    for name, config in robots.items():
        for other_name, other in seen:
            if (config.marker_type == other.marker_type == 'aruco'
                    and config.aruco_id == other.aruco_id):
                raise ValueError(f'robots {other_name!r} and {name!r} both use ArUco id '
                                 f'{config.aruco_id}: each robot needs its own tag')
            for other_words, other_colour in _colours(other_name, other):
                for words, colour in _colours(name, config):
                    if colour.overlaps(other_colour):
                        raise ValueError(
                            f'robots {other_name!r} and {name!r} have overlapping marker '
                            f'colours ({other_words} and {words}): both would take the same '
                            'blob; make their hue, saturation or value ranges disjoint')
        seen.append((name, config))


class TeamPipeline:
    """
    Detects each robot's marker in one frame; ``ValueError`` names a bad or clashing robot.

    ``robots`` maps robot names to their settings; :meth:`process` keeps that order.
    """

    def __init__(self, robots: Mapping[str, PipelineConfig]) -> None:
        if not robots:
            raise ValueError('a team needs at least one robot')
        pipelines = {}
        for name, config in robots.items():
            if config.marker_type == 'aruco' and config.aruco_id < 0:
                raise ValueError(f'robot {name!r}: aruco_id must be >= 0 in a team (-1, any '
                                 "tag, would take another robot's tag)")
            try:
                pipelines[name] = MarkerPipeline(config)
            except ValueError as error:
                raise ValueError(f'robot {name!r}: {error}') from None
        _check_identities(robots)
        self.pipelines = pipelines

    def process(self, image: np.ndarray | Frame) -> dict[str, Detection]:
        """
        Each robot's detection in ``image`` (BGR uint8), by name; never raises for a bad image.

        A robot not found gets a not-found Detection with its reason.
        """
        frame = shared_frame(image)
        return {name: pipeline.process(frame) for name, pipeline in self.pipelines.items()}
