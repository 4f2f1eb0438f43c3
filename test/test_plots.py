"""Image axes of the figures: the camera's image when it is known, else the data, v down."""

from types import SimpleNamespace

import numpy as np
import pytest

from visual_tracking.sim import plots


def _loop(width, height, count=200):
    """Image points (px) of a loop that starts in a corner and reaches every side."""
    angle = np.linspace(0.0, 2.0 * np.pi, count)
    points = np.column_stack([0.5 * width * (1.0 + np.cos(angle)),
                              0.5 * height * (1.0 + np.sin(angle))])
    return np.vstack([[width, height], points, [0.0, 0.0]])


def _simulated_run(points):
    time = 0.1 * np.arange(len(points))
    return SimpleNamespace(time=time, reference=points, true_image=points + 2.0,
                           image_acceleration=np.zeros((len(points), 2)),
                           linear_velocity=np.zeros(len(points)),
                           angular_velocity=np.zeros(len(points)))


def _recorded_run(points):
    instants = 0.1 * np.arange(1, len(points) + 1)
    return SimpleNamespace(at_samples=lambda: (points, points - 2.0, np.zeros((len(points), 2))),
                           sample_instants=lambda: 5.0 + instants, start_time=5.0,
                           source='ground truth')


@pytest.fixture
def figures(monkeypatch):
    """Keep the figures the plot functions close, to look at their axes."""
    close = plots.plt.close
    kept = []
    monkeypatch.setattr(plots.plt, 'close', kept.append)
    yield kept
    for figure in kept:
        close(figure)


def _limits(axes):
    """``(u_min, u_max, v_min, v_max)`` of image axes, checking that v grows downwards."""
    (u_left, u_right), (v_bottom, v_top) = axes.get_xlim(), axes.get_ylim()
    assert u_left < u_right and v_bottom > v_top
    return u_left, u_right, v_top, v_bottom


def _contains(limits, points):
    u_min, u_max, v_min, v_max = limits
    return bool(np.all((points[:, 0] >= u_min) & (points[:, 0] <= u_max)
                       & (points[:, 1] >= v_min) & (points[:, 1] <= v_max)))


def test_a_1280x720_run_without_image_size_fits_its_data_with_a_margin(tmp_path, figures):
    points = _loop(1280, 720)
    run = _simulated_run(points)
    plots.plot_runs([run], tmp_path / 'run.png', 'wide camera')
    limits = _limits(figures[0].axes[0])
    assert _contains(limits, points) and _contains(limits, run.true_image)
    u_min, u_max, v_min, v_max = limits
    assert u_min < 0.0 and u_max > 1282.0 and v_min < 0.0 and v_max > 722.0
    assert u_max - u_min < 1.2 * 1282.0  # a margin, not the whole floor
    assert (tmp_path / 'run.png').stat().st_size > 0


@pytest.mark.parametrize('size', [(800, 600), (1280, 720)])
def test_a_known_image_size_frames_the_image(tmp_path, figures, size):
    points = _loop(size[0] - 10, size[1] - 10) + 5.0
    plots.plot_runs([_simulated_run(points)], tmp_path / 'run.png', 'camera', size)
    assert _limits(figures[0].axes[0]) == pytest.approx((0.0, size[0], 0.0, size[1]))
    plots.plot_recorded_run(_recorded_run(points), tmp_path / 'demo.png', image_size=size)
    assert _limits(figures[1].axes[0]) == pytest.approx((0.0, size[0], 0.0, size[1]))


def test_points_outside_a_known_image_widen_its_axes(tmp_path, figures):
    points = _loop(1280, 720) - [30.0, 20.0]
    plots.plot_recorded_run(_recorded_run(points), tmp_path / 'demo.png', (640, 480))
    limits = _limits(figures[0].axes[0])
    assert _contains(limits, points) and _contains(limits, points - 2.0)
    assert limits[:3] == pytest.approx((-32.0, 1250.0, -22.0))


def test_the_recorded_run_without_image_size_fits_its_data(tmp_path, figures):
    points = _loop(1280, 720)
    plots.plot_recorded_run(_recorded_run(points), tmp_path / 'demo.png')
    assert _contains(_limits(figures[0].axes[0]), np.vstack([points, points - 2.0]))


def test_the_quadrilateral_panel_frames_a_known_image(tmp_path, figures):
    points = _loop(1280, 720)
    corners = np.array([[10.0, 10.0], [1270.0, 5.0], [1275.0, 715.0], [0.0, 700.0]])
    plots.plot_runs([_simulated_run(points)], tmp_path / 'fig3.png', 'homographies',
                    image_size=(1280, 720), quadrilaterals=[corners])
    quad_axes = figures[0].axes[1]
    frame = quad_axes.lines[-1].get_xydata()
    assert frame.max(axis=0).tolist() == [1280.0, 720.0]
    assert _contains(_limits(quad_axes), frame)
