"""
vt-bench-detect: timing and accuracy of the marker detectors on synthetic frames.

Timing: median and 99th percentile per frame, single thread, at 640x480 and 1280x720, for
the full-frame search, the tracking-window search and a plain full-resolution pipeline
(HSV -> inRange -> connectedComponentsWithStats -> largest component) on the same frames.
Accuracy: centroid error against the projected marker centre ``H (x, y)`` on a tilted
rig with noise, blur, lighting changes and similar-colour clutter; the perspective bias
(projected centre minus true patch centroid) is reported separately; heading error of
the two-colour marker; detection rate.

``--robots [N ...]`` times a team instead (default 1, 3 and 6 robots; 1 is always timed, as
the reference): N colour-patch robots, hues ``180 / N`` OpenCV units apart, each driving a
circle on the same rig, at both resolutions. Per frame (median, 95th percentile) with
tracking on and off: one TeamPipeline.process, and N separate MarkerPipeline.process calls
on the same frame, their ratio, and the team's cost over one robot's.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
import sys
import time

import cv2
import numpy as np

from visual_tracking.bench.report import add_json_option, report
from visual_tracking.core.camera import homography_from_camera, intrinsic_matrix
from visual_tracking.vision.detection import ColourPatchDetector, ColourPatchParameters
from visual_tracking.vision.hsv import HsvRange, HsvThreshold
from visual_tracking.vision.patch import PatchGate
from visual_tracking.vision.pipeline import MarkerPipeline, PipelineConfig
from visual_tracking.vision.render import (DiscMarker, SceneRenderer, similar_colour_clutter,
                                           TwoColourMarker)
from visual_tracking.vision.team import TeamPipeline
from visual_tracking.vision.two_colour import TwoColourDetector

RED = (40, 40, 210)
BLUE = (200, 120, 30)
RED_RANGE = HsvRange(170, 8, 120, 255, 60, 255)
BLUE_RANGE = HsvRange(95, 115, 120, 255, 60, 255)
REGION = (-0.9, 0.9, -0.6, 0.6)
#: Team robots: counts beyond this leave hue ranges too narrow for the noise.
MAX_ROBOTS = 12
DEFAULT_ROBOTS = (1, 3, 6)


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


def _interleaved_timings(functions: dict, frames: list, repeats: int) -> dict:
    """
    Time each function per frame (ms: median, p95, p99), by name.

    The functions run in turn on each frame, in reversed order every other pass, so that a
    change of the machine's load during the run affects them alike.
    """
    samples: dict = {name: [] for name in functions}
    for repeat in range(repeats):
        order = list(functions.items())[::-1 if repeat % 2 else 1]
        for frame in frames:
            for name, function in order:
                start = time.perf_counter()
                function(frame)
                samples[name].append(time.perf_counter() - start)
    result = {}
    for name, values in samples.items():
        values = np.array(values) * 1e3
        result[name] = {'median_ms': float(np.median(values)),
                        'p95_ms': float(np.percentile(values, 95)),
                        'p99_ms': float(np.percentile(values, 99))}
    return result


def _timings(function, frames: list, repeats: int) -> dict:
    return _interleaved_timings({'': function}, frames, repeats)['']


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


def team_configs(count: int, width: int, tracking: bool) -> dict[str, tuple]:
    """
    Make ``count`` colour-patch robots: name -> (PipelineConfig, marker colour BGR).

    Hues ``180 / count`` apart (OpenCV units, the first at red 0), each range +-8 or, for
    many robots, 1 short of half the spacing, so no two ranges overlap.
    """
    spacing = 180.0 / count
    half = min(8, int(spacing / 2) - 1)
    team_gate = gate(width)
    robots = {}
    for index in range(count):
        hue = int(round(index * spacing))
        colour = cv2.cvtColor(np.uint8([[[hue, 200, 210]]]), cv2.COLOR_HSV2BGR)[0, 0]
        config = PipelineConfig(
            hsv_min=((hue - half) % 180, 120, 60), hsv_max=((hue + half) % 180, 255, 255),
            min_area_px=team_gate.min_area_px, max_area_px=team_gate.max_area_px,
            min_fill_ratio=team_gate.min_fill_ratio, max_elongation=team_gate.max_elongation,
            tracking=tracking)
        robots[f'robot{index}'] = (config, tuple(int(c) for c in colour))
    return robots


def team_frames(width: int, height: int, robots: dict, frames: int) -> list:
    """
    Render the robots, each driving an 8 cm circle about its place on an ellipse (m).

    One lap in ``frames`` frames, so repeated passes continue smoothly (tracking stays on).
    """
    renderer = SceneRenderer(rig(width, height), (width, height), noise_sigma=3.0,
                             blur_sigma_px=0.8, seed=3)
    count = len(robots)
    places = [(0.6 * np.cos(2 * np.pi * index / count), 0.35 * np.sin(2 * np.pi * index / count))
              for index in range(count)]
    images = []
    for step in range(frames):
        angle = 2 * np.pi * step / frames
        colours = [colour for _, colour in robots.values()]
        placements = [((x + 0.08 * np.cos(angle + index), y + 0.08 * np.sin(angle + index),
                        angle + index + np.pi / 2), DiscMarker(0.04, colour))
                      for index, ((x, y), colour) in enumerate(zip(places, colours))]
        images.append(renderer.render_scene(placements).image)
    return images


def _one_by_one(pipelines: list) -> Callable:
    """Run each pipeline on the frame in turn, as one camera node per robot would."""
    return lambda image: [pipeline.process(image) for pipeline in pipelines]


def time_team(width: int, height: int, counts: Sequence[int], frames: int, repeats: int
              ) -> dict:
    """Team vs separate pipelines (ms per frame) and the found rate, by count and search."""
    result = {}
    for count in counts:
        images = team_frames(width, height, team_configs(count, width, True), frames)
        for search, tracking in (('tracking', True), ('full_frame', False)):
            configs = {name: config for name, (config, _) in
                       team_configs(count, width, tracking).items()}
            team = TeamPipeline(configs)
            found = np.mean([detection.found for image in images
                             for detection in team.process(image).values()])
            separate = [MarkerPipeline(config) for config in configs.values()]
            case = _interleaved_timings({'team': team.process,
                                         'separate': _one_by_one(separate)}, images, repeats)
            case['found_rate'] = float(found)
            case['separate_over_team'] = (case['separate']['median_ms']
                                          / case['team']['median_ms'])
            result.setdefault(str(count), {})[search] = case
    for cases in result.values():
        for search, case in cases.items():
            case['team_over_one_robot'] = (case['team']['median_ms']
                                           / result['1'][search]['team']['median_ms'])
    return result


def _team_table(timing: dict) -> str:
    lines = [f'{"resolution":<11}{"robots":>6}  {"search":<11}{"team ms":>8}{"p95":>7}'
             f'{"separate":>10}{"p95":>7}{"sep/team":>10}{"team/1":>8}{"found":>7}']
    for resolution, counts in timing.items():
        for count, cases in counts.items():
            for search, case in cases.items():
                team, separate = case['team'], case['separate']
                lines.append(f'{resolution:<11}{count:>6}  {search:<11}{team["median_ms"]:>8.3f}'
                             f'{team["p95_ms"]:>7.3f}{separate["median_ms"]:>10.3f}'
                             f'{separate["p95_ms"]:>7.3f}{case["separate_over_team"]:>9.2f}x'
                             f'{case["team_over_one_robot"]:>7.2f}x{case["found_rate"]:>7.3f}')
    return '\n'.join(lines)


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
    add_json_option(parser)
    parser.add_argument('--robots', type=int, nargs='*', action='extend', metavar='N',
                        help='time a team of N robots instead (a list, or repeated; alone: '
                        f'{" ".join(map(str, DEFAULT_ROBOTS))}; 1 is always timed)')
    args = parser.parse_args(argv)
    if args.frames < 1 or args.repeats < 1:
        parser.error('--frames and --repeats must be >= 1')
    if args.robots is not None and not all(1 <= count <= MAX_ROBOTS for count in args.robots):
        parser.error(f'--robots takes counts in 1..{MAX_ROBOTS}')
    cv2.setNumThreads(1)
    sizes = ((640, 480), (1280, 720))
    if args.robots is None:
        timing = {f'{width}x{height}': time_resolution(width, height, args.frames, args.repeats)
                  for width, height in sizes}
        errors = accuracy(max(args.frames, 200))
        print(_table(timing, errors))
        results = {'timing': timing, 'accuracy': errors}
    else:
        counts = sorted({1, *(args.robots or DEFAULT_ROBOTS)})
        team = {f'{width}x{height}': time_team(width, height, counts, args.frames,
                                               args.repeats) for width, height in sizes}
        print(_team_table(team))
        results = {'team': team}
    return report('vt-bench-detect', results, args.json)


if __name__ == '__main__':
    sys.exit(main())
