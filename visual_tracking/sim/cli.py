"""Console scripts ``vt-simulate`` and ``vt-experiments`` (closed loop without ROS)."""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
import sys
from typing import Sequence

import numpy as np

from visual_tracking.file_schema import ScenarioError
from visual_tracking.paths import config_file
from visual_tracking.sim import experiments
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulator import simulate, SimulationError, SimulationResult

_HEADER = ('SSE px', 'SAE px', 'SSdU_v m/s', 'SAdU_v m/s', 'SSdU_w 1/s', 'SAdU_w 1/s')
#: Columns of ``vt-simulate --csv``: run index, s, px, px, px, px, m/s, rad/s.
CSV_COLUMNS = ('run', 't', 'reference_u', 'reference_v', 'true_u', 'true_v',
               'linear_velocity', 'angular_velocity')


def _format_row(label: str, values: Sequence[float]) -> str:
    return f'{label:>10} ' + ' '.join(f'{value:>11.4g}' for value in values)


def _header(first: str) -> str:
    return f'{first:>10} ' + ' '.join(f'{name:>11}' for name in _HEADER)


def _progress(done: int, total: int) -> None:
    width = 40
    filled = width * done // total
    sys.stderr.write(f'\r[{"#" * filled}{"." * (width - filled)}] {done}/{total}')
    if done == total:
        sys.stderr.write('\n')
    sys.stderr.flush()


def write_runs_csv(runs: Sequence[SimulationResult], path: str | Path) -> None:
    """
    Write the time series of ``runs`` to ``path`` as CSV, one row per run and sample.

    The columns are :data:`CSV_COLUMNS`: the run index (0..), the time t (s), the reference
    and the true (noise-free) image position (px), and the commands applied to the robot
    (m/s, rad/s). Floats are written in full precision (``repr``).
    """
    with open(path, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(CSV_COLUMNS)
        for index, run in enumerate(runs):
            for k in range(len(run.time)):
                values = (run.time[k], run.reference[k, 0], run.reference[k, 1],
                          run.true_image[k, 0], run.true_image[k, 1],
                          run.linear_velocity[k], run.angular_velocity[k])
                writer.writerow([str(index), *(repr(float(value)) for value in values)])


def simulate_main(argv: Sequence[str] | None = None) -> int:
    """``vt-simulate SCENARIO.yaml [--json OUT] [--csv OUT] [--plot OUT.png] [--set K=V]``."""
    parser = argparse.ArgumentParser(
        prog='vt-simulate', description='Run a scenario file `repeats` times and print the '
        "paper's metrics (eqs 64-65) per run and their mean.")
    parser.add_argument('scenario', help='scenario YAML (see config/paper_scenario.yaml)')
    parser.add_argument('--json', metavar='OUT', help='write the runs and the mean as JSON')
    parser.add_argument('--csv', metavar='OUT', help=(
        'write the time series as CSV, one row per run and sample; columns ' + ', '.join(
            CSV_COLUMNS) + ': run index (0..), t (s), reference and true (noise-free) image '
        'position (px), commands applied to the robot (m/s, rad/s)'))
    parser.add_argument('--plot', metavar='OUT.png', help='draw reference, robot and commands')
    parser.add_argument('--set', metavar='KEY=VALUE', action='append', default=[],
                        help='override a scenario key (dotted, e.g. '
                        'camera.heading_noise_variance=0.01); repeatable')
    args = parser.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario, args.set)
        runs = [simulate(scenario.experiment, np.random.default_rng(scenario.seed + repeat))
                for repeat in range(scenario.repeats)]
    except (ScenarioError, SimulationError) as error:
        print(f'vt-simulate: {error}', file=sys.stderr)
        return 2
    print(_header('run'))
    for index, run in enumerate(runs):
        print(_format_row(str(index), [run.metrics[name] for name in experiments.METRIC_NAMES]))
    mean = {name: float(np.mean([run.metrics[name] for run in runs]))
            for name in experiments.METRIC_NAMES}
    print(_format_row('mean', list(mean.values())))
    if args.json:
        Path(args.json).write_text(json.dumps(
            {'runs': [run.metrics for run in runs], 'mean': mean}, indent=2))
    if args.csv:
        try:
            write_runs_csv(runs, args.csv)
        except OSError as error:
            print(f'vt-simulate: {args.csv}: cannot write ({error.strerror})', file=sys.stderr)
            return 2
    if args.plot:
        from visual_tracking.sim.plots import plot_runs
        plot_runs(runs, args.plot, Path(args.scenario).stem)
    return 0


