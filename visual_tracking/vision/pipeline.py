"""
One frame in, one marker measurement out: detector + tracking mode + point correction.

:class:`MarkerPipeline` is what the camera node runs per image. It is built from a flat
:class:`PipelineConfig` (the camera node's parameters), so the same settings work from a
ROS parameter file and from Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import cv2
import numpy as np

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.vision.aruco import ArucoMarkerDetector
from visual_tracking.vision.detection import ColourPatchDetector, ColourPatchParameters
from visual_tracking.vision.geometry import PointCorrection
from visual_tracking.vision.hsv import HsvRange
from visual_tracking.vision.patch import PatchGate
from visual_tracking.vision.result import Detection, not_found
from visual_tracking.vision.tracking import MarkerTracker
from visual_tracking.vision.two_colour import TwoColourDetector

MARKER_TYPES = ('colour_patch', 'two_colour', 'aruco')


@dataclass(frozen=True)
class PipelineConfig:
    """
    Detector settings; HSV triples are ``[hue 0..179, sat 0..255, val 0..255]``.

    ``hsv_min``/``hsv_max`` bound the (front) patch colour, ``rear_hsv_*`` the rear patch of a
    two-colour marker; a hue minimum above the maximum wraps through red. Areas are in px.
    A two-colour marker's point is ``rear + position_fraction * (front - rear)`` (patch
    centroids, px): 0.5 is the midpoint, 0 the rear and 1 the front patch.
    ``camera_matrix`` (9, row-major) with ``distortion`` undistorts detected points when
    ``undistort`` is set; ``marker_height`` (m) with ``homography`` and ``camera_centre`` maps
    the elevated marker to the floor point below it (the homography is for the floor, and
    only needed then: None without one).
    """

    marker_type: str = 'colour_patch'
    hsv_min: Sequence[int] = (170, 120, 60)
    hsv_max: Sequence[int] = (8, 255, 255)
    rear_hsv_min: Sequence[int] = (100, 120, 60)
    rear_hsv_max: Sequence[int] = (130, 255, 255)
    max_separation_px: float = 60.0
    position_fraction: float = 0.5
    min_area_px: float = 20.0
    max_area_px: float = 20000.0
    min_fill_ratio: float = 0.5
    max_elongation: float = 3.0
    open_px: int = 3
    coarse_factor: int = 4
    aruco_dictionary: str = 'DICT_4X4_50'
    aruco_id: int = -1
    tracking: bool = True
    motion_margin_px: float = 24.0
    undistort: bool = False
    camera_matrix: Sequence[float] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    distortion: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    marker_height: float = 0.0
    homography: Optional[Sequence[float]] = None
    camera_centre: Sequence[float] = (0.0, 0.0, 1.0)


def _hsv(low: Sequence[int], high: Sequence[int]) -> HsvRange:
    if len(low) != 3 or len(high) != 3:
        raise ValueError('HSV bounds need 3 values [hue, saturation, value]')
    return HsvRange(hue_min=low[0], hue_max=high[0], sat_min=low[1], sat_max=high[1],
                    val_min=low[2], val_max=high[2])


#: Lengths of distortion vectors cv2.undistortPoints accepts.
_DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)


def _check_correction(config: PipelineConfig) -> None:
    """Refuse undistortion and height settings that could not correct any point."""
    if config.undistort:
        matrix = np.asarray(config.camera_matrix, dtype=float)
        if matrix.size != 9 or not np.all(np.isfinite(matrix)) or matrix[0] <= 0 or (
                matrix[4] <= 0):
            raise ValueError('camera_matrix must be 9 finite values with fx, fy > 0')
        if len(config.distortion) not in _DISTORTION_LENGTHS or not np.all(
                np.isfinite(config.distortion)):
            raise ValueError(f'distortion must have {_DISTORTION_LENGTHS} finite values, got '
                             f'{len(config.distortion)}')
    if config.marker_height != 0.0:
        centre = np.asarray(config.camera_centre, dtype=float)
        if centre.size != 3 or not np.all(np.isfinite(centre)) or not (
                0.0 <= config.marker_height < centre[2]):
            raise ValueError('marker_height must be below the camera: camera_centre z = '
                             f'{centre[2] if centre.size == 3 else "?"} m, marker_height = '
                             f'{config.marker_height} m')
        if config.homography is None:
            raise ValueError('marker_height > 0 needs the floor homography, to find the floor '
                             'point below the marker: measure it with vt-calibrate')
        try:
            GroundPlaneCamera(np.reshape(config.homography, (3, 3)))
        except (HomographyError, ValueError) as error:
            raise ValueError(f'homography: {error}; measure it with vt-calibrate') from None


class MarkerPipeline:
    """Detects the configured marker; ``ValueError`` names a bad setting at construction."""

    def __init__(self, config: PipelineConfig) -> None:
        if config.marker_type not in MARKER_TYPES:
            raise ValueError(f'marker_type must be one of {", ".join(MARKER_TYPES)}, '
                             f'got {config.marker_type!r}')
        gate = PatchGate(config.min_area_px, config.max_area_px, config.min_fill_ratio,
                         config.max_elongation)

        def patch(low: Sequence[int], high: Sequence[int]) -> ColourPatchParameters:
            return ColourPatchParameters(_hsv(low, high), gate, open_px=config.open_px,
                                         coarse_factor=config.coarse_factor)

        if config.marker_type == 'colour_patch':
            detector = ColourPatchDetector(patch(config.hsv_min, config.hsv_max))
        elif config.marker_type == 'two_colour':
            detector = TwoColourDetector(patch(config.hsv_min, config.hsv_max),
                                         patch(config.rear_hsv_min, config.rear_hsv_max),
                                         config.max_separation_px,
                                         position_fraction=config.position_fraction)
        else:
            detector = ArucoMarkerDetector(config.aruco_dictionary,
                                           None if config.aruco_id < 0 else config.aruco_id)
        self.detector = detector
        self.tracker = (MarkerTracker(detector, config.motion_margin_px)
                        if config.tracking else None)
        self.correction = None
        _check_correction(config)
        if config.undistort or config.marker_height != 0.0:
            self.correction = PointCorrection(
                np.reshape(config.camera_matrix, (3, 3)) if config.undistort else None,
                np.asarray(config.distortion, dtype=float) if config.undistort else None,
                np.reshape(config.homography, (3, 3)),
                np.asarray(config.camera_centre, dtype=float), config.marker_height)

    def process(self, image: np.ndarray) -> Detection:
        """Find the marker in ``image`` (BGR uint8); never raises for a bad image."""
        detection = (self.tracker.update(image) if self.tracker is not None
                     else self.detector.detect(image))
        if self.correction is not None:
            try:
                detection = self.correction.apply(detection)
            except (cv2.error, ValueError) as error:
                # e.g. a detection that maps above the horizon once lifted to the floor.
                return not_found(f'point correction failed: {error}')
        return detection
