"""
Conversion of ``sensor_msgs/Image`` and ``CompressedImage`` fields to and from numpy BGR arrays.

The functions take and return the plain message fields (``height``, ``width``, ``encoding``,
``step``, ``is_bigendian``, ``data``; ``format``, ``data``) so that this module needs neither
cv_bridge nor a ROS import. ``step`` is the number of bytes per image row and may exceed
``width * bytes_per_pixel`` (row padding); the padding is skipped. The returned arrays always
own their memory: ``np.frombuffer`` aliases the message buffer, which must not be written
through.

Supported encodings (the names of Jazzy's ``sensor_msgs/image_encodings.hpp``):

- ``bgr8``, ``rgb8``, ``bgra8``, ``rgba8``, ``mono8``;
- packed 4:2:2 YUV, two pixels in four bytes sharing one U, V pair (so the width must be
  even): ``yuyv`` (Y0 U Y1 V, OpenCV's YUY2) and ``uyvy`` (U Y0 V Y1), and their deprecated
  names ``yuv422_yuy2`` (= ``yuyv``) and ``yuv422`` (= ``uyvy``);
- 8-bit Bayer mosaics ``bayer_rggb8``, ``bayer_bggr8``, ``bayer_gbrg8``, ``bayer_grbg8``,
  named by the colours of the top-left 2 x 2 tile read row by row, demosaiced bilinearly.

All are 8 bits per channel, so ``is_bigendian`` does not change their byte layout and is only
recorded.
"""

from __future__ import annotations

import cv2
import numpy as np


class ImageFormatError(ValueError):
    """Image fields are inconsistent or use an encoding this module does not support."""


#: Bytes per pixel of each supported encoding.
BYTES_PER_PIXEL = {
    'bgr8': 3, 'rgb8': 3, 'mono8': 1, 'bgra8': 4, 'rgba8': 4,
    'yuyv': 2, 'uyvy': 2, 'yuv422_yuy2': 2, 'yuv422': 2,
    'bayer_rggb8': 1, 'bayer_bggr8': 1, 'bayer_gbrg8': 1, 'bayer_grbg8': 1,
}

#: OpenCV conversion of each encoding to BGR (``None``: the bytes already are BGR).
_TO_BGR = {
    'bgr8': None,
    'rgb8': cv2.COLOR_RGB2BGR,
    'mono8': cv2.COLOR_GRAY2BGR,
    'bgra8': cv2.COLOR_BGRA2BGR,
    'rgba8': cv2.COLOR_RGBA2BGR,
    'yuyv': cv2.COLOR_YUV2BGR_YUYV,
    'uyvy': cv2.COLOR_YUV2BGR_UYVY,
    'yuv422_yuy2': cv2.COLOR_YUV2BGR_YUYV,  # deprecated name of yuyv
    'yuv422': cv2.COLOR_YUV2BGR_UYVY,  # deprecated name of uyvy
    # OpenCV names a Bayer pattern by the 2nd and 3rd pixel of its 2nd row, ROS by the top-left
    # 2 x 2 tile, so ROS rggb is OpenCV BG (cv_bridge's mapping; checked in the tests).
    'bayer_rggb8': cv2.COLOR_BayerBG2BGR,
    'bayer_bggr8': cv2.COLOR_BayerRG2BGR,
    'bayer_gbrg8': cv2.COLOR_BayerGR2BGR,
    'bayer_grbg8': cv2.COLOR_BayerGB2BGR,
}

#: Encodings whose pixels come in pairs sharing one U, V sample: the width must be even.
_PIXEL_PAIRS = frozenset({'yuyv', 'uyvy', 'yuv422_yuy2', 'yuv422'})

#: OpenCV's demosaicing returns an all-black image, not an error, below this width and height.
_BAYER_MIN_SIZE = 3

#: OpenCV conversion of BGR to each encoding that :func:`bgr_to_image_fields` writes.
_FROM_BGR = {
    'bgr8': None,
    'rgb8': cv2.COLOR_BGR2RGB,
    'mono8': cv2.COLOR_BGR2GRAY,
    'bgra8': cv2.COLOR_BGR2BGRA,
    'rgba8': cv2.COLOR_BGR2RGBA,
}

#: Codecs of image_transport's ``compressed`` plugin and of cv_bridge's compressed messages.
_CODECS = frozenset({'jpeg', 'jpg', 'png', 'tiff'})

#: Payload encodings that ``cv2.IMREAD_COLOR`` turns into BGR8 as they are (16 bits: / 256).
_IMREAD_COLOR_PAYLOADS = frozenset({'bgr8', 'bgr16', 'mono8', 'mono16'})


def _as_byte_array(data: object) -> np.ndarray:
    """View a bytes-like message buffer (bytes, bytearray, array.array, list) as uint8."""
    try:
        return np.frombuffer(data, dtype=np.uint8)
    except TypeError:
        array = np.asarray(data)
        # An empty list is float64 to numpy, yet it is zero bytes, not a type error.
        if array.ndim != 1 or (array.size and array.dtype.kind not in 'iu'):
            raise ImageFormatError('image data must be a bytes-like buffer or a sequence of '
                                   f'integers, got {type(data).__name__}') from None
        if array.size and (array.min() < 0 or array.max() > 255):
            raise ImageFormatError('image data values must be bytes in 0..255') from None
        return array.astype(np.uint8)


