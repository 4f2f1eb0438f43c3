"""Figures of closed-loop runs in the style of the paper's Figs 3-5 (matplotlib, no display)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use('Agg')

import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402

from visual_tracking.sim.simulator import SimulationResult  # noqa: E402


#: Margin of image axes fitted to the data: this fraction of the data's larger span (and at
#: least _MIN_MARGIN_PX, so a run that barely moves stays readable).
_DATA_MARGIN = 0.05
_MIN_MARGIN_PX = 10.0


def _image_axes(axes: plt.Axes, image_size: tuple[int, int] | None) -> None:
    """
    Fit image axes (px, v downwards) to everything plotted on ``axes`` so far.

    With ``image_size = (width, height)`` they show the whole image, widened only as far as
    points outside it need; without it they show the data's bounding box plus a margin.
    """
    low, high = axes.dataLim.get_points()  # [u, v] corners; +-inf if nothing is plotted
    if image_size is not None:
        low, high = np.minimum(low, 0.0), np.maximum(high, image_size)
    else:
        margin = max(_DATA_MARGIN * np.max(high - low), _MIN_MARGIN_PX)
        low, high = low - margin, high + margin
    if np.all(np.isfinite([low, high])):
        axes.set_xlim(low[0], high[0])
        axes.set_ylim(high[1], low[1])  # image v grows downwards
    else:
        axes.invert_yaxis()
    axes.set_aspect('equal')
    axes.set_xlabel('u [px]')
    axes.set_ylabel('v [px]')


def plot_runs(runs: Sequence[SimulationResult], path: str | Path, title: str,
              image_size: tuple[int, int] | None = None,
              quadrilaterals: Sequence[np.ndarray] = ()) -> None:
    """
    Plot reference vs robot in the image, the extended inputs and ``(v, omega)``.

    All ``runs`` are overlaid, as in the paper's figures. ``image_size = (width, height)``
    (px) of the camera frames the image axes (and the quadrilateral panel) when known;
    otherwise the image axes fit the data. ``quadrilaterals`` (image corners of the visible
    floor as each controller homography sees it) add the panel of Fig. 3b.
    """
    panels = 4 if len(quadrilaterals) else 3
    figure, axes = plt.subplots(1, panels, figsize=(5 * panels, 4.2))
    trajectory_axes = axes[0]
    trajectory_axes.plot(*runs[0].reference.T, 'k--', linewidth=1.5, label='reference')
    for index, run in enumerate(runs):
        trajectory_axes.plot(*run.true_image.T, linewidth=0.8,
                             label='robot' if index == 0 else None)
    _image_axes(trajectory_axes, image_size)
    trajectory_axes.legend(loc='best', fontsize='small')
    trajectory_axes.set_title(title)
    if len(quadrilaterals):
        quad_axes = axes[1]
        for corners in quadrilaterals:
            closed = np.vstack([corners, corners[:1]])
            quad_axes.plot(*closed.T, linewidth=0.7)
        if image_size is not None:
            width, height = image_size
            quad_axes.plot([0, width, width, 0, 0], [0, 0, height, height, 0], 'k',
                           linewidth=2)
        quad_axes.set_title('visible floor per homography')
        quad_axes.invert_yaxis()
        quad_axes.set_aspect('equal')
    input_axes, command_axes = axes[-2], axes[-1]
    for run in runs:
        input_axes.plot(run.time, run.image_acceleration[:, 0], 'C0', linewidth=0.6)
        input_axes.plot(run.time, run.image_acceleration[:, 1], 'C1', linewidth=0.6)
        command_axes.plot(run.time, run.linear_velocity, 'C2', linewidth=0.6)
        command_axes.plot(run.time, run.angular_velocity, 'C3', linewidth=0.6)
    input_axes.set_title('extended inputs u1 (C0), u2 (C1)')
    input_axes.set_xlabel('t [s]')
    input_axes.set_ylabel('[px/s^2]')
    command_axes.set_title('v [m/s] (C2), omega [rad/s] (C3)')
    command_axes.set_xlabel('t [s]')
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def plot_recorded_run(run, path: str | Path, image_size: tuple[int, int] | None = None
                      ) -> None:
    """
    Plot reference vs robot in the image and the commands of a recorded run (see plot_runs).

    The robot is drawn where the run's positions put it, labelled by their source (ground
    truth or measured).

    ``run`` is one recorded run, or a team's runs by robot prefix (``{'r1/': run, ...}``):
    then all references and robots share the image panel, each robot in its own colour, and
    its commands are drawn in that colour (v solid, omega dotted).
    """
    runs = run if isinstance(run, Mapping) else {'': run}
    figure, (image_axes, command_axes) = plt.subplots(1, 2, figsize=(11, 4.2))
    for index, (prefix, recorded) in enumerate(runs.items()):
        reference, positions, commands = recorded.at_samples()
        robot, colour = prefix.rstrip('/'), f'C{index}'
        image_axes.plot(*reference.T, 'k--', linewidth=1.5,
                        label='reference' if index == 0 else None)
        image_axes.plot(*positions.T, colour, linewidth=1.0,
                        label=f'{robot or "robot"} ({recorded.source})')
        time = recorded.sample_instants() - recorded.start_time
        # A single robot keeps the colours it always had: v C2, omega C3.
        linear, angular = (colour, f'{colour}:') if robot else ('C2', 'C3')
        whose = f'{robot} ' if robot else ''
        command_axes.plot(time, commands[:, 0], linear, label=f'{whose}v [m/s]')
        command_axes.plot(time, commands[:, 1], angular, label=f'{whose}omega [rad/s]')
    _image_axes(image_axes, image_size)
    image_axes.legend(loc='best', fontsize='small')
    image_axes.set_title('closed loop through the ROS nodes')
    command_axes.set_xlabel('t [s]')
    command_axes.legend(loc='best', fontsize='small')
    command_axes.set_title('commands sent (cmd_vel)')
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
