"""
Frames from an OpenCV source, the newest only, stamped when they were captured.

Reading a camera with ``cv2.VideoCapture.read()`` from a timer gives the controller a
wrong measurement delay twice over: OpenCV's V4L2 backend queues 4 buffers, so ``read()``
can return a frame several periods old, and a stamp taken before ``read()`` is earlier
than the frame itself. :class:`LatestFrameCapture` instead runs a grab thread that keeps
only the newest frame (a one-slot buffer: a frame nobody took before the next one came is
replaced and counted as ``overwritten``; nothing queues) and stamps each frame in the
caller's clock (seconds):

- V4L2 (a local camera): the driver's buffer timestamp. OpenCV's ``cap_v4l.cpp`` keeps
  ``v4l2_buffer.timestamp`` of the buffer that ``grab()`` dequeued (``VIDIOC_DQBUF``) and
  returns it as ``CAP_PROP_POS_MSEC`` (ms; 0 before the first frame); drivers stamp on
  CLOCK_MONOTONIC (``V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC``, which OpenCV does not check).
  With ``t_b`` that time in s: ``stamp = now() - (monotonic() - t_b)``. A buffer time that
  is not plausibly monotonic (``0 <= monotonic() - t_b < MAX_BUFFER_AGE_S`` fails: no time
  yet, or a driver on another clock) is counted and replaced by the grab time.
- anything else (video files, network streams, other backends, where ``CAP_PROP_POS_MSEC``
  is a position in the media, not a clock): ``now()`` taken right after ``grab()`` returns.

``grab()`` and ``retrieve()`` are separate calls so that the stamp belongs to the grab and
not to the decoding after it.

What the camera is asked for (:class:`CaptureRequest`: width, height, pixel format and
frame rate, named as usb_cam names them) is set before the first grab, then read back
(:attr:`LatestFrameCapture.delivered`): OpenCV's ``set()`` silently keeps whatever a camera
cannot do, so :meth:`CaptureRequest.differences` says what was asked and not delivered.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import threading
import time
from typing import Any, Callable, NamedTuple, Optional, Union

import cv2
import numpy as np

from visual_tracking.core.settings import one_of

#: Oldest driver buffer time (s) believed: OpenCV's queue holds at most 10 frames, so a
#: larger age means the buffer time is on another clock (or not set yet).
MAX_BUFFER_AGE_S = 2.0


#: usb_cam's ``pixel_format`` values and the V4L2 FOURCC each asks the camera for: the
#: ``*2rgb`` modes differ from the plain ones only in what usb_cam publishes, and OpenCV
#: converts every format to BGR itself.
PIXEL_FORMATS = {'yuyv': 'YUYV', 'yuyv2rgb': 'YUYV', 'uyvy': 'UYVY', 'uyvy2rgb': 'UYVY',
                 'mjpeg': 'MJPG', 'mjpeg2rgb': 'MJPG', 'raw_mjpeg': 'MJPG', 'rgb8': 'RGB3',
                 'mono8': 'GREY', 'mono16': 'Y16 ', 'y102mono8': 'Y10 ', 'm4202rgb': 'M420'}
#: A delivered frame rate within this of the one asked for is the one asked for (Hz):
#: V4L2 reports the driver's frame interval as a fraction, e.g. 1001/30000 s.
FRAMERATE_TOLERANCE = 0.05


def fourcc_text(code: float) -> str:
    """Return the four characters of an OpenCV FOURCC code (``CAP_PROP_FOURCC``), '' for 0."""
    number = int(code)
    return '' if number <= 0 else ''.join(chr((number >> (8 * i)) & 0xFF) for i in range(4))


@dataclass(frozen=True)
class CaptureFormat:
    """Frame size (px), FOURCC and frame rate (Hz) of a capture; 0 and '' are "any"."""

    width: int = 0
    height: int = 0
    fourcc: str = ''
    framerate: float = 0.0


@dataclass(frozen=True)
class CaptureRequest:
    """
    What to ask the camera for, with usb_cam's names; 0 and '' leave the camera's own.

    ``pixel_format`` is one of :data:`PIXEL_FORMATS`' names (``mjpeg`` asks for MJPG),
    ``framerate`` is in Hz.
    """

    image_width: int = 0
    image_height: int = 0
    pixel_format: str = ''
    framerate: float = 0.0

    def __post_init__(self) -> None:
        reason = one_of(self.pixel_format, (*PIXEL_FORMATS, ''))
        if reason is not None:
            raise ValueError(f'pixel_format {reason}')

    @property
    def asked(self) -> CaptureFormat:
        """Return the request as a :class:`CaptureFormat` (FOURCC, not usb_cam's name)."""
        return CaptureFormat(self.image_width, self.image_height,
                             PIXEL_FORMATS.get(self.pixel_format, ''), self.framerate)

    def differences(self, delivered: CaptureFormat) -> list[str]:
        """Return, in words, each thing asked for that ``delivered`` is not."""
        asked = self.asked
        found = []
        if asked.width and asked.width != delivered.width:
            found.append(f'image_width {asked.width} asked, {delivered.width} delivered')
        if asked.height and asked.height != delivered.height:
            found.append(f'image_height {asked.height} asked, {delivered.height} delivered')
        if asked.fourcc and asked.fourcc != delivered.fourcc:
            found.append(f'pixel_format {self.pixel_format} ({asked.fourcc.strip()}) asked, '
                         f'{delivered.fourcc.strip() or "unknown"} delivered')
        if asked.framerate and not delivered.framerate:
            # Some backends cannot tell (0): not a refusal, but not a confirmation either.
            found.append(f'framerate {asked.framerate:g} Hz asked, not reported by the capture')
        elif asked.framerate and abs(asked.framerate - delivered.framerate) > (
                FRAMERATE_TOLERANCE):
            found.append(f'framerate {asked.framerate:g} Hz asked, {delivered.framerate:g} Hz '
                         'delivered')
        return found


class CapturedFrame(NamedTuple):
    """One frame: a BGR uint8 image, its capture stamp (s, caller's clock), its number."""

    image: np.ndarray
    stamp: float
    #: 0 for the first frame grabbed, one more per grab: a gap is a frame never returned.
    sequence: int


class CaptureError(RuntimeError):
    """The grab thread failed: raised by :meth:`LatestFrameCapture.latest`, cause attached."""


def capture_source(source: Union[int, str]) -> Union[int, str]:
    """Return a device index for an int or a digit string, else the string (file or URL)."""
    if isinstance(source, str) and source.isdigit():
        return int(source)
    return source


class LatestFrameCapture:
    """
    A ``cv2.VideoCapture`` for ``source`` read by a thread that keeps only the newest frame.

    ``now`` is the caller's clock (s) for the stamps; it is called from the grab thread.
    ``buffers`` is the ``CAP_PROP_BUFFERSIZE`` requested (V4L2 honours 1..10; whether the
    backend accepted it is :attr:`buffer_size_set`). The default 2 rather than 1: the grab
    thread already takes each frame as soon as it is dequeued, so a second buffer adds no
    age, while with one the driver has nowhere to put the frame that arrives during
    ``retrieve()`` and can drop every other one. ``rate_limit`` (frames/s) paces the grab
    loop of a video FILE only: a file has no real time, so unpaced its frames come as fast
    as they decode and their stamps say when they were read, not when they were recorded;
    a camera or stream is paced by its own clock, where pacing the loop would only let
    frames age in the driver's queue. ``open_capture`` opens the source (tests inject
    instrumented captures). ``on_frame`` is called from the grab thread whenever a frame is
    ready and when the thread ends, so a node can wake its executor instead of polling.
    ``request`` is applied to the capture before the first grab (the FOURCC first: V4L2
    offers sizes and rates per format), and :attr:`delivered` is what the capture then
    reports. Open failure: ValueError naming the source.

    ``loop`` starts a video file over at its end (``CAP_PROP_POS_FRAMES`` 0; counted in
    ``loops``); it is refused for a source that is not a file. Otherwise a source whose
    ``grab()`` fails (the end of a file, a camera unplugged) ends the thread:
    :attr:`finished` becomes True and, once its last frame was taken, :meth:`latest`
    returns None. An exception in the thread also finishes it and is
    re-raised by every :meth:`latest` as :class:`CaptureError`.
    """

    def __init__(self, source: Union[int, str], now: Callable[[], float],
                 rate_limit: Optional[float] = None, buffers: int = 2,
                 open_capture: Callable[[Union[int, str]], Any] = cv2.VideoCapture,
                 on_frame: Optional[Callable[[], None]] = None,
                 request: CaptureRequest = CaptureRequest(), loop: bool = False) -> None:
        if rate_limit is not None and not rate_limit > 0.0:
            raise ValueError(f'rate_limit must be positive (frames/s), got {rate_limit!r}')
        self.source = capture_source(source)
        #: Whether the source is a video file (it ends; a camera ending is a fault).
        self.is_file = isinstance(self.source, str) and os.path.isfile(self.source)
        if loop and not self.is_file:
            raise ValueError(f'loop starts a video file over at its end; {source!r} is not a '
                             'file')
        self._capture = open_capture(self.source)
        if not self._capture.isOpened():
            self._capture.release()
            raise ValueError(f'cannot open OpenCV capture source {source!r}')
        self._now = now
        self._on_frame = on_frame
        #: Name of OpenCV's backend for the source, e.g. 'V4L2', 'FFMPEG'.
        self.backend = self._capture.getBackendName()
        #: Whether the backend accepted the requested ``CAP_PROP_BUFFERSIZE``.
        self.buffer_size_set = bool(self._capture.set(cv2.CAP_PROP_BUFFERSIZE, buffers))
        #: Whether stamps come from the driver's buffer time (V4L2), else from the grab time.
        self.buffer_stamps = self.backend == 'V4L2'
        self.request = request
        self._ask(request.asked)
        #: What the capture reports after the request: what frames will really be.
        self.delivered = CaptureFormat(
            int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            fourcc_text(self._capture.get(cv2.CAP_PROP_FOURCC)),
            float(self._capture.get(cv2.CAP_PROP_FPS)))
        self.loop = loop
        #: Wall-clock interval (s) between grabs, None when the source is not paced.
        self.period = 1.0 / rate_limit if rate_limit is not None and self.is_file else None
        self._next_grab = 0.0
        self._ready = threading.Condition()
        self._stopping = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._slot: Optional[CapturedFrame] = None
        self._error: Optional[BaseException] = None
        self._finished = False
        self._sequence = 0
        self._counts = {'frames': 0, 'overwritten': 0, 'retrieve_failures': 0,
                        'implausible_stamps': 0, 'loops': 0}

    def _ask(self, asked: CaptureFormat) -> None:
        if asked.fourcc:
            self._capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*asked.fourcc))
        if asked.width:
            self._capture.set(cv2.CAP_PROP_FRAME_WIDTH, asked.width)
        if asked.height:
            self._capture.set(cv2.CAP_PROP_FRAME_HEIGHT, asked.height)
        if asked.framerate:
            self._capture.set(cv2.CAP_PROP_FPS, asked.framerate)

    def differences(self) -> list[str]:
        """Return, in words, what was asked of the capture and not delivered."""
        return self.request.differences(self.delivered)

    def start(self) -> None:
        """Start the grab thread (once)."""
        if self._thread is not None or self._stopping.is_set():
            raise RuntimeError('the capture was already started')
        self._thread = threading.Thread(target=self._run, name=f'grab {self.source}',
                                        daemon=True)
        self._thread.start()

    def latest(self, timeout: Optional[float]) -> Optional[CapturedFrame]:
        """
        Return the newest frame not returned before, waiting up to ``timeout`` s for one.

        ``timeout`` None waits until a frame comes or the capture ends; 0 does not wait.
        None on timeout, and once the source finished (or :meth:`stop` was called) and its
        last frame was taken. Raises :class:`CaptureError` if the grab thread failed.
        """
        if self._thread is None:
            raise RuntimeError('latest() before start()')
        with self._ready:
            self._ready.wait_for(lambda: self._slot is not None or self._ended, timeout)
            if self._error is not None:
                raise CaptureError(f'capture of {self.source!r} failed: '
                                   f'{self._error!r}') from self._error
            frame, self._slot = self._slot, None
            return frame

    def stop(self) -> None:
        """Stop the grab thread, wait for it to end, release the capture; again: nothing."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        with self._ready:
            self._ready.notify_all()
        if self._thread is not None:
            self._thread.join()
        self._capture.release()

    @property
    def finished(self) -> bool:
        """Whether the source gave its last frame (or the grab thread failed)."""
        return self._finished

    @property
    def running(self) -> bool:
        """Whether the grab thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def error(self) -> Optional[BaseException]:
        """Return what ended the grab thread, None while it did not fail."""
        return self._error

    def counts(self) -> dict[str, int]:
        """Return the frames put in the slot, those overwritten, failures and loops made."""
        with self._ready:
            return dict(self._counts)

    def __enter__(self) -> LatestFrameCapture:
        self.start()
        return self

    def __exit__(self, *exc_info) -> None:
        self.stop()

    @property
    def _ended(self) -> bool:
        return self._finished or self._stopping.is_set()

    def _run(self) -> None:
        exhausted = False
        try:
            while self._wait_turn():
                if not (self._capture.grab() or self._rewound()):
                    exhausted = True
                    break
                stamp = self._stamp()
                sequence, self._sequence = self._sequence, self._sequence + 1
                ok, image = self._capture.retrieve()
                if ok and image is not None:
                    self._offer(CapturedFrame(image, stamp, sequence))
                else:
                    # A grabbed frame that does not decode (a corrupt JPEG) is lost, not fatal.
                    with self._ready:
                        self._counts['retrieve_failures'] += 1
        except Exception as error:  # stored for latest(): the thread must not die silently
            self._error = error
        finally:
            with self._ready:
                self._finished = exhausted or self._error is not None
                self._ready.notify_all()
            self._notify()

    def _wait_turn(self) -> bool:
        """Wait until the next grab is due (paced files only); False once stopping."""
        if self.period is not None:
            delay = self._next_grab - time.monotonic()
            if delay > 0.0 and self._stopping.wait(delay):
                return False
            # From the later of plan and now: a late grab is not followed by a burst.
            self._next_grab = max(self._next_grab, time.monotonic()) + self.period
        return not self._stopping.is_set()

    def _rewound(self) -> bool:
        """With ``loop``, start the file over and grab its first frame; whether that worked."""
        if not self.loop or not self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0):
            return False
        grabbed = self._capture.grab()
        if grabbed:  # an empty file would otherwise loop for ever
            with self._ready:
                self._counts['loops'] += 1
        return grabbed

    def _stamp(self) -> float:
        """Return the capture time in the caller's clock of the frame just grabbed (s)."""
        now = self._now()
        if self.buffer_stamps:
            age = time.monotonic() - self._capture.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if 0.0 <= age < MAX_BUFFER_AGE_S:
                return now - age
            with self._ready:
                self._counts['implausible_stamps'] += 1
        return now

    def _offer(self, frame: CapturedFrame) -> None:
        with self._ready:
            if self._slot is not None:
                self._counts['overwritten'] += 1
            self._slot = frame
            self._counts['frames'] += 1
            self._ready.notify_all()
        self._notify()

    def _notify(self) -> None:
        if self._on_frame is not None:
            self._on_frame()
