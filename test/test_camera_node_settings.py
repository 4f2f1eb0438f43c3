"""
camera_node's parameters, now generated from PipelineConfig's settings, are the same as before.

The tables below were captured from ``CAMERA_PARAMETERS`` while it was still written by hand
(each spec's name, ROS type, default, bounds, fixed length, read-only and requirement, and
the descriptor that ``ros2 param describe`` shows): they are the node's contract. The live
camera issue added ``image_transport``, ``floor_frame_id`` (and homography's use for
``floor_pose``), the soccer rig issue ``robots``, the real rig issue usb_cam's capture
settings, ``loop``, ``camera_info_url`` and ``distortion_model``.
"""

import pytest
from rclpy.parameter import Parameter

from visual_tracking.nodes.camera_node import CAMERA_PARAMETERS, CameraNode, pipeline_config
from visual_tracking.vision.pipeline import MarkerPipeline, PipelineConfig

pytestmark = pytest.mark.ros(domain_id=87)

#: name: (type, default, minimum, maximum, length, read_only, required)
EXPECTED = {
    'source': ('STRING', 'topic', None, None, None, True, False),
    'capture_rate': ('DOUBLE', 30.0, 0.1, 1000.0, None, True, False),
    'frame_id': ('STRING', 'camera', None, None, None, True, False),
    'image_transport': ('STRING', 'raw', None, None, None, True, False),
    'floor_frame_id': ('STRING', 'floor', None, None, None, True, False),
    'robots': ('STRING_ARRAY', [], None, None, None, True, False),
    'publish_debug_image': ('BOOL', False, None, None, None, False, False),
    'marker_type': ('STRING', 'colour_patch', None, None, None, True, False),
    'hsv_min': ('INTEGER_ARRAY', [170, 120, 60], 0, 255, 3, False, False),
    'hsv_max': ('INTEGER_ARRAY', [8, 255, 255], 0, 255, 3, False, False),
    'rear_hsv_min': ('INTEGER_ARRAY', [100, 120, 60], 0, 255, 3, False, False),
    'rear_hsv_max': ('INTEGER_ARRAY', [130, 255, 255], 0, 255, 3, False, False),
    'max_separation_px': ('DOUBLE', 60.0, 1.0, 100000.0, None, False, False),
    'position_fraction': ('DOUBLE', 0.5, -1.0, 2.0, None, False, False),
    'min_area_px': ('DOUBLE', 20.0, 1.0, 100000000.0, None, False, False),
    'max_area_px': ('DOUBLE', 20000.0, 1.0, 100000000.0, None, False, False),
    'min_fill_ratio': ('DOUBLE', 0.5, 0.0, 1.0, None, False, False),
    'max_elongation': ('DOUBLE', 3.0, 1.0, 1000.0, None, False, False),
    'open_px': ('INTEGER', 3, 0, 51, None, False, False),
    'coarse_factor': ('INTEGER', 4, 1, 16, None, False, False),
    'aruco_dictionary': ('STRING', 'DICT_4X4_50', None, None, None, False, False),
    'aruco_id': ('INTEGER', -1, -1, 100000, None, False, False),
    'tracking': ('BOOL', True, None, None, None, False, False),
    'motion_margin_px': ('DOUBLE', 24.0, 0.0, 10000.0, None, False, False),
    'undistort': ('BOOL', False, None, None, None, False, False),
    'camera_matrix': ('DOUBLE_ARRAY', [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], None, None,
                      9, False, False),
    'distortion': ('DOUBLE_ARRAY', [0.0, 0.0, 0.0, 0.0, 0.0], None, None, None, False, False),
    'distortion_model': ('STRING', 'plumb_bob', None, None, None, False, False),
    'image_width': ('INTEGER', 0, 0, 100000, None, True, False),
    'image_height': ('INTEGER', 0, 0, 100000, None, True, False),
    'pixel_format': ('STRING', '', None, None, None, True, False),
    'framerate': ('DOUBLE', 0.0, 0.0, 1000.0, None, True, False),
    'loop': ('BOOL', False, None, None, None, True, False),
    'camera_info_url': ('STRING', '', None, None, None, True, False),
    'marker_height': ('DOUBLE', 0.0, 0.0, 10.0, None, False, False),
    'homography': ('DOUBLE_ARRAY', [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], None, None, 9,
                   False, 'when marker_height > 0, or for floor_pose'),
    'camera_centre': ('DOUBLE_ARRAY', [0.0, 0.0, 1.0], None, None, 3, False, False),
}

