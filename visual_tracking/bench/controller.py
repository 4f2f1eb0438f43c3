"""
``vt-bench-controller``: cost of one controller step and of a whole simulated run.

``vt-bench`` is its old name, kept for one release.

The controller step (estimator + MPC + compensator, ``correct`` and ``step``) is timed on
the paper's scenario, sample by sample, and compared with the same step whose MPC input is
found by solving the QP of eq 28 numerically (scipy's L-BFGS-B with the exact gradient)
instead of the analytic law (eq 32). Figures are medians over many steps, because single
timings on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import time
from typing import Sequence

import numpy as np
from scipy.optimize import minimize

from visual_tracking.bench.report import add_json_option, report, run_renamed
from visual_tracking.core.controller import VisualServoController
from visual_tracking.core.mpc import ErrorMPC
from visual_tracking.paths import config_file
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulator import Experiment, simulate


class NumericalMPC(ErrorMPC):
    """The error MPC with eq 28 minimised numerically at every call instead of eq 32."""

    def feedback(self, position_error: float, velocity_error: float) -> float:
        """Return ``u_B(k)``: the first input of the numerically found optimal sequence."""
        state = np.array([position_error, velocity_error])
        wanted = self.a_r_bar @ state - self.a_bar @ state
        weighted_b = self.q_bar @ self.b_bar

        def cost(inputs: np.ndarray) -> float:
            deviation = wanted - self.b_bar @ inputs
            return deviation @ self.q_bar @ deviation + inputs @ self.r_bar @ inputs

        def gradient(inputs: np.ndarray) -> np.ndarray:
            return -2.0 * weighted_b.T @ (wanted - self.b_bar @ inputs) + 2.0 * self.r_bar @ inputs

        result = minimize(cost, np.zeros(self.horizon), jac=gradient, method='L-BFGS-B',
                          options={'gtol': 1e-10, 'ftol': 1e-15})
        return float(result.x[0])


def time_controller_steps(experiment: Experiment, runs: int, numerical: bool = False,
                          seed: int = 0) -> tuple[np.ndarray, float]:
    """
    Per-step wall times (s) of ``correct`` + ``step``, and the largest command gap.

    The gap compares the numerical-QP controller with the analytic one on the same
    measurements (0 when ``numerical`` is False).
    """
    durations, largest_gap = [], 0.0
    for run in range(runs):
        measured = simulate(experiment, np.random.default_rng(seed + run)).measured_image
        camera = experiment.controller_camera or experiment.true_camera
        controller = VisualServoController(camera, experiment.reference, experiment.controller)
        analytic = VisualServoController(camera, experiment.reference, experiment.controller)
        if numerical:
            config = experiment.controller
            controller.mpc = NumericalMPC(config.sample_time, config.horizon,
                                          config.state_weight, config.input_weight,
                                          config.reference_model)
        controller.start(measured[0])
        analytic.start(measured[0])
        delay = experiment.delay_steps
        for k in range(len(measured)):
            begin = time.perf_counter()
            if k - delay >= 1:
                controller.correct(k - delay, measured[k - delay])
            decision = controller.step(k)
            durations.append(time.perf_counter() - begin)
            if numerical:
                if k - delay >= 1:
                    analytic.correct(k - delay, measured[k - delay])
                reference = analytic.step(k)
                largest_gap = max(largest_gap,
                                  abs(reference.angular_velocity - decision.angular_velocity),
                                  abs(reference.linear_velocity - decision.linear_velocity))
    return np.array(durations), largest_gap


def main(argv: Sequence[str] | None = None) -> int:
    """Print the controller step and whole-run figures; ``--json OUT`` writes them."""
    parser = argparse.ArgumentParser(prog='vt-bench-controller',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--scenario', default=None, help='default: the paper scenario')
    parser.add_argument('--runs', type=int, default=40, help='runs for the analytic timing')
    add_json_option(parser)
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario or config_file('paper_scenario.yaml'))
    experiment = scenario.experiment
    analytic_steps, _ = time_controller_steps(experiment, args.runs)
    numerical_steps, gap = time_controller_steps(experiment, 2, numerical=True)
    run_times = []
    for seed in range(args.runs):
        begin = time.perf_counter()
        simulate(experiment, np.random.default_rng(seed))
        run_times.append(time.perf_counter() - begin)
    figures = {
        'controller_step_median_us': float(np.median(analytic_steps) * 1e6),
        'controller_step_p99_us': float(np.percentile(analytic_steps, 99) * 1e6),
        'numerical_qp_step_median_us': float(np.median(numerical_steps) * 1e6),
        'speedup_vs_numerical_qp': float(np.median(numerical_steps) / np.median(analytic_steps)),
        'numerical_vs_analytic_max_command_gap': gap,
        'steps_timed': int(analytic_steps.size),
        'simulated_seconds_per_run': experiment.sample_count * experiment.controller.sample_time,
        'whole_run_median_ms': float(np.median(run_times) * 1e3),
    }
    step, p99 = figures['controller_step_median_us'], figures['controller_step_p99_us']
    numerical, speedup = figures['numerical_qp_step_median_us'], figures['speedup_vs_numerical_qp']
    run_ms, simulated = figures['whole_run_median_ms'], figures['simulated_seconds_per_run']
    print(f'controller step (estimator + MPC + compensator): median {step:.1f} us, '
          f'p99 {p99:.1f} us over {analytic_steps.size} steps')
    print(f'same step with the QP solved numerically: median {numerical:.1f} us '
          f'({speedup:.0f}x slower; largest command gap {gap:.2e})')
    print(f'whole {simulated:.1f} s run simulated: median {run_ms:.2f} ms')
    return report('vt-bench-controller', figures, args.json)


def old_name_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``vt-bench``, the old name of ``vt-bench-controller``."""
    return run_renamed('vt-bench', 'vt-bench-controller', main, argv)
