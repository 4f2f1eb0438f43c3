"""
Closed-loop tests of Fig. 2: true unicycle, true camera, controller on image measurements.

Run with ``pytest -s`` to see the measured tracking errors.
"""

import numpy as np
import pytest

from visual_tracking.core.camera import (
    GroundPlaneCamera,
    homography_from_camera,
    intrinsic_matrix,
)
from visual_tracking.sim.simulator import Experiment, simulate


def tracking_error(result):
    """Return the true image distance |r(k) - p(k)| in px at every sample."""
    return np.linalg.norm(result.reference - result.true_image, axis=1)


def start_on_reference(camera, reference):
    """Return the pose on the floor under r(0), heading along rdot(0) (eq 12)."""
    position, velocity, _ = reference.evaluate(np.array(0.0))
    x, y = camera.back_project(position)
    return float(x), float(y), float(camera.heading(position, velocity))


def displaced_start(camera, reference):
    """Return a start 5 cm to the side and behind, 0.3 rad off: ~14 px from r(0) in the image."""
    x, y, heading = start_on_reference(camera, reference)
    return x + 0.05, y - 0.05, heading + 0.3


def test_perfect_measurements_from_the_reference_track_within_one_pixel(camera, reference, rng):
    experiment = Experiment(reference, camera, start_on_reference(camera, reference),
                            noise_variance=0.0, delay_steps=0)
    error = tracking_error(simulate(experiment, rng))
    print(f'\nperfect measurements: max {error.max():.3f} px, mean {error.mean():.3f} px')
    # Measured: max 0.793 px, mean 0.163 px. What remains is discretisation (a command held
    # over Ts = 0.1 s, Euler zeta); it halves with Ts (0.334 px at 0.05 s), so 1 px.
    assert error[0] < 1e-9
    assert error.max() < 1.0
    assert error.mean() < 0.3


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_noisy_delayed_measurements_from_a_displaced_start_converge(seed, camera, reference):
    experiment = Experiment(reference, camera, displaced_start(camera, reference),
                            noise_variance=2.0, delay_steps=2)  # the paper's section 5
    error = tracking_error(simulate(experiment, np.random.default_rng(seed)))
    late = error[len(error) // 2:]
    print(f'\nnoise 2 px^2, delay 2, seed {seed}: start {error[0]:.1f} px, '
          f'last half mean {late.mean():.2f} px, max {late.max():.2f} px')
    # Measured (seeds 0-4): start 14.4 px; last-half mean 1.03-1.39 px, max 2.2-3.8 px.
    # Noise sd 1.4 px filtered by the Kalman filter: the mean settles ~1 px, bound 2.5 px.
    assert error[0] > 10.0
    assert late.mean() < 2.5
    assert late.max() < 6.0
    assert error[20:40].mean() < 0.5 * error[0]  # converging within 2-4 s


def test_perturbed_controller_homography_still_converges(camera, reference, rng):
    # The controller believes a camera 10 cm off in position and aim, with 5 % focal errors.
    believed = GroundPlaneCamera(homography_from_camera(
        intrinsic_matrix(630.0, 570.0, 320.0, 240.0), [0.1, -1.3, 2.3], [0.1, 1.1, 0.0]))
    floor = camera.back_project(reference.derivative(np.linspace(0.0, reference.duration, 50)))
    mismatch = np.linalg.norm(believed.project(floor) - camera.project(floor), axis=1)
    assert mismatch.max() > 20.0  # the belief is wrong by more than 20 px on the path
    experiment = Experiment(reference, camera, displaced_start(camera, reference),
                            controller_camera=believed, noise_variance=2.0, delay_steps=2)
    error = tracking_error(simulate(experiment, rng))
    late = error[len(error) // 2:]
    print(f'\nperturbed H (mismatch up to {mismatch.max():.0f} px): last half mean '
          f'{late.mean():.2f} px, max {late.max():.2f} px')
    # The error is defined in the image, so a wrong H only changes the loop gain (Table 1).
    # Measured (4 seeds): mismatch 29 px, last-half mean 1.45-1.89 px, max 3.1-4.7 px.
    assert late.mean() < 3.0
    assert late.max() < 8.0
