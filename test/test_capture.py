"""Tests of the newest-frame capture: order, skipping, stamps at grab, ending and stopping."""

import re
import threading
import time

import cv2
import numpy as np
import pytest

from visual_tracking.vision.capture import (capture_source, CaptureError, CaptureFormat,
                                            CaptureRequest, fourcc_text, LatestFrameCapture,
                                            MAX_BUFFER_AGE_S)

#: Frames in the test video; frame i is uniformly grey at 8 i (MJPG keeps that within ~2).
FRAMES = 30
WIDTH, HEIGHT = 64, 48
#: Long enough for any wait here; a test that needs it has failed.
PATIENCE_S = 5.0


@pytest.fixture
def video(tmp_path) -> str:
    """Write a 30 frame MJPG video whose frame i has every pixel 8 i; return its path."""
    path = str(tmp_path / 'frames.avi')
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'MJPG'), 30.0, (WIDTH, HEIGHT))
    assert writer.isOpened()
    for index in range(FRAMES):
        writer.write(np.full((HEIGHT, WIDTH, 3), 8 * index, np.uint8))
    writer.release()
    return path


def frame_index(image: np.ndarray) -> int:
    """Return which frame of the test video ``image`` is."""
    return int(round(float(image.mean()) / 8.0))


def wait_until(predicate) -> None:
    """Wait (bounded) until ``predicate()`` holds."""
    deadline = time.monotonic() + PATIENCE_S
    pause = threading.Event()
    while not predicate():
        assert time.monotonic() < deadline, 'timed out'
        pause.wait(0.002)


def drain(capture: LatestFrameCapture) -> list:
    """Take frames until the capture ends; return them."""
    frames = []
    while (frame := capture.latest(PATIENCE_S)) is not None:
        frames.append(frame)
    return frames


class Wrapped:
    """
    A real ``cv2.VideoCapture`` for ``source``, for subclasses to instrument its calls.

    Wrapped, not subclassed: OpenCV 5's bindings crash when a VideoCapture subclass dies.
    """

    def __init__(self, source) -> None:
        self.capture = cv2.VideoCapture(source)

    def __getattr__(self, name):
        return getattr(self.capture, name)


class FakeCamera:
    """
    Stands in for a V4L2 capture: ``frames`` grabs, buffer times ``buffer_age`` s old.

    Its properties are what it was set to, as far as it ``can`` (property -> the value it
    really takes for the one asked): ``set`` says True either way, as OpenCV's V4L2 does.
    """

    def __init__(self, frames: int = 5, buffer_age: float = 0.040,
                 position_ms=lambda buffer_time: 1000.0 * buffer_time, opened: bool = True,
                 fail: bool = False, can=None, properties=None) -> None:
        self.left = frames
        self.buffer_age = buffer_age
        self.position_ms = position_ms
        self.opened = opened
        self.fail = fail
        self.buffer_times = []
        self.settings = {}
        self.can = can or {}
        self.properties = dict(properties or {})
        self.sources = []
        self.released = 0

    def __call__(self, source):
        """Open ``source``: the factory the capture is given."""
        self.sources.append(source)
        return self

    def isOpened(self):
        return self.opened

    def getBackendName(self):
        return 'V4L2'

    def set(self, prop, value):  # noqa: A003 (OpenCV's name)
        self.settings[prop] = value
        self.properties[prop] = self.can.get(prop, lambda asked: asked)(value)
        return True

    def grab(self):
        if not self.left:
            return False
        self.left -= 1
        self.buffer_times.append(time.monotonic() - self.buffer_age)
        return True

    def get(self, prop):
        if prop != cv2.CAP_PROP_POS_MSEC:
            return float(self.properties.get(prop, 0.0))
        return self.position_ms(self.buffer_times[-1])

    def retrieve(self):
        if self.fail:
            raise RuntimeError('decoder exploded')
        return True, np.zeros((HEIGHT, WIDTH, 3), np.uint8)

    def release(self):
        self.released += 1


def test_frames_come_in_order_each_at_most_once(video):
    with LatestFrameCapture(video, time.monotonic, rate_limit=300.0) as capture:
        frames = drain(capture)
        counts = capture.counts()
    sequences = [frame.sequence for frame in frames]
    assert sequences == sorted(set(sequences))
    assert sequences[-1] == FRAMES - 1
    assert [frame_index(frame.image) for frame in frames] == sequences
    assert all(frame.image.shape == (HEIGHT, WIDTH, 3) and frame.image.dtype == np.uint8
               for frame in frames)
    stamps = [frame.stamp for frame in frames]
    assert all(earlier < later for earlier, later in zip(stamps, stamps[1:]))
    # Every frame grabbed was either returned or overwritten: nothing queued, none lost.
    assert counts['frames'] == FRAMES
    assert len(frames) + counts['overwritten'] == FRAMES
    assert capture.finished


