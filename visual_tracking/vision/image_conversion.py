"""
Conversion between ``sensor_msgs/Image`` fields and numpy BGR arrays, without cv_bridge.

The functions take and return the plain message fields (``height``, ``width``, ``encoding``,
``step``, ``is_bigendian``, ``data``) so that this module needs no ROS import. ``step`` is
the number of bytes per image row and may exceed ``width * bytes_per_pixel`` (row padding);
the padding is skipped. The returned arrays always own their memory: ``np.frombuffer``
aliases the message buffer, which must not be written through.

Supported encodings: ``bgr8``, ``rgb8``, ``mono8``, ``bgra8``, ``rgba8`` and the packed
4:2:2 formats ``yuv422`` (UYVY) and ``yuv422_yuy2`` (YUYV). All are 8 bits per channel, so
``is_bigendian`` does not change their byte layout and is only recorded.
"""

from __future__ import annotations

import cv2
import numpy as np


class ImageFormatError(ValueError):
    """Image fields are inconsistent or use an encoding this module does not support."""


#: Bytes per pixel of each supported encoding.
BYTES_PER_PIXEL = {
    'bgr8': 3, 'rgb8': 3, 'mono8': 1, 'bgra8': 4, 'rgba8': 4, 'yuv422': 2, 'yuv422_yuy2': 2,
}

#: OpenCV conversion of each encoding to BGR (``None``: the bytes already are BGR).
_TO_BGR = {
    'bgr8': None,
    'rgb8': cv2.COLOR_RGB2BGR,
    'mono8': cv2.COLOR_GRAY2BGR,
    'bgra8': cv2.COLOR_BGRA2BGR,
    'rgba8': cv2.COLOR_RGBA2BGR,
    'yuv422': cv2.COLOR_YUV2BGR_UYVY,
    'yuv422_yuy2': cv2.COLOR_YUV2BGR_YUY2,
}

#: OpenCV conversion of BGR to each encoding that :func:`bgr_to_image_fields` writes.
_FROM_BGR = {
    'bgr8': None,
    'rgb8': cv2.COLOR_BGR2RGB,
    'mono8': cv2.COLOR_BGR2GRAY,
    'bgra8': cv2.COLOR_BGR2BGRA,
    'rgba8': cv2.COLOR_BGR2RGBA,
}


def _as_byte_array(data: object) -> np.ndarray:
    """View a bytes-like message buffer (bytes, bytearray, array.array, list) as uint8."""
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except TypeError:
        array = np.asarray(data)
        if array.ndim != 1 or array.dtype.kind not in 'iu':
            raise ImageFormatError('image data must be a bytes-like buffer or a sequence of '
                                   f'integers, got {type(data).__name__}') from None
        if array.size and (array.min() < 0 or array.max() > 255):
            raise ImageFormatError('image data values must be bytes in 0..255') from None
        return array.astype(np.uint8)


def image_fields_to_bgr(height: int, width: int, encoding: str, step: int, data: object,
                        is_bigendian: int = 0) -> np.ndarray:
    """
    Decode ``sensor_msgs/Image`` fields into a new ``height x width x 3`` uint8 BGR array.

    Raises :class:`ImageFormatError` for an unknown encoding, non-positive size, a ``step``
    (bytes per row) smaller than ``width`` times the bytes per pixel, or a ``data`` length
    other than ``step * height`` bytes.
    """
    del is_bigendian  # 8-bit channels have no byte order.
    if encoding not in BYTES_PER_PIXEL:
        raise ImageFormatError(f'unsupported image encoding {encoding!r}; supported: '
                               f'{", ".join(sorted(BYTES_PER_PIXEL))}')
    height, width, step = int(height), int(width), int(step)
    if height <= 0 or width <= 0:
        raise ImageFormatError(f'image size must be positive, got {width} x {height}')
    row_bytes = width * BYTES_PER_PIXEL[encoding]
    if encoding.startswith('yuv422') and width % 2:
        raise ImageFormatError(f'{encoding} needs an even width, got {width}')
    if step < row_bytes:
        raise ImageFormatError(f'step {step} B is smaller than width * bytes per pixel = '
                               f'{width} * {BYTES_PER_PIXEL[encoding]} = {row_bytes} B')
    buffer = _as_byte_array(data)
    if buffer.size != step * height:
        raise ImageFormatError(f'image data has {buffer.size} B, expected step * height = '
                               f'{step} * {height} = {step * height} B')
    rows = buffer.reshape(height, step)[:, :row_bytes]
    channels = BYTES_PER_PIXEL[encoding]
    pixels = rows.reshape(height, width, channels) if channels > 1 else rows
    conversion = _TO_BGR[encoding]
    if conversion is None:
        return np.array(pixels, order='C', copy=True)
    # cvtColor writes a fresh array; it needs a contiguous source when rows are padded.
    return cv2.cvtColor(np.ascontiguousarray(pixels), conversion)


def bgr_to_image_fields(image: np.ndarray, encoding: str = 'bgr8') -> dict:
    """
    Encode a ``height x width x 3`` uint8 BGR array as ``sensor_msgs/Image`` fields.

    Returns a dict with ``height``, ``width``, ``encoding``, ``is_bigendian`` (0), ``step``
    (unpadded, bytes per row) and ``data`` (bytes). Raises :class:`ImageFormatError` for an
    array that is not BGR uint8 or an encoding outside ``bgr8, rgb8, mono8, bgra8, rgba8``.
    """
    if encoding not in _FROM_BGR:
        raise ImageFormatError(f'cannot encode to {encoding!r}; supported: '
                               f'{", ".join(sorted(_FROM_BGR))}')
    array = np.asarray(image)
    if array.dtype != np.uint8 or array.ndim != 3 or array.shape[2] != 3:
        raise ImageFormatError('image must be a height x width x 3 uint8 BGR array, got '
                               f'shape {array.shape} dtype {array.dtype}')
    conversion = _FROM_BGR[encoding]
    pixels = array if conversion is None else cv2.cvtColor(array, conversion)
    pixels = np.ascontiguousarray(pixels)
    height, width = array.shape[:2]
    return {
        'height': height, 'width': width, 'encoding': encoding, 'is_bigendian': 0,
        'step': width * BYTES_PER_PIXEL[encoding], 'data': pixels.tobytes(),
    }