def image_fields_to_bgr(height: int, width: int, encoding: str, step: int, data: object,
                        is_bigendian: int = 0) -> np.ndarray:
    """
    Decode ``sensor_msgs/Image`` fields into a new ``height x width x 3`` uint8 BGR array.

    Raises :class:`ImageFormatError` for an unknown encoding, non-positive size, an odd width
    with a 4:2:2 encoding, a Bayer image narrower or lower than 3 pixels, a ``step`` (bytes
    per row) smaller than ``width`` times the bytes per pixel, or a ``data`` length other than
    ``step * height`` bytes.
    """
    del is_bigendian  # 8-bit channels have no byte order.
    if encoding not in BYTES_PER_PIXEL:
        raise ImageFormatError(f'unsupported image encoding {encoding!r}; supported: '
                               f'{", ".join(sorted(BYTES_PER_PIXEL))}')
    height, width, step = int(height), int(width), int(step)
    if height <= 0 or width <= 0:
        raise ImageFormatError(f'image size must be positive, got {width} x {height}')
    row_bytes = width * BYTES_PER_PIXEL[encoding]
    if encoding in _PIXEL_PAIRS and width % 2:
        raise ImageFormatError(f'{encoding} needs an even width, got {width}')
    if encoding.startswith('bayer_') and min(width, height) < _BAYER_MIN_SIZE:
        raise ImageFormatError(f'{encoding} needs at least {_BAYER_MIN_SIZE} x '
                               f'{_BAYER_MIN_SIZE} pixels to demosaic, got {width} x {height}')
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


def _payload_encoding(compressed_format: str) -> str | None:
    """
    Return the encoding of the coded pixels that a ``CompressedImage.format`` announces.

    image_transport's ``compressed`` plugin writes ``'<source encoding>; <codec> compressed
    <payload encoding>'``, codec ``jpeg``, ``png`` or ``tiff``. It converts colour sources to
    ``bgr8`` (jpeg) or ``bgr8``/``bgr16`` (png), grey and Bayer ones to ``mono8`` (jpeg), and
    leaves the payload encoding out when it coded the source pixels as they were (png of grey
    or Bayer sources, tiff of any): the payload is then in the source encoding. Older publishers
    and cv_bridge write the codec alone (``'jpeg'``, ``'jpg'``, ``'png'``): the payload encoding
    is then unknown (``None``). Raises :class:`ImageFormatError` for any other format.
    """
    source, separator, description = compressed_format.partition(';')
    if not separator:
        if source.strip() in _CODECS:
            return None
    else:
        words = description.split()
        if len(words) in (2, 3) and words[0] in _CODECS and words[1] == 'compressed':
            return words[2] if len(words) == 3 else source.strip()
    raise ImageFormatError(f'unsupported compressed image format {compressed_format!r}; '
                           f'supported: the codecs {", ".join(sorted(_CODECS))}, alone or as '
                           "image_transport writes them ('bgr8; jpeg compressed bgr8')")


def _decode(buffer: np.ndarray, flags: int, compressed_format: str) -> np.ndarray:
    """Decode coded image bytes with ``cv2.imdecode``, raising ImageFormatError on failure."""
    try:
        pixels = cv2.imdecode(buffer, flags) if buffer.size else None
    except cv2.error:
        pixels = None  # OpenCV raises for some corrupt data and returns None for other.
    if pixels is None:
        raise ImageFormatError(f'cannot decode the {buffer.size} B of a {compressed_format!r} '
                               'image')
    return pixels


def compressed_to_bgr(format: str, data: object) -> np.ndarray:  # noqa: A002 (the field name)
    """
    Decode ``sensor_msgs/CompressedImage`` fields into a new ``H x W x 3`` uint8 BGR array.

    ``format`` is read as :func:`_payload_encoding` describes. Payloads coded as BGR or grey
    (unknown, ``bgr8``, ``bgr16``, ``mono8``, ``mono16``) are decoded with ``cv2.IMREAD_COLOR``,
    16-bit ones reduced to 8 bits (value / 256). The source encoding before the ``;`` then
    does not matter: the plugin converted e.g. an ``rgb8`` source to ``bgr8`` before coding
    (``'rgb8; jpeg compressed bgr8'``). A payload in an encoding of :data:`BYTES_PER_PIXEL`
    (a Bayer mosaic kept by png, an ``rgb8`` image kept by tiff) is decoded as those raw
    pixels by :func:`image_fields_to_bgr`. Raises :class:`ImageFormatError` for an unknown
    format, another payload encoding, or ``data`` that does not decode.
    """
    payload = _payload_encoding(format)
    buffer = _as_byte_array(data)
    if payload is None or payload in _IMREAD_COLOR_PAYLOADS:
        return _decode(buffer, cv2.IMREAD_COLOR, format)
    if payload not in BYTES_PER_PIXEL:
        raise ImageFormatError(f'cannot convert the {payload!r} pixels of a {format!r} image '
                               'to BGR')
    pixels = _decode(buffer, cv2.IMREAD_UNCHANGED, format)
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    if pixels.dtype != np.uint8 or channels != BYTES_PER_PIXEL[payload]:
        raise ImageFormatError(f'a {format!r} image must hold {BYTES_PER_PIXEL[payload]}-channel '
                               f'uint8 pixels, got {channels}-channel {pixels.dtype}')
    height, width = pixels.shape[:2]
    return image_fields_to_bgr(height, width, payload, width * channels, pixels.reshape(-1))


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