def test_a_slow_consumer_gets_the_newest_frame_and_the_rest_are_overwritten(video):
    gate = threading.Semaphore(0)

    class GatedCapture(Wrapped):
        def grab(self):
            assert gate.acquire(timeout=PATIENCE_S)
            return self.capture.grab()

    capture = LatestFrameCapture(video, time.monotonic, open_capture=GatedCapture)
    capture.start()
    try:
        gate.release(5)
        wait_until(lambda: capture.counts()['frames'] == 5)
        assert capture.latest(0.0).sequence == 4
        assert capture.latest(0.0) is None  # nothing queued behind the newest
        gate.release(3)
        wait_until(lambda: capture.counts()['frames'] == 8)
        frame = capture.latest(0.0)
        assert (frame.sequence, frame_index(frame.image)) == (7, 7)
        assert capture.counts()['overwritten'] == 4 + 2
    finally:
        gate.release(FRAMES)
        capture.stop()


def test_the_end_of_a_file_finishes_the_capture_after_its_last_frame(video):
    with LatestFrameCapture(video, time.monotonic) as capture:
        wait_until(lambda: capture.finished)
        assert not capture.running
        frame = capture.latest(0.0)
        assert (frame.sequence, frame_index(frame.image)) == (FRAMES - 1, FRAMES - 1)
        assert capture.counts()['overwritten'] == FRAMES - 1
        assert capture.latest(None) is None  # does not wait for a frame that cannot come
        assert capture.error is None


def test_the_stamp_is_the_clock_read_right_after_grab_returns(video):
    # One log of the grab thread's calls: the clock returns its own place in the log.
    events = []

    def clock() -> float:
        events.append('now')
        return float(len(events) - 1)

    class LoggedCapture(Wrapped):
        def grab(self):
            events.append('grab')
            grabbed = self.capture.grab()
            events.append('grabbed')
            return grabbed

        def retrieve(self):
            events.append('retrieve')
            return self.capture.retrieve()

    with LatestFrameCapture(video, clock, rate_limit=300.0,
                            open_capture=LoggedCapture) as capture:
        frames = drain(capture)
    assert frames
    for frame in frames:
        place = int(frame.stamp)
        assert events[place - 1:place + 2] == ['grabbed', 'now', 'retrieve']
    assert events.count('now') == FRAMES


def test_a_v4l2_frame_is_stamped_with_its_buffer_time_in_the_callers_clock():
    camera = FakeCamera(frames=3, buffer_age=0.040)
    with LatestFrameCapture(0, lambda: 1000.0 + time.monotonic(),
                            open_capture=camera) as capture:
        assert capture.buffer_stamps
        frames = drain(capture)
        assert capture.counts()['implausible_stamps'] == 0
    for frame in frames:
        # The buffer time is 40 ms before the grab: the stamp is it, not the grab time.
        assert frame.stamp == pytest.approx(1000.0 + camera.buffer_times[frame.sequence],
                                            abs=2e-3)


@pytest.mark.parametrize('position_ms', [
    lambda buffer_time: 0.0,  # OpenCV before the first frame
    lambda buffer_time: 1000.0 * time.time(),  # a driver on CLOCK_REALTIME
    lambda buffer_time: 1000.0 * (buffer_time - MAX_BUFFER_AGE_S),  # older than believable
], ids=['zero', 'realtime', 'too old'])
def test_an_implausible_buffer_time_falls_back_to_the_grab_time(position_ms):
    camera = FakeCamera(frames=3, buffer_age=0.5, position_ms=position_ms)
    with LatestFrameCapture(0, lambda: 1000.0 + time.monotonic(),
                            open_capture=camera) as capture:
        frames = drain(capture)
        assert capture.counts()['implausible_stamps'] == 3
    for frame in frames:
        grabbed = camera.buffer_times[frame.sequence] + camera.buffer_age
        assert frame.stamp == pytest.approx(1000.0 + grabbed, abs=0.1)


def test_a_file_is_paced_by_the_rate_limit_and_a_camera_is_not(video):
    with LatestFrameCapture(video, time.monotonic, rate_limit=100.0) as capture:
        assert capture.period == 0.01
        frames = drain(capture)
    first, last = frames[0], frames[-1]
    # Over many frames: one grab that took long may be followed by a quick one.
    assert last.sequence - first.sequence >= FRAMES // 2
    assert last.stamp - first.stamp >= 0.8 * 0.01 * (last.sequence - first.sequence)
    assert LatestFrameCapture(0, time.monotonic, rate_limit=100.0,
                              open_capture=FakeCamera()).period is None
    with pytest.raises(ValueError, match='rate_limit'):
        LatestFrameCapture(video, time.monotonic, rate_limit=0.0)


