"""sensor_msgs/Image fields <-> numpy BGR, against hand-built byte layouts."""

import array

import numpy as np
import pytest

from visual_tracking.vision.image_conversion import (bgr_to_image_fields, image_fields_to_bgr,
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
    ({'encoding': 'bayer_rggb8'}, 'unsupported image encoding'),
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