def _variants(table: str, scenario, rng: np.random.Generator):
    experiment = scenario.experiment
    if table == 'table1':
        return experiments.table1_variants(experiment, rng)
    if table == 'table2':
        return experiments.table2_variants(experiment)
    return experiments.table3_variants(experiment)


def experiments_main(argv: Sequence[str] | None = None) -> int:
    """``vt-experiments table1|table2|table3 [--json OUT] [--plots DIR]``."""
    parser = argparse.ArgumentParser(
        prog='vt-experiments', description="The paper's experiments: table1 (10 perturbed "
        'homographies), table2 (horizon h = 1..10), table3 (noise 0..3 px^2).')
    parser.add_argument('table', choices=('table1', 'table2', 'table3'))
    parser.add_argument('--scenario', default=None,
                        help='scenario YAML (default: the shipped paper scenario)')
    parser.add_argument('--repeats', type=int, default=None,
                        help="runs per row (default: the scenario's repeats)")
    parser.add_argument('--json', metavar='OUT', help='write rows, runs and paper values')
    parser.add_argument('--plots', metavar='DIR', help='write figures like Figs 3-5')
    args = parser.parse_args(argv)
    try:
        path = args.scenario or config_file('paper_scenario.yaml')
        scenario = load_scenario(path)
        repeats = scenario.repeats if args.repeats is None else args.repeats
        if repeats < 1:
            raise ScenarioError('--repeats must be >= 1')
        variants = _variants(args.table, scenario, np.random.default_rng(scenario.seed))
        experiments.run_variants(variants, repeats, scenario.seed, _progress)
    except (ScenarioError, SimulationError, FileNotFoundError) as error:
        print(f'vt-experiments: {error}', file=sys.stderr)
        return 2
    rows = experiments.summary_rows(args.table, variants)
    paper = experiments.PAPER_TABLES[args.table]
    first = {'table1': 'stat', 'table2': 'h', 'table3': 'sigma^2'}[args.table]
    print(f'{args.table}: {repeats} repeats per row; each row: ours, then the paper')
    print(_header(first))
    for label, values in rows:
        key = label if args.table == 'table1' else (
            int(label) if args.table == 'table2' else float(label))
        print(_format_row(label, [values[name] for name in experiments.METRIC_NAMES]))
        if key in paper:
            print(_format_row('paper', paper[key]))
    if args.json:
        Path(args.json).write_text(json.dumps({
            'table': args.table, 'repeats': repeats,
            'rows': [{'label': label, 'mean': values} for label, values in rows],
            'variants': [{'label': variant.label,
                          'runs': [run.metrics for run in variant.runs]}
                         for variant in variants],
            'paper': {str(key): dict(zip(experiments.METRIC_NAMES, values))
                      for key, values in paper.items()}}, indent=2))
    if args.plots:
        _write_plots(args.table, variants, Path(args.plots))
    return 0


def _write_plots(table: str, variants, directory: Path) -> None:
    from visual_tracking.sim.plots import plot_runs
    directory.mkdir(parents=True, exist_ok=True)
    if table == 'table1':
        # The image whose corners table1_variants perturbs (its default image_size).
        width, height = 640.0, 480.0
        true_camera = variants[0].experiment.true_camera
        corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
        floor = true_camera.back_project(corners)
        quadrilaterals = [variant.experiment.controller_camera.project(floor)
                          for variant in variants]
        plot_runs([variant.runs[0] for variant in variants], directory / 'fig3_homography.png',
                  'perturbed homographies', image_size=(int(width), int(height)),
                  quadrilaterals=quadrilaterals)
    elif table == 'table2':
        for variant in variants:
            if variant.label in (1, 5):
                plot_runs(variant.runs, directory / f'fig4_horizon_{variant.label}.png',
                          f'h = {variant.label}')
    else:
        plot_runs(variants[-1].runs, directory / 'fig5_noise_3.png',
                  f'sigma^2 = {variants[-1].label} px^2')
