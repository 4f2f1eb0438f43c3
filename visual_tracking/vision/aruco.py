"""
ArUco tag detection (``cv2.aruco.ArucoDetector``, OpenCV >= 4.7 API): id, centre, heading.

The centre is the intersection of the tag's diagonals, which is the exact image of the
tag's centre under perspective (a homography maps lines to lines), unlike the mean of the
corners. The heading is the image direction of the tag's x axis (left -> right on the
printed tag) at the centre, from the homography that maps the unit square to the corners.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Optional

import cv2
import numpy as np

from visual_tracking.vision.hsv import Frame
from visual_tracking.vision.image_check import clip_window
from visual_tracking.vision.result import Detection, FULL_FRAME, not_found, WINDOW

#: Tag corners in tag coordinates (x right, y down), in cv2.aruco's corner order.
_SQUARE = np.float32([[-1, -1], [1, -1], [1, 1], [-1, 1]])
#: The dictionary of camera_node's ``aruco_dictionary``, sim_robot_node's tags and vt-calibrate
#: by default.
DEFAULT_DICTIONARY = 'DICT_4X4_50'


def dictionary_problem(dictionary: str) -> Optional[str]:
    """Return why ``dictionary`` names no cv2.aruco predefined dictionary, or None."""
    if not (isinstance(dictionary, str) and dictionary.startswith('DICT_')
            and isinstance(getattr(cv2.aruco, dictionary, None), int)):
        return (f'dictionary must name a cv2.aruco predefined dictionary such as '
                f'{DEFAULT_DICTIONARY}, got {dictionary!r}')
    return None


def predefined_dictionary(dictionary: str) -> cv2.aruco.Dictionary:
    """Return the cv2.aruco predefined dictionary named ``dictionary`` (``ValueError``: none)."""
    problem = dictionary_problem(dictionary)
    if problem is not None:
        raise ValueError(problem)
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))


def dictionary_size(dictionary: str) -> int:
    """Return how many tags ``dictionary`` holds: its ids are 0 .. size - 1."""
    return predefined_dictionary(dictionary).bytesList.shape[0]


def tag_centre_and_heading(corners: np.ndarray) -> tuple:
    """Image centre (px) and heading (rad) of a tag from its 4 corners (4 x 2, px)."""
    tag_to_image = cv2.getPerspectiveTransform(_SQUARE, np.float32(corners))
    centre = tag_to_image[:2, 2] / tag_to_image[2, 2]
    # Derivative of the projection along the tag's x axis at the centre.
    direction = (tag_to_image[:2, 0] - centre * tag_to_image[2, 0]) / tag_to_image[2, 2]
    return centre, float(np.arctan2(direction[1], direction[0]))


class ArucoMarkerDetector:
    """Detects one ArUco tag (``marker_id``, or the largest tag when it is None)."""

    def __init__(self, dictionary: str = DEFAULT_DICTIONARY, marker_id: int | None = None,
                 image_size: Sequence[int] | None = None) -> None:
        tags = predefined_dictionary(dictionary)
        if marker_id is not None and (int(marker_id) != marker_id or marker_id < 0):
            raise ValueError(f'marker_id must be an integer >= 0 or None, got {marker_id!r}')
        self.dictionary = dictionary
        self.marker_id = marker_id
        self.image_size = None if image_size is None else tuple(image_size)
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(tags, parameters)

    def _find(self, bgr: np.ndarray) -> tuple:
        corners, ids, _ = self._detector.detectMarkers(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
        if ids is None:
            return np.zeros(0, int), np.zeros((0, 4, 2))
        return ids.reshape(-1).astype(int), np.array(corners, dtype=float).reshape(-1, 4, 2)

    def detect(self, image: np.ndarray | Frame, window: Sequence[float] | None = None
               ) -> Detection:
        """
        Detect the tag in a BGR image, optionally only in ``(x0, y0, x1, y1)`` (px).

        The full-frame search of a :class:`Frame` finds all tags of the dictionary once, for
        every detector of that dictionary reading the frame (a team's other robots).
        """
        search = FULL_FRAME if window is None else WINDOW
        frame, problem = Frame.of(image, self.image_size)
        if frame is None:
            return not_found(problem, search)
        offset = np.zeros(2)
        if window is None:
            ids, corners = frame.shared(('aruco', self.dictionary),
                                        lambda: self._find(frame.bgr))
        else:
            bounds = clip_window(window, frame.width, frame.height)
            if bounds is None:
                return not_found(f'search window {tuple(window)} misses the image', search)
            ids, corners = self._find(frame.bgr[bounds[1]:bounds[3], bounds[0]:bounds[2]])
            offset = np.array(bounds[:2], dtype=float)
        if self.marker_id is not None:
            keep = ids == self.marker_id
            ids, corners = ids[keep], corners[keep]
        if ids.size == 0:
            wanted = 'any tag' if self.marker_id is None else f'tag id {self.marker_id}'
            return not_found(f'{wanted} not found', search)
        areas = [cv2.contourArea(np.float32(quad)) for quad in corners]
        best = int(np.argmax(areas))
        quad = corners[best] + offset
        centre, heading = tag_centre_and_heading(quad)
        radius = float(np.max(np.linalg.norm(quad - centre, axis=1)))
        return Detection(found=True, position=centre, heading=heading, area_px=areas[best],
                         radius_px=radius, marker_id=int(ids[best]), search=search)
