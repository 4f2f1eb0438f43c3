"""
vt-bench-detect: timing and accuracy of the marker detectors on synthetic frames.

Timing: median and 99th percentile per frame, single thread, at 640x480 and 1280x720, for
the full-frame search, the tracking-window search and a plain full-resolution pipeline
(HSV -> inRange -> connectedComponentsWithStats -> largest component) on the same frames.
Accuracy: centroid error against the projected marker centre ``H (x, y)`` on a tilted
rig with noise, blur, lighting changes and similar-colour clutter; the perspective bias
(projected centre minus true patch centroid) is reported separately; heading error of
the two-colour marker; detection rate.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import sys
import time

import cv2
import numpy as np

from visual_tracking.core.camera import homography_from_camera, intrinsic_matrix
from visual_tracking.vision.detection import ColourPatchDetector, ColourPatchParameters
from visual_tracking.vision.hsv import HsvRange, HsvThreshold
from visual_tracking.vision.patch import PatchGate
from visual_tracking.vision.render import (DiscMarker, SceneRenderer, similar_colour_clutter,
                                           TwoColourMarker)
from visual_tracking.vision.two_colour import TwoColourDetector

RED = (40, 40, 210)
BLUE = (200, 120, 30)
RED_RANGE = HsvRange(170, 8, 120, 255, 60, 255)
BLUE_RANGE = HsvRange(95, 115, 120, 255, 60, 255)
REGION = (-0.9, 0.9, -0.6, 0.6)


def rig(width: int, height: int) -> np.ndarray:
    """Tilted rig: 2.3 m up, 1.3 m behind the origin (29 deg tilt), f = 0.94 * width px."""
    focal = 600.0 * width / 640.0
    intrinsics = intrinsic_matrix(focal, focal, width / 2.0, height / 2.0)
    return homography_from_camera(intrinsics, [0.0, -1.3, 2.3], [0.0, 0.0, 0.0])


def gate(width: int) -> PatchGate:
    """Area gate for the 4 cm disc (~260 px at 640 wide), scaled with resolution."""
    scale = (width / 640.0) ** 2
    return PatchGate(min_area_px=60 * scale, max_area_px=1500 * scale, min_fill_ratio=0.5,
                     max_elongation=2.5)


class PlainPipeline:
    """Reference: full-frame HSV, inRange, connected components, largest component."""

    def __init__(self, hsv_range: HsvRange) -> None:
        self._threshold = HsvThreshold(hsv_range)

    def detect(self, image: np.ndarray) -> np.ndarray | None:
        """Centroid (px) of the largest in-range component, or None."""
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        mask = self._threshold(hsv, np.empty(hsv.shape[:2], np.uint8))
        count, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if count < 2:
            return None
        return centroids[1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))]


def _poses(count: int, clutter: list, rng: np.random.Generator) -> list:
    poses = []
    while len(poses) < count:
        pose = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)])
        if all(np.hypot(*(pose[:2] - patch.centre_m)) > patch.footprint_radius_m + 0.12
               for patch in clutter):
            poses.append(pose)
    return poses


def _timings(function, frames: list, repeats: int) -> dict:
    samples = []
    for _ in range(repeats):
        for frame in frames:
            start = time.perf_counter()
            function(frame)
            samples.append(time.perf_counter() - start)
    samples = np.array(samples) * 1e3
    return {'median_ms': float(np.median(samples)), 'p99_ms': float(np.percentile(samples, 99))}


def time_resolution(width: int, height: int, frames: int, repeats: int) -> dict:
    """Time full-frame, window and plain search (ms) on one set of cluttered frames."""
    homography = rig(width, height)
    clutter = similar_colour_clutter(RED, REGION, count=12, seed=1)
    renderer = SceneRenderer(homography, (width, height), clutter=clutter, noise_sigma=3.0,
                             blur_sigma_px=0.8, seed=1)
    rng = np.random.default_rng(1)
    rendered = [renderer.render(pose, DiscMarker(0.04, RED))
                for pose in _poses(frames, clutter, rng)]
    images = [frame.image for frame in rendered]
    detector = ColourPatchDetector(ColourPatchParameters(RED_RANGE, gate(width)))
    windows = {}
    for frame in rendered:
        u, v = frame.truth.centre_px
        # The tracker's window: 1.5 x marker radius + 24 px motion margin (tracking.py).
        half = 1.5 * 12.0 * width / 640.0 + 24.0
        windows[id(frame.image)] = (u - half, v - half, u + half + 1, v + half + 1)
    plain = PlainPipeline(RED_RANGE)
    result = {
        'full_frame': _timings(detector.detect, images, repeats),
        'window': _timings(lambda image: detector.detect(image, windows[id(image)]), images,
                           repeats),
        'plain': _timings(plain.detect, images, repeats),
        'render': _timings(lambda pose: renderer.render(pose, DiscMarker(0.04, RED)),
                           _poses(frames, clutter, rng), repeats),
    }
    result['speedup_full_vs_plain'] = (result['plain']['median_ms']
                                       / result['full_frame']['median_ms'])
    return result


def accuracy(frames: int) -> dict:
    """Errors (px, rad) against ground truth on the cluttered, tilted 640x480 rig."""
    homography = rig(640, 480)
    clutter = similar_colour_clutter(RED, REGION, count=12, seed=2)
    renderer = SceneRenderer(homography, clutter=clutter, noise_sigma=3.0, blur_sigma_px=0.8,
                             seed=2)
    rng = np.random.default_rng(2)
    detector = ColourPatchDetector(ColourPatchParameters(RED_RANGE, gate(640)))
    two_colour = TwoColourDetector(ColourPatchParameters(RED_RANGE, gate(640)),
                                   ColourPatchParameters(BLUE_RANGE, gate(640)),
                                   max_separation_px=60.0)
    errors, biases, stds, headings = [], [], [], []
    found = found_two = 0
    for pose in _poses(frames, clutter, rng):
        gain, offset = rng.uniform(0.6, 1.3), rng.uniform(-20.0, 20.0)
        frame = renderer.render(pose, DiscMarker(0.04, RED), gain, offset)
        detection = detector.detect(frame.image)
        biases.append(frame.truth.centre_px - frame.truth.patch_centroid_px)
        if detection.found:
            found += 1
            errors.append(detection.position - frame.truth.centre_px)
            stds.append(detection.position_std_px)
        pair = renderer.render(pose, TwoColourMarker(0.03, 0.1, RED, BLUE), gain, offset)
        detection = two_colour.detect(pair.image)
        if detection.found:
            found_two += 1
            headings.append(np.angle(np.exp(1j * (detection.heading - pair.truth.heading_rad))))
    errors, biases = np.array(errors), np.array(biases)
    return {
        'frames': frames,
        'detection_rate': found / frames,
        'centroid_rms_px': float(np.sqrt(np.mean(np.sum(errors ** 2, axis=1)))),
        'centroid_rms_per_axis_px': float(np.sqrt(np.mean(errors ** 2))),
        'centroid_max_px': float(np.max(np.linalg.norm(errors, axis=1))),
        'predicted_std_per_axis_px': float(np.mean(stds)),
        'perspective_bias_mean_px': float(np.mean(np.linalg.norm(biases, axis=1))),
        'perspective_bias_max_px': float(np.max(np.linalg.norm(biases, axis=1))),
        'two_colour_detection_rate': found_two / frames,
        'two_colour_heading_rms_rad': float(np.sqrt(np.mean(np.square(headings)))),
    }


def _table(timing: dict, errors: dict) -> str:
    lines = [f'{"resolution":<11}{"search":<12}{"median ms":>10}{"p99 ms":>9}']
    for resolution, results in timing.items():
        for name in ('full_frame', 'window', 'plain', 'render'):
            lines.append(f'{resolution:<11}{name:<12}{results[name]["median_ms"]:>10.3f}'
                         f'{results[name]["p99_ms"]:>9.3f}')
        lines.append(f'{resolution:<11}{"speed-up":<12}'
                     f'{results["speedup_full_vs_plain"]:>9.1f}x  (plain / full_frame)')
    lines.append('')
    lines.extend(f'{name:<30}{value:.4g}' for name, value in errors.items())
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print a table and optionally write JSON."""
    parser = argparse.ArgumentParser(prog='vt-bench-detect', description=__doc__.split('\n')[0])
    parser.add_argument('--frames', type=int, default=50, help='distinct frames per case')
    parser.add_argument('--repeats', type=int, default=10, help='timing passes over them')
    parser.add_argument('--json', metavar='OUT', help='also write the results as JSON')
    args = parser.parse_args(argv)
    if args.frames < 1 or args.repeats < 1:
        parser.error('--frames and --repeats must be >= 1')
    cv2.setNumThreads(1)
    timing = {f'{width}x{height}': time_resolution(width, height, args.frames, args.repeats)
              for width, height in ((640, 480), (1280, 720))}
    errors = accuracy(max(args.frames, 200))
    print(_table(timing, errors))
    if args.json:
        try:
            with open(args.json, 'w', encoding='utf-8') as stream:
                json.dump({'timing': timing, 'accuracy': errors}, stream, indent=2)
        except OSError as error:
            print(f'vt-bench-detect: cannot write {args.json}: {error}', file=sys.stderr)
            return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
