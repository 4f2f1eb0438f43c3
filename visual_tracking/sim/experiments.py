"""
The paper's three simulation experiments (section 5, Tables 1-3) on a scenario.

Each experiment varies one thing of the scenario and repeats every variant with seeds
``seed, seed + 1, ...``; a row of a table is the mean of the metrics over the repeats.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from visual_tracking.core.camera import estimate_homography, GroundPlaneCamera
from visual_tracking.sim.simulator import Experiment, simulate, SimulationResult

METRIC_NAMES = ('SSE', 'SAE', 'SSdU_v', 'SAdU_v', 'SSdU_w', 'SAdU_w')

#: The paper's own tables, for comparison (same column order as METRIC_NAMES).
PAPER_TABLES = {
    'table1': {
        'Min': (129.1, 1094, 0.1203, 1.671, 10.16, 111.6),
        'Mean': (151.5, 1505, 0.183, 2.085, 11.87, 120.2),
        'Max': (200.4, 2519, 0.3206, 2.954, 16.14, 131.7),
    },
    'table2': {
        1: (270.1, 2439, 0.09405, 1.344, 4.641, 37.36),
        2: (129.5, 1049, 0.1724, 2.042, 14.34, 148.3),
        3: (179.4, 1356, 0.1054, 1.493, 5.644, 57.62),
        4: (147.2, 1093, 0.1245, 1.66, 7.746, 83.08),
        5: (132.4, 988.7, 0.1416, 1.783, 9.807, 104.9),
        6: (127.9, 992.7, 0.1566, 1.902, 11.88, 122.8),
        7: (127.8, 1000, 0.1644, 1.975, 12.74, 132.9),
        8: (129.3, 1039, 0.1685, 2.028, 13.85, 143.5),
        9: (130.2, 1066, 0.1721, 2.047, 14.01, 146.3),
        10: (130.4, 1076, 0.1752, 2.058, 14.07, 147.5),
    },
    'table3': {
        0.0: (123.8, 769.8, 0.1339, 1.562, 6.109, 37.81),
        0.5: (124.1, 778.5, 0.1353, 1.583, 6.629, 50.78),
        1.0: (124.7, 824.3, 0.1398, 1.649, 8.056, 74.76),
        1.5: (125.9, 896, 0.1472, 1.759, 9.807, 98.07),
        2.0: (127.7, 962.6, 0.1527, 1.839, 11.15, 114.7),
        2.5: (133, 1137, 0.1663, 2.071, 14.48, 150.7),
        3.0: (137.6, 1268, 0.1771, 2.223, 16.08, 174.6),
    },
}


@dataclass
class Variant:
    """One setting of the varied quantity, with the runs made for it."""

    label: float | int | str
    experiment: Experiment
    runs: list[SimulationResult] = dataclasses.field(default_factory=list)

    def mean(self) -> dict[str, float]:
        """Metrics averaged over the runs."""
        return {name: float(np.mean([run.metrics[name] for run in self.runs]))
                for name in METRIC_NAMES}


def perturbed_homographies(camera: GroundPlaneCamera, image_size: tuple[int, int],
                           count: int, corner_deviation: float,
                           rng: np.random.Generator) -> list[np.ndarray]:
    """
    Homographies as a calibration with errors would give them (Fig. 3b).

    The image corners of the visible floor are displaced by Gaussian errors of
    ``corner_deviation`` px and a homography is fitted to the displaced corners and the
    true floor corners: each result is one thin quadrilateral of Fig. 3b.
    """
    width, height = image_size
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    floor = camera.back_project(corners)
    return [estimate_homography(corners + corner_deviation * rng.standard_normal((4, 2)),
                                floor).homography
            for _ in range(count)]


def table1_variants(experiment: Experiment, rng: np.random.Generator,
                    count: int = 10, corner_deviation: float = 12.0,
                    image_size: tuple[int, int] = (640, 480)) -> list[Variant]:
    """Table 1: the controller believes one of ``count`` perturbed homographies."""
    return [Variant(index + 1, dataclasses.replace(
        experiment, controller_camera=GroundPlaneCamera(homography)))
        for index, homography in enumerate(perturbed_homographies(
            experiment.true_camera, image_size, count, corner_deviation, rng))]


def table2_variants(experiment: Experiment, horizons=range(1, 11)) -> list[Variant]:
    """Table 2: prediction horizons ``h = 1..10``, true homography."""
    return [Variant(h, dataclasses.replace(
        experiment, controller_camera=experiment.true_camera,
        controller=dataclasses.replace(experiment.controller, horizon=h)))
        for h in horizons]


def table3_variants(experiment: Experiment,
                    variances=(0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0)) -> list[Variant]:
    """Table 3: measurement noise variances ``sigma^2`` (px^2), true homography."""
    return [Variant(variance, dataclasses.replace(
        experiment, controller_camera=experiment.true_camera, noise_variance=variance))
        for variance in variances]


def run_variants(variants: list[Variant], repeats: int, seed: int,
                 progress: Callable[[int, int], None] | None = None) -> list[Variant]:
    """Simulate every variant ``repeats`` times; the same seeds for every variant."""
    total, done = len(variants) * repeats, 0
    for variant in variants:
        for repeat in range(repeats):
            variant.runs.append(simulate(variant.experiment,
                                         np.random.default_rng(seed + repeat)))
            done += 1
            if progress is not None:
                progress(done, total)
    return variants


def summary_rows(table: str, variants: list[Variant]) -> list[tuple[str, dict[str, float]]]:
    """Rows as the paper prints them: per variant, or min/mean/max over variants (Table 1)."""
    means = [variant.mean() for variant in variants]
    if table == 'table1':
        return [(label, {name: float(reduce([m[name] for m in means])) for name in METRIC_NAMES})
                for label, reduce in (('Min', np.min), ('Mean', np.mean), ('Max', np.max))]
    return [(str(variant.label), mean) for variant, mean in zip(variants, means)]
