"""
Metrics of a recorded closed-loop run (eqs 64-65): the robot's positions against the reference.

The positions are either the simulator's ground truth or the camera's measurement
(``marker_pose``): a real rig has only the latter, which carries the detector's error too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visual_tracking.core.bezier import Reference
from visual_tracking.core.metrics import paper_metrics

#: Where a run's positions come from: the simulator's truth, or the camera's measurement.
GROUND_TRUTH = 'ground truth'
MEASURED = 'measured'
#: The samples table's name for the position columns of each source.
_COLUMNS = {GROUND_TRUTH: 'true', MEASURED: 'measured'}


@dataclass
class RecordedRun:
    """
    What a run left behind, for its metrics.

    The robot's image positions (px) at their stamps (clock s), the commands with their
    times, and the running reference with its start (clock s).
    """

    reference: Reference
    start_time: float
    sample_time: float
    position_times: np.ndarray
    positions: np.ndarray
    command_times: np.ndarray
    commands: np.ndarray
    source: str = GROUND_TRUTH

    @property
    def duration(self) -> float:
        """Length of the reference (s)."""
        return self.reference.duration

    def sample_instants(self) -> np.ndarray:
        """
        Clock times ``t_k = start + k Ts`` of the samples ``k = 1..K`` of the reference.

        Only those within the recorded positions: a recording that stopped before the
        reference ended has no position to compare after its last one.
        """
        count = int(np.floor(self.duration / self.sample_time + 1e-9))
        instants = self.start_time + self.sample_time * np.arange(1, count + 1)
        slack = 1e-9 * self.sample_time
        return instants[(instants >= self.position_times[0] - slack)
                        & (instants <= self.position_times[-1] + slack)]

    def at_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return reference, robot image position and command in force, per sample."""
        instants = self.sample_instants()
        reference, _, _ = self.reference.evaluate(instants - self.start_time)
        # Aligned by the positions' own stamps (a measurement's is its capture time), not by
        # when they arrived.
        positions = np.column_stack([np.interp(instants, self.position_times,
                                               self.positions[:, i]) for i in range(2)])
        # The command decided at t_k is published at t_k; allow for the timer's jitter.
        index = np.searchsorted(self.command_times, instants + 0.5 * self.sample_time) - 1
        commands = np.where(index[:, None] >= 0, self.commands[np.clip(index, 0, None)], 0.0)
        return reference, positions, commands

    def write_csv(self, path) -> None:
        """Write the per-sample table: time (s), reference and robot image point (px), v, omega."""
        reference, positions, commands = self.at_samples()
        table = np.column_stack([self.sample_instants() - self.start_time, reference, positions,
                                 commands])
        column = _COLUMNS[self.source]
        np.savetxt(path, table, delimiter=',', fmt='%.6g',
                   header=f't,reference_u,reference_v,{column}_u,{column}_v,v,omega',
                   comments='')

    def metrics(self) -> dict[str, float]:
        """Compute the six criteria of Tables 1-3 over the recorded run."""
        reference, positions, commands = self.at_samples()
        return paper_metrics(reference, positions, commands[:, 0], commands[:, 1])