#: name: (numeric range of the descriptor, its additional_constraints, its read_only)
DESCRIPTORS = {
    'source': (None, '', True),
    'capture_rate': ((0.1, 1000.0), '', True),
    'frame_id': (None, '', True),
    'image_transport': (None, '', True),
    'floor_frame_id': (None, '', True),
    'robots': (None, '', True),
    'publish_debug_image': (None, '', False),
    'marker_type': (None, '', True),
    'hsv_min': (None, 'exactly 3 values; each value in [0, 255]', False),
    'hsv_max': (None, 'exactly 3 values; each value in [0, 255]', False),
    'rear_hsv_min': (None, 'exactly 3 values; each value in [0, 255]', False),
    'rear_hsv_max': (None, 'exactly 3 values; each value in [0, 255]', False),
    'max_separation_px': ((1.0, 100000.0), '', False),
    'position_fraction': ((-1.0, 2.0), '', False),
    'min_area_px': ((1.0, 100000000.0), '', False),
    'max_area_px': ((1.0, 100000000.0), '', False),
    'min_fill_ratio': ((0.0, 1.0), '', False),
    'max_elongation': ((1.0, 1000.0), '', False),
    'open_px': ((0, 51), '', False),
    'coarse_factor': ((1, 16), '', False),
    'aruco_dictionary': (None, '', False),
    'aruco_id': ((-1, 100000), '', False),
    'tracking': (None, '', False),
    'motion_margin_px': ((0.0, 10000.0), '', False),
    'undistort': (None, '', False),
    'camera_matrix': (None, 'exactly 9 values', False),
    'distortion': (None, '', False),
    'distortion_model': (None, '', False),
    'image_width': ((0, 100000), '', True),
    'image_height': ((0, 100000), '', True),
    'pixel_format': (None, '', True),
    'framerate': ((0.0, 1000.0), '', True),
    'loop': (None, '', True),
    'camera_info_url': (None, '', True),
    'marker_height': ((0.0, 10.0), '', False),
    'homography': (None, 'required when marker_height > 0, or for floor_pose; exactly 9 values',
                   False),
    'camera_centre': (None, 'exactly 3 values', False),
}


def typed(value):
    """Return ``value`` with the type of every number beside it: ``0`` is not ``0.0`` here."""
    if isinstance(value, (list, tuple)):
        return [typed(element) for element in value]
    return (type(value).__name__, value)


def plain(config):
    """Return a config's fields by name, sequences as lists."""
    return {name: list(value) if isinstance(value, (list, tuple)) else value
            for name, value in vars(config).items()}


def row(spec):
    """Return a spec's contract, as in :data:`EXPECTED`."""
    return (spec.parameter_type().name, spec.default, spec.minimum, spec.maximum, spec.length,
            spec.read_only, spec.required)


def descriptor_row(descriptor):
    """Return a descriptor's range, constraints and read-only, as in :data:`DESCRIPTORS`."""
    ranges = list(descriptor.integer_range) or list(descriptor.floating_point_range)
    numbers = (ranges[0].from_value, ranges[0].to_value) if ranges else None
    return numbers, descriptor.additional_constraints, descriptor.read_only


def test_every_parameter_keeps_its_type_default_range_and_read_only():
    specs = {spec.name: spec for spec in CAMERA_PARAMETERS}
    assert len(specs) == len(CAMERA_PARAMETERS)  # no name declared twice
    assert sorted(specs) == sorted(EXPECTED)
    for name, expected in EXPECTED.items():
        assert typed(row(specs[name])) == typed(expected), name


def test_every_descriptor_is_unchanged():
    for spec in CAMERA_PARAMETERS:
        assert typed(descriptor_row(spec.descriptor())) == typed(DESCRIPTORS[spec.name]), (
            spec.name)


def test_marker_type_is_refused_unless_the_pipeline_knows_it():
    spec = {spec.name: spec for spec in CAMERA_PARAMETERS}['marker_type']
    for known in ('colour_patch', 'two_colour', 'aruco'):
        assert spec.reason_to_refuse(known) is None
    assert spec.reason_to_refuse('qr') == (
        "marker_type must be one of colour_patch, two_colour, aruco, got 'qr'")


def test_distortion_takes_every_length_the_pipeline_takes():
    spec = {spec.name: spec for spec in CAMERA_PARAMETERS}['distortion']
    for length in (0, 4, 5, 8, 12, 14, 7):
        assert spec.reason_to_refuse([0.0] * length) is None
    values = {spec.name: spec.default for spec in CAMERA_PARAMETERS}
    values.update(undistort=True, distortion=[0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                  homography=None)
    assert list(pipeline_config(values).distortion) == [0.1] + [0.0] * 7
    with pytest.raises(ValueError, match='distortion must have'):
        MarkerPipeline(pipeline_config(dict(values, distortion=[0.0] * 7)))


def test_the_defaults_give_the_default_pipeline():
    values = {spec.name: spec.default for spec in CAMERA_PARAMETERS}
    values['homography'] = None
    assert plain(pipeline_config(values)) == plain(PipelineConfig())


def test_the_node_declares_the_table(ros_session):
    session = ros_session
    node = session.add(CameraNode(context=session.context))
    for name, expected in EXPECTED.items():
        parameter = node.get_parameter_or(name)
        kind, default, *_, required = expected
        if required:
            assert parameter.type_ == Parameter.Type.NOT_SET, name
        elif default == []:
            # rclpy types an empty array as bytes: a names list is dynamically typed.
            assert list(parameter.value) == [], name
        else:
            assert parameter.type_.name == kind, name
            assert typed(list(parameter.value) if kind.endswith('ARRAY')
                         else parameter.value) == typed(default), name
        described = node.describe_parameter(name)
        assert typed(descriptor_row(described)) == typed(DESCRIPTORS[name]), name
    refused = node.set_parameters([Parameter('open_px', value=52),
                                   Parameter('marker_type', value='aruco')])
    assert [result.successful for result in refused] == [False, False]
    assert node.set_parameters([Parameter('open_px', value=5)])[0].successful
    assert node.pipeline.detector.parameters.open_px == 5
