"""Metrics of a recorded closed-loop run (eqs 64-65), from ground truth and commands."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visual_tracking.core.bezier import Reference
from visual_tracking.core.metrics import paper_metrics


@dataclass
class RecordedRun:
    """What a run left behind: truth samples (clock s, px) and the commands with their times."""

    reference: Reference
    start_time: float
    sample_time: float
    truth_times: np.ndarray
    truth_image: np.ndarray
    command_times: np.ndarray
    commands: np.ndarray
    wall_seconds: float = 0.0

    @property
    def duration(self) -> float:
        """Length of the reference (s)."""
        return self.reference.duration

    def sample_instants(self) -> np.ndarray:
        """Clock times ``t_k = start + k Ts`` of the samples ``k = 1..K`` of the reference."""
        count = int(np.floor(self.duration / self.sample_time + 1e-9))
        return self.start_time + self.sample_time * np.arange(1, count + 1)

    def at_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return reference, true image position and command in force, per sample."""
        instants = self.sample_instants()
        reference, _, _ = self.reference.evaluate(instants - self.start_time)
        truth = np.column_stack([np.interp(instants, self.truth_times, self.truth_image[:, i])
                                 for i in range(2)])
        # The command decided at t_k is published at t_k; allow for the timer's jitter.
        index = np.searchsorted(self.command_times, instants + 0.5 * self.sample_time) - 1
        commands = np.where(index[:, None] >= 0, self.commands[np.clip(index, 0, None)], 0.0)
        return reference, truth, commands

    def write_csv(self, path) -> None:
        """Write the per-sample table: time (s), reference and true image point (px), v, omega."""
        reference, truth, commands = self.at_samples()
        table = np.column_stack([self.sample_instants() - self.start_time, reference, truth,
                                 commands])
        np.savetxt(path, table, delimiter=',', fmt='%.6g',
                   header='t,reference_u,reference_v,true_u,true_v,v,omega', comments='')

    def metrics(self) -> dict[str, float]:
        """Compute the six criteria of Tables 1-3 over the recorded run."""
        reference, truth, commands = self.at_samples()
        return paper_metrics(reference, truth, commands[:, 0], commands[:, 1])
