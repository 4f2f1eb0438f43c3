"""
camera_node's ``position_fraction``: where between a two-colour marker's patches the robot is.

An overhead camera maps the floor affinely, so the image point
``rear + f * (front - rear)`` of the patch centroids is the projection of the floor point
``f`` of the way from the rear disc centre to the front one.
"""

import numpy as np
import pytest

from visual_tracking.core.camera import GroundPlaneCamera, homography_from_camera, intrinsic_matrix
from visual_tracking.vision.pipeline import MarkerPipeline, PipelineConfig
from visual_tracking.vision.render import SceneRenderer, TwoColourMarker

OVERHEAD = homography_from_camera(intrinsic_matrix(600.0, 600.0, 320.0, 240.0),
                                  [0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
MARKER = TwoColourMarker()  # red front, blue rear disc: the pipeline's default HSV bounds
POSE = (0.2, -0.1, 0.7)


def floor_point(fraction):
    """Floor point (m) ``fraction`` of the way from the rear to the front disc centre."""
    heading = np.array([np.cos(POSE[2]), np.sin(POSE[2])])
    return np.array(POSE[:2]) + (fraction - 0.5) * MARKER.separation_m * heading


def detect(image, fraction):
    """Return the two-colour pipeline's point (px) in ``image`` with ``position_fraction``."""
    pipeline = MarkerPipeline(PipelineConfig(marker_type='two_colour',
                                             position_fraction=fraction, tracking=False))
    detection = pipeline.process(image)
    assert detection.found, detection.reason
    return detection.position


def test_fractions_0_and_1_give_the_rear_and_front_patch_centres():
    image = SceneRenderer(OVERHEAD, seed=3).render(POSE, MARKER).image
    camera = GroundPlaneCamera(OVERHEAD)
    for fraction in (0.0, 1.0):
        # The patches are 30 px apart; each centroid is within 0.2 px of its disc centre.
        np.testing.assert_allclose(detect(image, fraction),
                                   camera.project(floor_point(fraction)), atol=0.2)


@pytest.mark.parametrize('fraction', [-0.5, 0.25, 0.5, 0.8, 1.5])
def test_position_fraction_moves_the_point_along_the_rear_to_front_vector(fraction):
    image = SceneRenderer(OVERHEAD, seed=3).render(POSE, MARKER).image
    rear, front = detect(image, 0.0), detect(image, 1.0)
    np.testing.assert_allclose(detect(image, fraction), rear + fraction * (front - rear),
                               atol=1e-9)


@pytest.mark.ros
def test_the_camera_node_passes_position_fraction_to_the_pipeline():
    from visual_tracking.nodes.camera_node import CAMERA_PARAMETERS, pipeline_config
    values = {spec.name: spec.default for spec in CAMERA_PARAMETERS}
    values.update(marker_type='two_colour', position_fraction=0.8, homography=None)
    pipeline = MarkerPipeline(pipeline_config(values))
    assert pipeline.detector.position_fraction == 0.8
