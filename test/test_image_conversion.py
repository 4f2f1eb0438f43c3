"""sensor_msgs/Image and CompressedImage fields <-> numpy BGR, against hand-built layouts."""

import array

import cv2
import numpy as np
import pytest

from visual_tracking.vision.image_conversion import (bgr_to_image_fields, BYTES_PER_PIXEL,
                                                     compressed_to_bgr, image_fields_to_bgr,
                                                     ImageFormatError)


def _bgr(height=3, width=5):
    return np.arange(height * width * 3, dtype=np.uint8).reshape(height, width, 3)


@pytest.mark.parametrize('encoding', ['bgr8', 'rgb8', 'bgra8', 'rgba8'])
def test_colour_round_trip(encoding):
    image = _bgr()
    fields = bgr_to_image_fields(image, encoding)
    assert fields['step'] == 5 * (4 if 'a8' in encoding else 3)
    assert len(fields['data']) == fields['step'] * fields['height']
    np.testing.assert_array_equal(image_fields_to_bgr(**fields), image)


def test_rgb_bytes_are_swapped():
    pixel = np.array([[[10, 20, 30]]], np.uint8)  # B, G, R
    assert bgr_to_image_fields(pixel, 'rgb8')['data'] == bytes([30, 20, 10])
    decoded = image_fields_to_bgr(1, 1, 'rgb8', 3, bytes([30, 20, 10]))
    np.testing.assert_array_equal(decoded, pixel)


def test_step_padding_is_skipped():
    image = _bgr()
    rows = [image[row].tobytes() + b'\xff' * 7 for row in range(3)]
    decoded = image_fields_to_bgr(3, 5, 'bgr8', 15 + 7, b''.join(rows))
    np.testing.assert_array_equal(decoded, image)
    padded_rgb = [image[row, :, ::-1].tobytes() + b'\x00' * 3 for row in range(3)]
    np.testing.assert_array_equal(image_fields_to_bgr(3, 5, 'rgb8', 18, b''.join(padded_rgb)),
                                  image)


def test_mono_becomes_grey_bgr():
    data = bytes(range(6))
    decoded = image_fields_to_bgr(2, 3, 'mono8', 3, data)
    assert decoded.shape == (2, 3, 3)
    np.testing.assert_array_equal(decoded[..., 0], np.arange(6).reshape(2, 3))
    np.testing.assert_array_equal(decoded[..., 0], decoded[..., 2])


def test_yuyv_grey_decodes_to_grey():
    # Y = 128 with neutral chroma (U = V = 128) is mid grey.
    decoded = image_fields_to_bgr(1, 2, 'yuv422_yuy2', 4, bytes([128, 128, 128, 128]))
    assert np.all(np.abs(decoded.astype(int) - 128) <= 2)


def test_result_does_not_alias_message_buffer():
    buffer = bytearray(_bgr().tobytes())
    decoded = image_fields_to_bgr(3, 5, 'bgr8', 15, buffer)
    decoded[:] = 0
    assert buffer == bytearray(_bgr().tobytes())


def test_array_and_list_data_accepted():
    data = _bgr().tobytes()
    np.testing.assert_array_equal(image_fields_to_bgr(3, 5, 'bgr8', 15, array.array('B', data)),
                                  _bgr())
    np.testing.assert_array_equal(image_fields_to_bgr(3, 5, 'bgr8', 15, list(data)), _bgr())


@pytest.mark.parametrize('kwargs, message', [
    ({'encoding': 'bayer_rggb16'}, 'unsupported image encoding'),
    ({'step': 14}, 'step 14 B is smaller'),
    ({'data': bytes(44)}, 'has 44 B, expected'),
    ({'height': 0}, 'must be positive'),
    ({'data': [300] * 45}, '0..255'),
    ({'data': 3.5}, 'bytes-like'),
])
def test_bad_fields_raise(kwargs, message):
    fields = {'height': 3, 'width': 5, 'encoding': 'bgr8', 'step': 15, 'data': bytes(45)}
    fields.update(kwargs)
    with pytest.raises(ImageFormatError, match=message):
        image_fields_to_bgr(**fields)