def test_the_buffer_size_is_requested_and_its_acceptance_reported():
    camera = FakeCamera()
    capture = LatestFrameCapture('0', time.monotonic, buffers=1, open_capture=camera)
    assert camera.settings == {cv2.CAP_PROP_BUFFERSIZE: 1}
    assert capture.buffer_size_set
    assert capture.backend == 'V4L2'


def test_a_device_index_may_be_given_as_a_digit_string():
    assert capture_source('2') == 2
    assert capture_source(2) == 2
    assert capture_source('rtsp://camera/stream') == 'rtsp://camera/stream'
    assert capture_source('video.avi') == 'video.avi'


@pytest.mark.parametrize('source, opened', [('3', 3), (3, 3),
                                            ('rtsp://camera/1', 'rtsp://camera/1')])
def test_a_source_that_does_not_open_is_refused_by_name(source, opened):
    camera = FakeCamera(opened=False)
    with pytest.raises(ValueError, match=re.escape(repr(source))):
        LatestFrameCapture(source, time.monotonic, open_capture=camera)
    assert camera.sources == [opened]
    assert camera.released == 1


def test_a_missing_file_is_refused_by_name(tmp_path):
    missing = str(tmp_path / 'missing.avi')
    with pytest.raises(ValueError, match=re.escape(repr(missing))):
        LatestFrameCapture(missing, time.monotonic)


def test_a_failure_in_the_grab_thread_is_raised_by_latest():
    camera = FakeCamera(fail=True)
    capture = LatestFrameCapture(0, time.monotonic, open_capture=camera)
    capture.start()
    for _ in range(2):  # every time, not once
        with pytest.raises(CaptureError, match='decoder exploded') as raised:
            capture.latest(PATIENCE_S)
        assert isinstance(raised.value.__cause__, RuntimeError)
    assert capture.finished
    assert isinstance(capture.error, RuntimeError)
    capture.stop()
    assert camera.released == 1


def test_stop_joins_the_thread_at_once_releases_once_and_may_be_repeated(video):
    capture = LatestFrameCapture(video, time.monotonic, rate_limit=1.0)
    capture.start()
    assert frame_index(capture.latest(PATIENCE_S).image) == 0
    began = time.monotonic()
    capture.stop()  # the thread is waiting a second for its next grab
    assert time.monotonic() - began < 0.5
    assert not capture.running
    assert not capture.finished  # stopped, not at the end of its source
    capture.stop()
    assert capture.latest(None) is None
    with pytest.raises(RuntimeError, match='already started'):
        capture.start()

    camera = FakeCamera()
    unstarted = LatestFrameCapture(0, time.monotonic, open_capture=camera)
    unstarted.stop()
    unstarted.stop()
    assert camera.released == 1
    with pytest.raises(RuntimeError, match='already started'):
        unstarted.start()


def test_latest_before_start_is_an_error(video):
    capture = LatestFrameCapture(video, time.monotonic)
    with pytest.raises(RuntimeError, match='start'):
        capture.latest(0.0)
    capture.stop()


#: A camera of 1280 x 720 at most, YUYV or MJPG, 30 Hz at most (what a cheap webcam does).
WEBCAM = {cv2.CAP_PROP_FRAME_WIDTH: lambda asked: min(asked, 1280),
          cv2.CAP_PROP_FRAME_HEIGHT: lambda asked: min(asked, 720),
          cv2.CAP_PROP_FOURCC: lambda asked: asked if fourcc_text(asked) in ('YUYV', 'MJPG')
          else cv2.VideoWriter_fourcc(*'YUYV'),
          cv2.CAP_PROP_FPS: lambda asked: min(asked, 30.0)}
#: What it delivers unasked.
WEBCAM_DEFAULTS = {cv2.CAP_PROP_FRAME_WIDTH: 640, cv2.CAP_PROP_FRAME_HEIGHT: 480,
                   cv2.CAP_PROP_FOURCC: cv2.VideoWriter_fourcc(*'YUYV'), cv2.CAP_PROP_FPS: 30}


def webcam():
    return FakeCamera(can=WEBCAM, properties=WEBCAM_DEFAULTS)


def test_what_is_asked_is_set_format_first_and_what_is_delivered_read_back():
    camera = webcam()
    capture = LatestFrameCapture(0, time.monotonic, open_capture=camera, request=CaptureRequest(
        image_width=1280, image_height=720, pixel_format='mjpeg', framerate=25.0))
    asked = [prop for prop in camera.settings if prop != cv2.CAP_PROP_BUFFERSIZE]
    # V4L2 lists sizes and rates per pixel format: the format is set before them.
    assert asked == [cv2.CAP_PROP_FOURCC, cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT,
                     cv2.CAP_PROP_FPS]
    assert fourcc_text(camera.settings[cv2.CAP_PROP_FOURCC]) == 'MJPG'  # usb_cam's mjpeg
    assert capture.delivered == CaptureFormat(1280, 720, 'MJPG', 25.0)
    assert capture.differences() == []


