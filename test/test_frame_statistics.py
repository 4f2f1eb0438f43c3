"""Tests of the camera's frame statistics over a sliding window (hand-computed cases)."""

import math

import pytest

from visual_tracking.vision.frame_statistics import FrameStatistics

ZEROS = {'frames': 0, 'detections': 0, 'window_s': 2.0, 'frame_rate_hz': 0.0,
         'detection_rate': 0.0, 'processing_ms_median': 0.0, 'processing_ms_max': 0.0,
         'frame_age_ms_median': 0.0, 'frame_age_ms_max': 0.0}


def stream(statistics: FrameStatistics, count: int, period: float = 0.25) -> None:
    """Record frames i = 0..count-1 at i*period: processing i ms, age 2i ms, found if i even."""
    for index in range(count):
        arrival = index * period
        statistics.record(arrival, arrival - 0.002 * index, 0.001 * index, index % 2 == 0)


def summary(statistics: FrameStatistics, now: float) -> dict:
    values = statistics.summary(now)
    assert set(values) == set(ZEROS)
    assert all(math.isfinite(value) for value in values.values())
    return values


def test_an_empty_window_is_zeros_with_no_frames():
    assert summary(FrameStatistics(2.0), 10.0) == ZEROS


def test_a_full_window_counts_its_frames():
    statistics = FrameStatistics(2.0)
    stream(statistics, 21)  # 0 .. 5 s
    values = summary(statistics, 5.0)
    # (3, 5] holds frames 13..20: 8 frames in 2 s, 14 16 18 20 found.
    assert values['frames'] == 8
    assert values['frame_rate_hz'] == 4.0
    assert values['detections'] == 4
    assert values['detection_rate'] == 0.5
    assert values['processing_ms_median'] == pytest.approx(16.5)
    assert values['processing_ms_max'] == pytest.approx(20.0)
    assert values['frame_age_ms_median'] == pytest.approx(33.0)
    assert values['frame_age_ms_max'] == pytest.approx(40.0)


def test_a_young_window_counts_intervals_since_the_first_frame():
    statistics = FrameStatistics(2.0)
    stream(statistics, 1)
    assert summary(statistics, 0.0)['frame_rate_hz'] == 0.0
    assert summary(statistics, 0.0)['frames'] == 1
    stream(statistics, 5)  # 0 .. 1 s: the first frame again, the clock is not back
    values = summary(statistics, 1.0)
    # 4 intervals of 0.25 s in the 1 s since the first frame, of 6 records (0 twice).
    assert values['frame_rate_hz'] == 4.0
    assert values['frames'] == 6


def test_the_rate_falls_when_frames_stop_and_old_frames_are_forgotten():
    statistics = FrameStatistics(2.0)
    stream(statistics, 21)
    values = summary(statistics, 6.0)  # (4, 6] holds 4.25 .. 5.0
    assert (values['frames'], values['frame_rate_hz']) == (4, 2.0)
    assert values['processing_ms_median'] == pytest.approx(18.5)
    assert summary(statistics, 7.0) == ZEROS


def test_frames_after_now_are_left_out():
    statistics = FrameStatistics(2.0)
    stream(statistics, 9)  # 0 .. 2 s
    values = summary(statistics, 1.0)  # (-1, 1]: frames 0..4, four intervals in 1 s
    assert (values['frames'], values['frame_rate_hz']) == (5, 4.0)


def test_a_clock_that_goes_back_starts_afresh():
    statistics = FrameStatistics(2.0)
    stream(statistics, 21)
    statistics.record(1.0, 0.9, 0.004, True)
    assert summary(statistics, 1.0) == {**ZEROS, 'frames': 1, 'detections': 1,
                                        'detection_rate': 1.0, 'processing_ms_median': 4.0,
                                        'processing_ms_max': 4.0,
                                        'frame_age_ms_median': pytest.approx(100.0),
                                        'frame_age_ms_max': pytest.approx(100.0)}


def test_a_stamp_after_the_arrival_gives_a_negative_age():
    statistics = FrameStatistics(1.0)
    statistics.record(3.0, 3.5, 0.0, False)
    values = summary(statistics, 3.0)
    assert values['frame_age_ms_max'] == pytest.approx(-500.0)
    assert values['detection_rate'] == 0.0


@pytest.mark.parametrize('arguments', [(math.nan, 0.0, 0.0, True), (0.0, math.inf, 0.0, True),
                                       (0.0, 0.0, math.nan, False)])
def test_non_finite_times_are_refused(arguments):
    with pytest.raises(ValueError, match='must be finite'):
        FrameStatistics().record(*arguments)


@pytest.mark.parametrize('window', [0.0, -1.0, math.inf, math.nan])
def test_the_window_must_be_positive(window):
    with pytest.raises(ValueError, match='window_s'):
        FrameStatistics(window)


def test_detection_rate_per_robot():
    statistics = FrameStatistics(window_s=10.0)
    for index in range(4):
        statistics.record(1.0 + index, 0.9 + index, 0.001,
                          {'r1': True, 'r2': index % 2 == 0, 'r3': False})
    summary = statistics.summary(4.5)
    assert summary['detection_rate_r1'] == 1.0
    assert summary['detection_rate_r2'] == 0.5
    assert summary['detection_rate_r3'] == 0.0
    assert summary['detections'] == 6
    assert summary['detection_rate'] == 6 / 12