def test_odd_width_yuv_rejected():
    with pytest.raises(ImageFormatError, match='even width'):
        image_fields_to_bgr(1, 3, 'yuv422', 6, bytes(6))


def test_encoding_bad_arrays_raise():
    with pytest.raises(ImageFormatError, match='cannot encode'):
        bgr_to_image_fields(_bgr(), 'mono16')
    with pytest.raises(ImageFormatError, match='uint8 BGR'):
        bgr_to_image_fields(_bgr().astype(np.float32))
    with pytest.raises(ImageFormatError, match='uint8 BGR'):
        bgr_to_image_fields(_bgr()[..., 0])


def test_image_format_error_is_value_error():
    assert issubclass(ImageFormatError, ValueError)


# Every encoding against OpenCV and against ground truth ------------------------------------

#: The OpenCV conversion each encoding must agree with; Bayer as cv_bridge maps it (OpenCV
#: names a pattern by the 2nd and 3rd pixel of its 2nd row, ROS by its top-left 2 x 2 tile).
OPENCV_TO_BGR = {
    'bgr8': None, 'rgb8': cv2.COLOR_RGB2BGR, 'bgra8': cv2.COLOR_BGRA2BGR,
    'rgba8': cv2.COLOR_RGBA2BGR, 'mono8': cv2.COLOR_GRAY2BGR,
    'yuyv': cv2.COLOR_YUV2BGR_YUY2, 'yuv422_yuy2': cv2.COLOR_YUV2BGR_YUY2,
    'uyvy': cv2.COLOR_YUV2BGR_UYVY, 'yuv422': cv2.COLOR_YUV2BGR_UYVY,
    'bayer_rggb8': cv2.COLOR_BayerBG2BGR, 'bayer_bggr8': cv2.COLOR_BayerRG2BGR,
    'bayer_gbrg8': cv2.COLOR_BayerGR2BGR, 'bayer_grbg8': cv2.COLOR_BayerGB2BGR,
}

#: How each byte-per-channel encoding is written from BGR.
FROM_BGR = {'bgr8': None, 'rgb8': cv2.COLOR_BGR2RGB, 'bgra8': cv2.COLOR_BGR2BGRA,
            'rgba8': cv2.COLOR_BGR2RGBA, 'mono8': cv2.COLOR_BGR2GRAY}

#: Byte order of the two pixels of a 4:2:2 macropixel, by encoding (deprecated names too).
PACKED_422 = {'yuyv': 'YUYV', 'yuv422_yuy2': 'YUYV', 'uyvy': 'UYVY', 'yuv422': 'UYVY'}

#: Colours of the top-left 2 x 2 tile of each Bayer mosaic, row by row.
BAYER_TILE = {'bayer_rggb8': 'RGGB', 'bayer_bggr8': 'BGGR', 'bayer_gbrg8': 'GBRG',
              'bayer_grbg8': 'GRBG'}

BGR_INDEX = {'B': 0, 'G': 1, 'R': 2}
BAYER_PATCH = 5  # pixels; the image is tiled with flat patches of random colours


def _random_bgr(height, width, seed=1):
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def _bt601_to_bgr(y, u, v):
    """Convert limited-range BT.601 YCbCr (Y 16..235, Cb Cr 16..240) to BGR, rounded, clipped."""
    luma, cb, cr = 1.164 * (y - 16.0), u - 128.0, v - 128.0
    bgr = np.stack([luma + 2.018 * cb, luma - 0.391 * cb - 0.813 * cr, luma + 1.596 * cr], -1)
    return np.clip(np.round(bgr), 0, 255).astype(np.uint8)


