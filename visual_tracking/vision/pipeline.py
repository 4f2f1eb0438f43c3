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
from visual_tracking.core.settings import one_of, setting
from visual_tracking.vision.aruco import ArucoMarkerDetector, DEFAULT_DICTIONARY
from visual_tracking.vision.camera_info import DISTORTION_MODELS
from visual_tracking.vision.detection import ColourPatchDetector, ColourPatchParameters
from visual_tracking.vision.geometry import PointCorrection
from visual_tracking.vision.hsv import Frame, HsvRange
from visual_tracking.vision.patch import PatchGate
from visual_tracking.vision.result import Detection, not_found
from visual_tracking.vision.tracking import MarkerTracker
from visual_tracking.vision.two_colour import TwoColourDetector

MARKER_TYPES = ('colour_patch', 'two_colour', 'aruco')
#: Lengths of distortion vectors cv2.undistortPoints accepts.
_DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)


#: The patch gate's own defaults (vision/patch.py), exposed as pipeline settings.
_GATE = PatchGate()


@dataclass(frozen=True)
class PipelineConfig:
    """
    Detector settings: the camera node's parameters, each declared once with :func:`setting`.

    HSV triples are ``[hue 0..179, sat 0..255, val 0..255]`` (whole numbers; a float such as
    ``170.0`` is taken as 170). ``homography`` (floor m -> image px, 9 values row-major) is
    needed only with ``marker_height``: None without one, and no setting, since no default
    would be right for a real camera.
    """

    marker_type: str = setting('colour_patch', 'marker to detect: ' + ' | '.join(MARKER_TYPES),
                               choices=MARKER_TYPES, read_only=True)
    hsv_min: tuple[int, int, int] = setting(
        (170, 120, 60), 'lower HSV bound [hue 0-179, sat, val] of the (front) patch; hue min > '
        'max wraps through red', '', 0, 255)
    hsv_max: tuple[int, int, int] = setting((8, 255, 255), 'upper HSV bound of the (front) '
                                            'patch', '', 0, 255)
    rear_hsv_min: tuple[int, int, int] = setting((100, 120, 60), 'lower HSV bound of the rear '
                                                 'patch (two_colour)', '', 0, 255)
    rear_hsv_max: tuple[int, int, int] = setting((130, 255, 255), 'upper HSV bound of the rear '
                                                 'patch (two_colour)', '', 0, 255)
    max_separation_px: float = setting(60.0, 'largest distance of the two patches', 'px', 1.0,
                                       1e5)
    position_fraction: float = setting(
        0.5, "two_colour: the robot's point is rear + position_fraction * (front - rear) of the "
        'patch centroids: 0.5 the midpoint (patches symmetric about it), 0 the rear, 1 the '
        'front patch; outside 0..1 beyond a patch', '', -1.0, 2.0)
    min_area_px: float = setting(_GATE.min_area_px, 'smallest patch area', 'px', 1.0, 1e8)
    max_area_px: float = setting(_GATE.max_area_px, 'largest patch area', 'px', 1.0, 1e8)
    min_fill_ratio: float = setting(_GATE.min_fill_ratio, 'patch area over its bounding box '
                                    'area, at least', '', 0.0, 1.0)
    max_elongation: float = setting(_GATE.max_elongation, 'patch elongation, at most', '', 1.0,
                                    1e3)
    open_px: int = setting(3, 'morphological opening kernel, 0: off', 'px', 0, 51)
    coarse_factor: int = setting(4, 'shrink factor of the full-frame search (below the marker '
                                 'diameter in px)', '', 1, 16)
    aruco_dictionary: str = setting(DEFAULT_DICTIONARY, 'cv2.aruco dictionary name')
    aruco_id: int = setting(-1, 'ArUco id to track (-1: any)', '', -1, 100000)
    tracking: bool = setting(True, 'search a window around the last detection first')
    motion_margin_px: float = setting(24.0, 'tracking window margin for motion between frames',
                                      'px', 0.0, 1e4)
    undistort: bool = setting(False, 'undistort detected points with camera_matrix and '
                              'distortion (or those of camera_info, which win)')
    camera_matrix: tuple[float, ...] = setting((1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
                                               'intrinsic matrix, row-major', 'px')
    distortion: tuple[float, ...] = setting(
        (0.0, 0.0, 0.0, 0.0, 0.0), 'OpenCV distortion coefficients k1 k2 p1 p2 k3 ...; '
        f'count one of {_DISTORTION_LENGTHS}; equidistant: k1 k2 k3 k4', any_length=True)
    distortion_model: str = setting(
        'plumb_bob', 'lens model of distortion, as sensor_msgs/CameraInfo names it: '
        + ' | '.join(DISTORTION_MODELS) + ' (plumb_bob and rational_polynomial: '
        "OpenCV's standard model; equidistant: its fisheye model)", choices=DISTORTION_MODELS)
    marker_height: float = setting(0.0, 'marker height above the floor; needs homography and '
                                   'camera_centre', 'm', 0.0, 10.0)
    camera_centre: tuple[float, float, float] = setting(
        (0.0, 0.0, 1.0), 'camera centre x, y, z above the floor (for marker_height)', 'm')
    homography: Optional[Sequence[float]] = None


def _hsv(low: Sequence[int], high: Sequence[int]) -> HsvRange:
    if len(low) != 3 or len(high) != 3:
        raise ValueError('HSV bounds need 3 values [hue, saturation, value]')
    return HsvRange(hue_min=low[0], hue_max=high[0], sat_min=low[1], sat_max=high[1],
                    val_min=low[2], val_max=high[2])


def marker_colours(config: PipelineConfig) -> tuple[HsvRange, ...]:
    """Return the HSV ranges of the marker's patches: (patch,), (front, rear), () for aruco."""
    if config.marker_type == 'colour_patch':
        return (_hsv(config.hsv_min, config.hsv_max),)
    if config.marker_type == 'two_colour':
        return (_hsv(config.hsv_min, config.hsv_max),
                _hsv(config.rear_hsv_min, config.rear_hsv_max))
    return ()


def _check_correction(config: PipelineConfig) -> None:
    """Refuse undistortion and height settings that could not correct any point."""
    if config.undistort:
        matrix = np.asarray(config.camera_matrix, dtype=float)
        if matrix.size != 9 or not np.all(np.isfinite(matrix)) or matrix[0] <= 0 or (
                matrix[4] <= 0):
            raise ValueError('camera_matrix must be 9 finite values with fx, fy > 0')
        lengths = (4,) if config.distortion_model == 'equidistant' else _DISTORTION_LENGTHS
        if len(config.distortion) not in lengths or not np.all(
                np.isfinite(config.distortion)):
            raise ValueError(f'distortion must have {lengths} finite values for '
                             f'{config.distortion_model}, got {len(config.distortion)}')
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
        reason = one_of(config.marker_type, MARKER_TYPES)
        if reason is not None:
            raise ValueError(f'marker_type {reason}')
        gate = PatchGate(config.min_area_px, config.max_area_px, config.min_fill_ratio,
                         config.max_elongation)

        patches = [ColourPatchParameters(colour, gate, open_px=config.open_px,
                                         coarse_factor=config.coarse_factor)
                   for colour in marker_colours(config)]
        if config.marker_type == 'colour_patch':
            detector = ColourPatchDetector(*patches)
        elif config.marker_type == 'two_colour':
            detector = TwoColourDetector(*patches, config.max_separation_px,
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
                np.asarray(config.camera_centre, dtype=float), config.marker_height,
                distortion_model=config.distortion_model)

    def process(self, image: np.ndarray | Frame) -> Detection:
        """
        Find the marker in ``image`` (BGR uint8, or a Frame shared with other pipelines).

        Never raises for a bad image.
        """
        detection = (self.tracker.update(image) if self.tracker is not None
                     else self.detector.detect(image))
        if self.correction is not None:
            try:
                detection = self.correction.apply(detection)
            except (cv2.error, ValueError) as error:
                # e.g. a detection that maps above the horizon once lifted to the floor.
                return not_found(f'point correction failed: {error}')
        return detection
