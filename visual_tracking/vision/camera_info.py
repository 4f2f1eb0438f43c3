"""
A camera's intrinsics as ROS camera drivers give them, checked before they undistort.

Two sources, one value (:class:`CameraIntrinsics`): the fields of a
``sensor_msgs/CameraInfo`` (``k`` row-major 3x3, ``d``, ``distortion_model``, ``r``, ``p``;
what usb_cam, camera_ros and v4l2_camera publish on ``camera_info``), and the YAML file
camera_calibration writes, which those drivers load from their ``camera_info_url``
(:func:`read_camera_info_url`). Only the lens models that
:func:`~visual_tracking.vision.geometry.undistort_image_point` undistorts are accepted,
each with its own number of coefficients; anything else is refused with the reason
(:class:`CameraInfoError`), so that points are never "undistorted" with a model misread.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping, Sequence
from urllib.parse import unquote

import yaml

#: The lens models of sensor_msgs/CameraInfo (``distortion_model``) that are undistorted
#: (:func:`~visual_tracking.vision.geometry.undistort_image_point`): ``plumb_bob`` (k1 k2 t1
#: t2 k3) and ``rational_polynomial`` (k1 k2 t1 t2 k3 k4 k5 k6) are OpenCV's standard model
#: (``cv2.undistortPoints``), ``equidistant`` its fisheye model (k1 k2 k3 k4,
#: ``cv2.fisheye.undistortPoints``). Defined here, free of OpenCV: nodes without images
#: import this module through their messages.
DISTORTION_MODELS = ('plumb_bob', 'rational_polynomial', 'equidistant')

#: How many coefficients each model has in a CameraInfo (image_geometry's convention);
#: plumb_bob may also have none (a camera without distortion) or 4 (no k3).
COEFFICIENTS = {'plumb_bob': (0, 4, 5), 'rational_polynomial': (8,), 'equidistant': (4,)}
_IDENTITY = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


class CameraInfoError(ValueError):
    """Intrinsics that cannot undistort: the message says why."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """
    What CameraInfo says of a camera: K (row-major 3x3, px) and D of ``distortion_model``.

    ``width``/``height`` (px) are the calibrated image size (0: not given); ``rectification``
    (R, 3x3) and ``projection`` (P, 3x4) are kept to be published, not used here.
    """

    camera_matrix: tuple[float, ...]
    distortion: tuple[float, ...]
    distortion_model: str
    width: int = 0
    height: int = 0
    rectification: tuple[float, ...] = _IDENTITY
    projection: tuple[float, ...] = ()

    def summary(self) -> str:
        """Return the model, focal lengths, principal point and coefficients, for a log."""
        k = self.camera_matrix
        coefficients = ', '.join(f'{value:g}' for value in self.distortion)
        size = f', {self.width}x{self.height} px' if self.width and self.height else ''
        return (f'{self.distortion_model}, fx {k[0]:g} fy {k[4]:g} cx {k[2]:g} cy {k[5]:g} px'
                f'{size}, D [{coefficients}]')


def camera_intrinsics(camera_matrix: Sequence[float], distortion: Sequence[float],
                      distortion_model: str, width: int = 0, height: int = 0,
                      rectification: Sequence[float] = _IDENTITY,
                      projection: Sequence[float] = ()) -> CameraIntrinsics:
    """Return checked intrinsics (CameraInfo fields); :class:`CameraInfoError` says why not."""
    if distortion_model not in COEFFICIENTS:
        raise CameraInfoError(
            f'distortion_model {distortion_model!r} is not supported: only '
            f'{", ".join(DISTORTION_MODELS)} (equidistant is the fisheye model)')
    k = tuple(float(value) for value in camera_matrix)
    d = tuple(float(value) for value in distortion)
    if len(k) != 9 or not all(math.isfinite(value) for value in k):
        raise CameraInfoError(f'K must be 9 finite values (3x3 row-major), got {len(k)}')
    if not (k[0] > 0.0 and k[4] > 0.0):
        raise CameraInfoError('K has no focal length (fx, fy not > 0): the camera is not '
                              'calibrated; calibrate it with camera_calibration')
    if len(d) not in COEFFICIENTS[distortion_model] or not all(
            math.isfinite(value) for value in d):
        raise CameraInfoError(
            f'{distortion_model} has {" or ".join(map(str, COEFFICIENTS[distortion_model]))} '
            f'finite distortion coefficients, got {len(d)}')
    if width < 0 or height < 0:
        raise CameraInfoError(f'image size must not be negative, got {width}x{height}')
    return CameraIntrinsics(k, d, distortion_model, int(width), int(height),
                            tuple(float(value) for value in rectification),
                            tuple(float(value) for value in projection))


def _matrix(calibration: Mapping[str, Any], key: str, rows: int, cols: int) -> tuple:
    """Return the ``{rows, cols, data}`` entry ``key`` as a row-major tuple, checked."""
    entry = calibration.get(key)
    if not isinstance(entry, Mapping) or not isinstance(entry.get('data'), list):
        raise CameraInfoError(f'{key} must be a mapping with rows, cols and data')
    data = entry['data']
    if (entry.get('rows'), entry.get('cols')) != (rows, cols) or len(data) != rows * cols:
        raise CameraInfoError(f'{key} must be {rows}x{cols} ({rows * cols} values), got rows '
                              f'{entry.get("rows")}, cols {entry.get("cols")}, {len(data)} values')
    try:
        return tuple(float(value) for value in data)
    except (TypeError, ValueError):
        raise CameraInfoError(f'{key} data must be numbers') from None


def calibration_intrinsics(calibration: Any) -> CameraIntrinsics:
    """Return the intrinsics of a parsed camera_calibration YAML document, checked."""
    if not isinstance(calibration, Mapping):
        raise CameraInfoError('a camera calibration file is a mapping (image_width, '
                              'camera_matrix, distortion_model, distortion_coefficients, ...)')
    missing = [key for key in ('image_width', 'image_height', 'camera_matrix',
                               'distortion_model', 'distortion_coefficients')
               if key not in calibration]
    if missing:
        raise CameraInfoError(f'missing {", ".join(missing)}')
    model = calibration['distortion_model']
    coefficients = calibration['distortion_coefficients']
    count = len(coefficients.get('data') or ()) if isinstance(coefficients, Mapping) else -1
    distortion = _matrix(calibration, 'distortion_coefficients', 1, count) if count else ()
    rectification = (_matrix(calibration, 'rectification_matrix', 3, 3)
                     if 'rectification_matrix' in calibration else _IDENTITY)
    projection = (_matrix(calibration, 'projection_matrix', 3, 4)
                  if 'projection_matrix' in calibration else ())
    width, height = calibration['image_width'], calibration['image_height']
    if not (isinstance(width, int) and isinstance(height, int)):
        raise CameraInfoError(f'image_width and image_height must be whole numbers, got '
                              f'{width!r}, {height!r}')
    return camera_intrinsics(_matrix(calibration, 'camera_matrix', 3, 3), distortion,
                             str(model), width, height, rectification, projection)


def calibration_path(url: str) -> str:
    """
    Return the file a ``camera_info_url`` names: ``file:///path`` or a plain path.

    usb_cam's camera_info_manager also knows ``package://`` (needs the ament index, absent
    here): refused with the way to write it instead.
    """
    if url.startswith('file://'):
        return unquote(url[len('file://'):])
    if '://' in url:
        raise CameraInfoError(f'camera_info_url {url!r}: only file:// URLs and paths are read '
                              '(write file:///absolute/path/to/camera.yaml)')
    return url


def read_camera_info_url(url: str) -> CameraIntrinsics:
    """Read the camera_calibration YAML at ``url``; :class:`CameraInfoError` says what failed."""
    path = calibration_path(url)
    try:
        with open(path, encoding='utf-8') as stream:
            calibration = yaml.safe_load(stream)
    except OSError as error:
        raise CameraInfoError(f'camera_info_url {url!r}: {error.strerror}: {path}') from None
    except yaml.YAMLError as error:
        raise CameraInfoError(f'camera_info_url {url!r}: not YAML: {error}') from None
    try:
        return calibration_intrinsics(calibration)
    except CameraInfoError as error:
        raise CameraInfoError(f'camera_info_url {url!r}: {error}') from None