def _packed_422(layout, height=4, width=6):
    """Pack random Y per pixel and U, V per pixel pair; return the bytes and the BGR they show."""
    rng = np.random.default_rng(2)
    y = rng.integers(16, 236, (height, width), dtype=np.uint8)
    u, v = rng.integers(16, 241, (2, height, width // 2), dtype=np.uint8)
    samples = {'Y0': y[:, 0::2], 'Y1': y[:, 1::2], 'U': u, 'V': v}
    order = ['Y0', 'U', 'Y1', 'V'] if layout == 'YUYV' else ['U', 'Y0', 'V', 'Y1']
    packed = np.stack([samples[name] for name in order], -1).reshape(height, width, 2)
    return packed, _bt601_to_bgr(y, u.repeat(2, axis=1), v.repeat(2, axis=1))


def _flat_patches(height=13, width=19):
    """Tile an image with flat BAYER_PATCH-sized patches; return it and the patch of each pixel."""
    rows, cols = np.arange(height) // BAYER_PATCH, np.arange(width) // BAYER_PATCH
    patch = rows[:, None] * (cols[-1] + 1) + cols[None, :]
    colours = _random_bgr(1, patch.max() + 1, seed=3)[0]
    return colours[patch], patch


def _bayer_mosaic(image, tile):
    """Keep, at each pixel, the one colour that the 2 x 2 ``tile`` (e.g. 'RGGB') puts there."""
    mosaic = np.empty(image.shape[:2], np.uint8)
    for index, colour in enumerate(tile):
        row, col = divmod(index, 2)
        mosaic[row::2, col::2] = image[row::2, col::2, BGR_INDEX[colour]]
    return mosaic


def _interior(patch):
    """Mark the pixels whose 3 x 3 neighbourhood lies in their patch (and so in the image)."""
    padded = np.pad(patch, 1, constant_values=-1)
    height, width = patch.shape
    return np.all([padded[1 + dr:1 + dr + height, 1 + dc:1 + dc + width] == patch
                   for dr in (-1, 0, 1) for dc in (-1, 0, 1)], axis=0)


def _ground_truth(encoding):
    """Return pixels in ``encoding``, the BGR image they show, where it is known, tolerance."""
    if encoding in PACKED_422:
        pixels, truth = _packed_422(PACKED_422[encoding])
        return pixels, truth, np.ones(truth.shape[:2], bool), 1
    if encoding in BAYER_TILE:
        truth, patch = _flat_patches()
        return _bayer_mosaic(truth, BAYER_TILE[encoding]), truth, _interior(patch), 0
    image = _random_bgr(5, 6)
    code = FROM_BGR[encoding]
    pixels = image if code is None else cv2.cvtColor(image, code)
    truth = cv2.cvtColor(pixels, cv2.COLOR_GRAY2BGR) if encoding == 'mono8' else image
    return pixels, truth, np.ones(truth.shape[:2], bool), 0


def _rows(pixels, padding=0):
    """Return ``data`` and ``step`` of ``pixels`` with ``padding`` junk bytes after each row."""
    rows = pixels.reshape(pixels.shape[0], -1)
    junk = np.full((rows.shape[0], padding), 0xA5, np.uint8)
    return np.hstack([rows, junk]).tobytes(), rows.shape[1] + padding


def _decode(pixels, encoding, padding=0):
    data, step = _rows(pixels, padding)
    return image_fields_to_bgr(pixels.shape[0], pixels.shape[1], encoding, step, data)


def _max_error(decoded, truth, known):
    return int(np.abs(decoded.astype(int) - truth.astype(int))[known].max())


def test_every_supported_encoding_is_tested():
    assert set(OPENCV_TO_BGR) == set(BYTES_PER_PIXEL)
    assert set(FROM_BGR) | set(PACKED_422) | set(BAYER_TILE) == set(BYTES_PER_PIXEL)


@pytest.mark.parametrize('padding', [0, 3])
@pytest.mark.parametrize('encoding', sorted(OPENCV_TO_BGR))
def test_decodes_as_opencv_and_as_ground_truth(encoding, padding):
    pixels, truth, known, tolerance = _ground_truth(encoding)
    decoded = _decode(pixels, encoding, padding)
    assert decoded.shape == truth.shape and decoded.dtype == np.uint8
    assert decoded.flags.c_contiguous
    code = OPENCV_TO_BGR[encoding]
    np.testing.assert_array_equal(decoded, pixels if code is None else cv2.cvtColor(pixels, code))
    assert _max_error(decoded, truth, known) <= tolerance


def test_bayer_ground_truth_covers_every_patch():
    _, patch = _flat_patches()
    assert set(patch[_interior(patch)]) == set(patch.ravel())


@pytest.mark.parametrize('encoding', sorted(BAYER_TILE))
def test_bayer_mosaic_decoded_with_another_pattern_is_wrong(encoding):
    """The three wrong OpenCV codes include the one named like the ROS pattern (rggb: RG)."""
    pixels, truth, known, _ = _ground_truth(encoding)
    for other in sorted(set(BAYER_TILE) - {encoding}):
        assert _max_error(_decode(pixels, other), truth, known) > 50, other


@pytest.mark.parametrize('encoding, other', [('yuyv', 'uyvy'), ('uyvy', 'yuyv')])
def test_422_bytes_decoded_with_the_other_layout_are_wrong(encoding, other):
    pixels, truth, known, _ = _ground_truth(encoding)
    assert _max_error(_decode(pixels, other), truth, known) > 50


def test_smallest_bayer_image_decodes():
    colour = np.array([40, 120, 200], np.uint8)  # B, G, R
    mosaic = _bayer_mosaic(np.tile(colour, (3, 3, 1)), 'RGGB')
    np.testing.assert_array_equal(_decode(mosaic, 'bayer_rggb8'), np.tile(colour, (3, 3, 1)))


@pytest.mark.parametrize('height, width', [(2, 8), (8, 2), (1, 1)])
def test_bayer_too_small_to_demosaic_rejected(height, width):
    # OpenCV would return an all-black image here instead of failing.
    with pytest.raises(ImageFormatError, match='at least 3 x 3 pixels'):
        image_fields_to_bgr(height, width, 'bayer_grbg8', width, bytes(height * width))


@pytest.mark.parametrize('encoding', sorted(PACKED_422))
def test_odd_width_422_rejected_under_every_name(encoding):
    with pytest.raises(ImageFormatError, match=f'{encoding} needs an even width'):
        image_fields_to_bgr(2, 5, encoding, 10, bytes(20))


# CompressedImage ----------------------------------------------------------------------------

def _smooth_bgr(height=24, width=32):
    """Make a smooth colour image, which JPEG keeps within a few grey levels."""
    rows, cols = np.mgrid[0:height, 0:width]
    return np.stack([8 * rows, 7 * cols, 200 - 3 * rows - 2 * cols], -1).astype(np.uint8)


def _encoded(extension, image):
    ok, coded = cv2.imencode(extension, image)
    assert ok
    return coded.tobytes()


def _check_bgr(decoded, shape):
    assert decoded.shape == shape + (3,) and decoded.dtype == np.uint8
    assert decoded.flags.c_contiguous and decoded.flags.owndata


@pytest.mark.parametrize('format_', [
    'jpeg', 'jpg', 'bgr8; jpeg compressed bgr8', 'bgra8; jpeg compressed bgr8',
    # The plugin converts colour sources to bgr8 before coding: no channel swap on decoding.
    'rgb8; jpeg compressed bgr8', 'yuv422_yuy2; jpeg compressed bgr8'])
def test_jpeg_round_trip(format_):
    image = _smooth_bgr()
    decoded = compressed_to_bgr(format_, _encoded('.jpg', image))
    _check_bgr(decoded, image.shape[:2])
    error = np.abs(decoded.astype(int) - image)
    assert error.mean() < 2 and error.max() <= 12


@pytest.mark.parametrize('format_', [
    'png', 'bgr8; png compressed bgr8', 'rgb8; png compressed bgr8',
    'rgba8; png compressed bgr8'])
def test_png_round_trip_is_exact(format_):
    image = _random_bgr(5, 7)
    decoded = compressed_to_bgr(format_, _encoded('.png', image))
    _check_bgr(decoded, (5, 7))
    np.testing.assert_array_equal(decoded, image)


@pytest.mark.parametrize('format_, extension', [
    ('mono8; png compressed ', '.png'), ('png', '.png'), ('mono8; jpeg compressed mono8', '.jpg'),
    ('bayer_rggb8; jpeg compressed mono8', '.jpg')])
def test_grey_image_becomes_grey_bgr(format_, extension):
    grey = cv2.cvtColor(_smooth_bgr(), cv2.COLOR_BGR2GRAY)
    decoded = compressed_to_bgr(format_, _encoded(extension, grey))
    _check_bgr(decoded, grey.shape)
    assert np.all(decoded == decoded[..., :1])
    assert np.abs(decoded[..., 0].astype(int) - grey).max() <= (0 if extension == '.png' else 12)


def test_sixteen_bit_png_is_reduced_to_eight_bits():
    grey = (np.arange(35, dtype=np.uint16).reshape(5, 7) * 1871)
    decoded = compressed_to_bgr('mono16; png compressed ', _encoded('.png', grey))
    np.testing.assert_array_equal(decoded[..., 1], grey >> 8)


def test_png_of_a_bayer_mosaic_is_demosaiced():
    # The plugin codes grey and Bayer sources as they are and leaves the payload name out.
    pixels, truth, known, _ = _ground_truth('bayer_gbrg8')
    decoded = compressed_to_bgr('bayer_gbrg8; png compressed ', _encoded('.png', pixels))
    np.testing.assert_array_equal(decoded, _decode(pixels, 'bayer_gbrg8'))
    assert _max_error(decoded, truth, known) == 0


def test_tiff_keeps_the_source_encoding():
    image = _random_bgr(5, 7)
    rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    decoded = compressed_to_bgr('rgb8; tiff compressed ', _encoded('.tiff', rgb))
    np.testing.assert_array_equal(decoded, image)


@pytest.mark.parametrize('wrap', [bytes, bytearray, lambda raw: array.array('B', raw), list])
def test_compressed_data_types_accepted(wrap):
    image = _random_bgr(4, 6)
    np.testing.assert_array_equal(compressed_to_bgr('png', wrap(_encoded('.png', image))), image)


def test_compressed_result_does_not_alias_message_buffer():
    buffer = bytearray(_encoded('.png', _random_bgr(4, 6)))
    compressed_to_bgr('png', buffer)[:] = 0
    assert buffer == bytearray(_encoded('.png', _random_bgr(4, 6)))


@pytest.mark.parametrize('format_', [
    '16UC1; compressedDepth png', '32FC1; compressedDepth', '16UC1; compressedDepth rvl',
    'theora', 'h264', '', 'JPEG', 'bgr8; jpeg', 'bgr8; jpeg bgr8', 'bgr8; jpeg compressed bgr8 x'])
def test_unknown_compressed_format_rejected(format_):
    with pytest.raises(ImageFormatError, match=f'unsupported compressed image format {format_!r}'):
        compressed_to_bgr(format_, _encoded('.png', _random_bgr(4, 6)))


@pytest.mark.parametrize('data', [b'not an image at all', bytes(100), b'', [], b'\x89PNG\r\n'])
@pytest.mark.parametrize('format_', ['jpeg', 'rgb8; png compressed bgr8',
                                     'bayer_rggb8; png compressed '])
def test_undecodable_compressed_data_rejected(format_, data):
    with pytest.raises(ImageFormatError, match=f'cannot decode .* {format_!r} image'):
        compressed_to_bgr(format_, data)


def test_compressed_payload_that_cannot_become_bgr_rejected():
    depth = np.arange(12, dtype=np.uint16).reshape(3, 4)
    with pytest.raises(ImageFormatError, match="cannot convert the '16UC1' pixels"):
        compressed_to_bgr('16UC1; tiff compressed ', _encoded('.tiff', depth))
    grey = np.zeros((3, 4), np.uint8)
    with pytest.raises(ImageFormatError, match='must hold 3-channel uint8 pixels, got 1-channel'):
        compressed_to_bgr('rgb8; tiff compressed ', _encoded('.tiff', grey))
    with pytest.raises(ImageFormatError, match='bytes-like'):
        compressed_to_bgr('png', 3.5)