def test_what_the_camera_cannot_do_is_said_not_silently_kept():
    capture = LatestFrameCapture(0, time.monotonic, open_capture=webcam(), request=CaptureRequest(
        image_width=1920, image_height=1080, pixel_format='uyvy', framerate=60.0))
    assert capture.delivered == CaptureFormat(1280, 720, 'YUYV', 30.0)
    assert capture.differences() == [
        'image_width 1920 asked, 1280 delivered', 'image_height 1080 asked, 720 delivered',
        'pixel_format uyvy (UYVY) asked, YUYV delivered', 'framerate 60 Hz asked, 30 Hz delivered']


def test_a_frame_rate_the_capture_does_not_report_is_said_to_be_unconfirmed():
    camera = FakeCamera(can={cv2.CAP_PROP_FPS: lambda asked: 0.0})
    capture = LatestFrameCapture(0, time.monotonic, open_capture=camera,
                                 request=CaptureRequest(framerate=30.0))
    assert capture.differences() == ['framerate 30 Hz asked, not reported by the capture']


def test_nothing_asked_leaves_the_camera_as_it_is():
    camera = webcam()
    capture = LatestFrameCapture(0, time.monotonic, open_capture=camera)
    assert list(camera.settings) == [cv2.CAP_PROP_BUFFERSIZE]
    assert capture.delivered == CaptureFormat(640, 480, 'YUYV', 30.0)
    assert capture.differences() == []


def test_an_unknown_pixel_format_is_refused_with_usb_cams_names():
    with pytest.raises(ValueError, match='pixel_format must be one of yuyv, .*mjpeg'):
        CaptureRequest(pixel_format='h265')


def test_a_video_file_reports_its_own_size_and_a_size_asked_of_it_differs(video):
    capture = LatestFrameCapture(video, time.monotonic, request=CaptureRequest(
        image_width=640, image_height=480))
    assert (capture.delivered.width, capture.delivered.height) == (WIDTH, HEIGHT)
    assert capture.delivered.fourcc == 'MJPG'
    assert capture.differences()[:2] == [f'image_width 640 asked, {WIDTH} delivered',
                                         f'image_height 480 asked, {HEIGHT} delivered']
    capture.stop()


def test_loop_starts_a_file_over_at_its_end(video):
    gate = threading.Semaphore(0)

    class OneFrameAtATime(Wrapped):
        """Each frame grabbed waits to be let through: the consumer sees every one."""

        def grab(self):
            grabbed = self.capture.grab()
            if grabbed:  # the failing grab at the end goes on to the rewind at once
                assert gate.acquire(timeout=PATIENCE_S)
            return grabbed

    capture = LatestFrameCapture(video, time.monotonic, loop=True, open_capture=OneFrameAtATime)
    capture.start()
    try:
        frames = []
        for _ in range(2 * FRAMES + 3):
            gate.release()
            frames.append(capture.latest(PATIENCE_S))
        assert not capture.finished
        assert capture.counts()['loops'] == 2
    finally:
        gate.release(FRAMES)
        capture.stop()
    # The numbering goes on across the loops; the pictures start again from the first.
    assert [frame.sequence for frame in frames] == list(range(2 * FRAMES + 3))
    assert [frame_index(frame.image) for frame in frames] == [
        number % FRAMES for number in range(2 * FRAMES + 3)]


def test_loop_is_refused_for_a_camera_and_an_empty_file_still_ends(tmp_path):
    with pytest.raises(ValueError, match='loop starts a video file over'):
        LatestFrameCapture(0, time.monotonic, open_capture=FakeCamera(), loop=True)
    path = str(tmp_path / 'short.avi')
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'MJPG'), 30.0, (WIDTH, HEIGHT))
    writer.write(np.zeros((HEIGHT, WIDTH, 3), np.uint8))
    writer.release()

    class EmptyAfterRewind(Wrapped):
        """A file whose rewind gives nothing: looping must not spin for ever."""

        rewound = False

        def set(self, prop, value):  # noqa: A003 (OpenCV's name)
            self.rewound |= prop == cv2.CAP_PROP_POS_FRAMES
            return self.capture.set(prop, value)

        def grab(self):
            return not self.rewound and self.capture.grab()

    with LatestFrameCapture(path, time.monotonic, loop=True,
                            open_capture=EmptyAfterRewind) as capture:
        wait_until(lambda: capture.finished)
        assert capture.counts()['loops'] == 0
