"""Frame sources: open a video, an image folder, a MOTChallenge sequence, a printf
image pattern, a webcam or a network stream, and read its frames one by one.

The camera thread owns pacing and threading; a source only opens its input, describes
it (:class:`SourceInfo`) and hands out the next frame on :meth:`FrameSource.read`.
Every frame is a BGR ``uint8`` array of shape ``(H, W, 3)`` at the input's own
resolution. Frame indices and timestamps are the caller's business.

Bad input is reported as a one-line :class:`~objecttracker.core.errors.UserError` from
:func:`open_source` itself (each source reads its first frame while opening), so a run
never starts on a path that cannot deliver a single frame. A file that cannot be
decoded in the middle of an image sequence raises :class:`SourceReadError` from
:meth:`FrameSource.read`, so the pipeline can end the run naming that file; so does a
video file whose decoder stops before the end of the container's duration (truncated,
:meth:`CaptureSource.read`).

Digits in file names and device indices are ASCII digits only: a name with other digits
(``frame_²³.jpg``, ``٠١٢.jpg``) sorts as text.

Every file is checked to be a regular file before anything reads it (a FIFO would block,
``/dev/zero`` never ends), a folder is listed in one place (:func:`_list_entries`: a
dangling symlink among the frames is a frame that fails, never a silently shorter
sequence), and OpenCV never sees a path it cannot take (a name that is not UTF-8 goes
as ``/proc/self/fd/N``) nor prints its own log lines while a capture opens.
"""

from __future__ import annotations

import abc
import configparser
import contextlib
import errno
import logging
import os
import re
import stat
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np

from objecttracker.core.assets import missing_asset_hint
from objecttracker.core.errors import UserError, one_line, shown
from objecttracker.core.paths import fd_path, is_utf8

log = logging.getLogger(__name__)

#: File extensions (lower case) that count as images in a folder.
IMAGE_EXTENSIONS: frozenset[str] = frozenset(
    {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp"}
)
#: File extensions (lower case) of a video sitting beside a MOT ``seqinfo.ini``.
VIDEO_EXTENSIONS: frozenset[str] = frozenset({".avi", ".mp4", ".mkv", ".mov"})
#: How long opening (and each read of) a network stream may block, in milliseconds.
STREAM_TIMEOUT_MS: int = 5000
#: FFmpeg's options for a stream (OpenCV's ``OPENCV_FFMPEG_CAPTURE_OPTIONS``, unless the
#: user set that): FFmpeg otherwise reads about a second of a stream to find its
#: format, and those frames then come out in a burst, each late, faster than the
#: pipeline takes them (an RTSP camera's first second: latency to 160 ms, drops).
STREAM_FFMPEG_OPTIONS = "fflags;nobuffer|analyzeduration;100000|probesize;32768"
FFMPEG_OPTIONS_VARIABLE = "OPENCV_FFMPEG_CAPTURE_OPTIONS"
#: A live source's first read skips the frames it buffered since it was opened (while
#: the run got ready): a grab that returns in under this fraction of the frame period
#: was waiting in a buffer; at most :data:`BACKLOG_SECONDS` of them are skipped.
BACKLOG_FRACTION = 0.25
BACKLOG_SECONDS = 5.0
#: The frame rates a source may have (``Source.Fps``, a header, ``seqinfo.ini``): a
#: frame every 1000 s to 1000 frames a second, so timestamps and ``--realtime`` sleeps
#: stay finite and sane. A header outside it counts as "rate unknown".
MIN_FPS: float = 0.001
MAX_FPS: float = 1000.0
#: The highest camera device index tried (``/dev/video<N>``).
MAX_DEVICE_INDEX: int = 9999
#: A video may end this long before its container's duration and still be complete.
END_TOLERANCE_MS: float = 500.0

#: The longest file name (bytes) when the file system does not say (Linux's NAME_MAX).
NAME_MAX: int = 255

_PRINTF_RE = re.compile(r"%0?[0-9]*d")
#: One token of a printf pattern's name: ``%%``, a ``%[0][width]d`` field, or a stray ``%``.
_PATTERN_TOKEN = re.compile(r"%(?:(%)|(0?)([0-9]*)d)?")
_NATURAL_RE = re.compile(r"([0-9]+)")


class SourceReadError(UserError):
    """A frame of an already opened source could not be read (e.g. a corrupt image).

    Raised from :meth:`FrameSource.read`; the message names the offending file so the
    pipeline can end the run with that reason.
    """


@dataclass
class SourceInfo:
    """What the camera thread needs to know about a source before reading it.

    ``kind`` is one of ``"video"``, ``"images"``, ``"mot"``, ``"device"``, ``"stream"``;
    ``fps`` is the nominal frame rate (``None`` when unknown, e.g. a plain image folder);
    ``frame_count`` is the number of frames when known in advance; ``size`` is
    ``(width, height)`` of the frames; ``is_live`` is true for webcams and network
    streams, whose frames arrive in real time and cannot be replayed.  ``first_index``
    is the source position (1-based) of the first frame :meth:`FrameSource.read`
    returns: 1, or where :func:`start_at` began; ``frame_count`` counts from there.
    """

    kind: str
    description: str
    fps: float | None
    frame_count: int | None
    size: tuple[int, int] | None
    is_live: bool
    first_index: int = 1


def _to_bgr(frame: np.ndarray) -> np.ndarray:
    """Return ``frame`` as an HxWx3 ``uint8`` BGR array (gray, BGRA and 16-bit converted)."""
    if frame.dtype != np.uint8:
        if frame.dtype == np.uint16:
            frame = (frame >> 8).astype(np.uint8)
        else:
            frame = cv2.convertScaleAbs(frame)
    if frame.ndim == 2 or (frame.ndim == 3 and frame.shape[2] == 1):
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.ndim == 3 and frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    return frame


def _size_of(frame: np.ndarray) -> tuple[int, int]:
    return int(frame.shape[1]), int(frame.shape[0])


def _natural_key(path: Path) -> list[object]:
    """Sort key so that ``img2.jpg`` comes before ``img10.jpg``."""
    return [int(part) if _is_number(part) else part.lower()
            for part in _NATURAL_RE.split(path.name)]


def _is_number(text: str) -> bool:
    """ASCII digits only: ``str.isdigit`` also takes '²' and '٣', which ``int`` refuses
    or reads as another number."""
    return text.isascii() and text.isdecimal()


def _valid_fps(value: float | None) -> bool:
    return value is not None and MIN_FPS <= value <= MAX_FPS


def _warn(message: str) -> None:
    """Log a warning about the user's input as one line (a path may hold a newline)."""
    log.warning("%s", one_line(message))


# --------------------------------------------------------------------------- files


def _file_type(mode: int) -> str:
    """What a file that is not a regular file is, for an error message."""
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "a special file"


def _why_not_opened(path: Path, exc: OSError) -> str:
    """Why ``path`` could not be opened or looked up, in words: a symlink loop and a
    dangling symlink are named as such (``strerror`` says 'Too many levels of symbolic
    links' / 'No such file or directory')."""
    if exc.errno == errno.ELOOP:
        return "symlink loop"
    if exc.errno == errno.ENOENT and os.path.islink(path):
        return f"dangling symlink (to {shown(os.readlink(path))})"
    return exc.strerror or str(exc)


def _stat_source(path: Path) -> os.stat_result | None:
    """``path``'s status, following symlinks, without opening it; ``None`` when nothing is
    there (neither a file nor a symlink: the caller may read it as a pattern).  A symlink
    loop, a dangling symlink or a path that cannot be looked up is a one-line
    :class:`UserError`."""
    try:
        return os.stat(path)
    except (FileNotFoundError, NotADirectoryError) as exc:
        if os.path.islink(path):
            raise UserError(f"path does not exist: {path}: {_why_not_opened(path, exc)}") \
                from None
        return None
    except OSError as exc:
        raise UserError(f"cannot open source {path}: {_why_not_opened(path, exc)}") from None
    except ValueError:  # a NUL byte (a library caller; the config refuses it first)
        raise UserError(f"source path contains a NUL byte: {shown(str(path))}") from None


def _open_regular(path: Path, what: str, error: type[UserError] = UserError) -> int:
    """A read-only descriptor of ``path``, which must be a regular file, else ``error``
    naming it.  Opened non-blocking and checked with ``fstat`` before a byte is read: a
    FIFO neither blocks the open nor the run, a device is never read, and the file
    checked is the file read."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {_why_not_opened(path, exc)}") from None
    except ValueError:
        raise error(f"cannot read {what} {shown(str(path))}: a NUL byte in the name") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise error(f"{what} {path} is not a regular file ({_file_type(mode)})")
    return fd


def _list_entries(folder: Path, extensions: frozenset[str]) -> list[Path]:
    """Every entry of ``folder`` with one of ``extensions`` (lower case) except folders,
    in natural order: the one place a folder of frames (or of videos) is listed.

    An entry that is no readable regular file (a dangling symlink, a FIFO, a file
    without read permission) stays in the list and fails when its turn comes
    (:func:`_imread`, :func:`_open_video_file`): dropping it would renumber every later
    frame.  A folder with an image-like name is not an image.
    """
    try:
        with os.scandir(folder) as entries:
            found = [Path(entry.path) for entry in entries
                     if Path(entry.name).suffix.lower() in extensions and not entry.is_dir()]
    except OSError as exc:
        raise UserError(f"cannot list folder {folder}: {_why_not_opened(folder, exc)}") \
            from None
    return sorted(found, key=_natural_key)


@contextlib.contextmanager
def _opencv_silenced() -> Iterator[None]:
    """OpenCV's own logging off (``[ERROR:0@…]`` lines of a backend refusing a file or
    device) for the duration, restored after: an input OpenCV cannot open is reported
    in our one line only.  The level is process-wide; it is off only while a capture
    opens.  Left as it is when someone asked for OpenCV's diagnostics
    (``OPENCV_LOG_LEVEL=INFO`` or more verbose)."""
    logging_api = cv2.utils.logging
    previous = logging_api.getLogLevel()
    if previous >= logging_api.LOG_LEVEL_INFO:
        yield
        return
    logging_api.setLogLevel(logging_api.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        logging_api.setLogLevel(previous)


def _capture_with_first(*args: object) -> tuple[cv2.VideoCapture, np.ndarray | None]:
    """``cv2.VideoCapture(*args)`` and its first frame (``None`` when it delivers none),
    opened with OpenCV's logging silenced: how every capture is opened."""
    with _opencv_silenced():
        capture = cv2.VideoCapture(*args)
        first = _first_frame(capture) if capture.isOpened() else None
    return capture, first


class FrameSource(abc.ABC):
    """A sequential supply of BGR frames; ``read()`` returns ``None`` at end of stream.

    Use as a context manager (closes on exit) or iterate over it to get every
    remaining frame. Reading after :meth:`close` returns ``None``.
    """

    info: SourceInfo
    #: Times the source was opened again after it stopped (a :class:`ReconnectingSource`).
    reconnects: int = 0

    @abc.abstractmethod
    def read(self) -> np.ndarray | None:
        """Return the next frame (HxWx3 BGR ``uint8``), or ``None`` when the source is exhausted."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the underlying capture or file handles; safe to call twice."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __iter__(self) -> Iterator[np.ndarray]:
        while (frame := self.read()) is not None:
            yield frame

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.info.description!r})"


class CaptureSource(FrameSource):
    """Frames from a ``cv2.VideoCapture`` (video file, webcam or network stream).

    The first frame is read while constructing (callers check it via ``first``) so that
    an input that opens but delivers nothing fails in :func:`open_source`.
    """

    def __init__(self, capture: cv2.VideoCapture, info: SourceInfo, first: np.ndarray,
                 expected: int | None = None) -> None:
        self._capture: cv2.VideoCapture | None = capture
        self._pending: np.ndarray | None = first
        self.info = info
        self._expected = expected  # frames the file's header promises (video files only)
        self._delivered = 0
        self._last_ms = capture.get(cv2.CAP_PROP_POS_MSEC)  # of the last frame decoded
        self._header_fps = _capture_fps(capture)  # the file's own rate, not Source.Fps
        self._first_at = time.monotonic()  # when the first frame was read

    def read(self) -> np.ndarray | None:
        if self._pending is not None:
            frame, self._pending = self._pending, None
            if self.info.is_live:  # old by now, if the run took time to get ready
                frame = self._skip_backlog(frame)
            if frame is not None:
                self._delivered += 1
            return frame
        if self._capture is None:
            return None
        ok, frame = self._capture.read()
        if not ok or frame is None or frame.size == 0:
            if self._ended_early():
                # The file is cut off or corrupt, which must not pass for a normal end.
                expected, self._expected = self._expected, None
                raise SourceReadError(
                    f"{self.info.description} ended after {self._delivered} of {expected} "
                    "frames (file truncated or corrupt)")
            return None
        self._delivered += 1
        self._last_ms = self._capture.get(cv2.CAP_PROP_POS_MSEC)
        return _to_bgr(frame)

    def _skip_backlog(self, first: np.ndarray) -> np.ndarray | None:
        """The newest frame of a live source whose first frame was read a while ago:
        the frames it buffered meanwhile come out at once, each late (an RTSP camera
        fills a second of them while the detectors load), so they are skipped up to
        the first one the source had to wait for.  ``first`` when no time passed."""
        period = 1.0 / self.info.fps if self.info.fps else 0.0
        if not period or time.monotonic() - self._first_at < 2 * period:
            return first
        assert self._capture is not None
        for _ in range(max(1, round(BACKLOG_SECONDS / period))):
            started = time.monotonic()
            if not self._capture.grab():
                return None
            if time.monotonic() - started >= BACKLOG_FRACTION * period:
                break  # it had to wait: the newest frame
        ok, frame = self._capture.retrieve()
        return _to_bgr(frame) if ok and frame is not None and frame.size else None

    def _ended_early(self) -> bool:
        """Whether the decoder stopped before the end of the video.

        The header's frame count is only an estimate (duration x nominal rate; a
        variable-frame-rate file has fewer frames), so the count alone does not decide:
        the video is cut off when its last decoded frame's timestamp lies more than
        ``END_TOLERANCE_MS`` (or two frame periods) before the container's duration,
        count / rate. Without timestamps, more than one frame short of the count is.
        """
        if self._expected is None or self._delivered >= self._expected - 1:
            return False
        fps = self._header_fps
        if not fps or not self._last_ms or not np.isfinite(self._last_ms):
            return True
        duration_ms = self._expected / fps * 1000.0
        return self._last_ms + max(END_TOLERANCE_MS, 2000.0 / fps) < duration_ms

    def close(self) -> None:
        self._pending = None
        if self._capture is not None:
            self._capture.release()
            self._capture = None


class ImageListSource(FrameSource):
    """Frames decoded one by one from a list of image files (folder, MOT imDir, pattern).

    The first image is decoded while constructing; a later file that cannot be decoded
    raises :class:`SourceReadError` naming it rather than being skipped silently, because
    a hole in the sequence would shift every later frame index.
    """

    def __init__(self, files: list[Path], kind: str, description: str, fps: float | None) -> None:
        if not files:  # callers report the user-facing reason; this is a guard
            raise UserError(f"no images in {description}")
        self._files = files
        self._next = 1
        self._closed = False
        self._pending: np.ndarray | None = _imread(files[0])
        self.info = SourceInfo(
            kind=kind,
            description=description,
            fps=fps,
            frame_count=len(files),
            size=_size_of(self._pending),
            is_live=False,
        )


    @property
    def files(self) -> tuple[Path, ...]:
        """The image files, in frame order (the GUI's slider preview reads them)."""
        return tuple(self._files)
    def read(self) -> np.ndarray | None:
        if self._closed:
            return None
        if self._pending is not None:
            frame, self._pending = self._pending, None
            return frame
        if self._next >= len(self._files):
            return None
        path = self._files[self._next]
        self._next += 1
        return _imread(path)

    def close(self) -> None:
        self._closed = True
        self._pending = None


def _imread(path: Path) -> np.ndarray:
    """Decode one image as BGR, raising :class:`SourceReadError` naming it on failure
    (also when it is no regular file: a dangling symlink, a FIFO, a device)."""
    fd = _open_regular(path, "image", SourceReadError)
    try:
        with open(fd, "rb") as handle:
            data = np.fromfile(handle, dtype=np.uint8)
    except OSError as exc:
        raise SourceReadError(f"cannot read image {path}: {exc.strerror or exc}") from None
    try:
        frame = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    except cv2.error as exc:  # e.g. a header claiming more than CV_IO_MAX_IMAGE_PIXELS
        reason = " ".join((getattr(exc, "err", "") or str(exc)).split())
        raise SourceReadError(f"cannot decode image {path}: OpenCV refused it ({reason})") \
            from None
    if frame is None:
        raise SourceReadError(f"cannot decode image {path}")
    return _to_bgr(frame)


# --------------------------------------------------------------------------- opening


def open_source(
    spec: str | int | Path, *,
    fps: float | None = None,
    stream_timeout_ms: int = STREAM_TIMEOUT_MS,
    reconnect: float = 0.0,
) -> FrameSource:
    """Open ``spec`` as a frame source, choosing the kind from its form.

    * an ``int`` or all-digit string: webcam device index;
    * a string with ``"://"``: network stream (rtsp, http, udp, ...), opened by OpenCV
      with ``stream_timeout_ms`` as open/read timeout where the backend supports it,
      and opened again for up to ``reconnect`` s when it stops (if that is not 0);
    * a directory with ``seqinfo.ini`` (or the ``seqinfo.ini`` itself): MOTChallenge
      sequence; frames from ``imDir``, or from a video beside ``seqinfo.ini`` when
      ``imDir`` is absent, at seqinfo's ``frameRate``;
    * any other directory: image folder in natural sort order;
    * a string with a printf pattern such as ``%06d``: numbered image sequence starting
      at 0 or 1 and ending at the first missing number;
    * a single image file: a one-frame image source; any other regular file: video.

    ``fps`` overrides the detected frame rate for every kind. Raises a one-line
    :class:`UserError` naming the input when it cannot deliver a first frame, and before
    reading anything when it is neither a folder nor a regular file (a FIFO, a device,
    a symlink loop).
    """
    if fps is not None and not _valid_fps(fps):
        raise UserError(f"fps must be from {MIN_FPS:g} to {MAX_FPS:g}, got {fps}")
    if isinstance(spec, bool):
        raise UserError(f"not a frame source: {shown(spec)}")
    if isinstance(spec, int):
        return _open_device(spec, fps)
    if isinstance(spec, Path):
        spec = str(spec)
    text = spec.strip()
    if not text:
        raise UserError("empty source: give a video, image folder, pattern, device or URL")
    if _is_number(text):
        return _open_device(int(text), fps)
    if text.lower().startswith("file://"):
        text = text[len("file://"):]
    elif "://" in text:
        return _open_stream(text, fps, stream_timeout_ms, reconnect)

    path = Path(text).expanduser()
    status = _stat_source(path)
    if status is None:
        if _PRINTF_RE.search(path.name):
            return _open_pattern(path, fps)
        raise UserError(f"path does not exist: {path}{missing_asset_hint(path)}")
    if stat.S_ISDIR(status.st_mode):
        if (path / "seqinfo.ini").is_file():
            return _open_mot(path, fps)
        return _open_folder(path, fps)
    if not stat.S_ISREG(status.st_mode):
        raise UserError(f"source {path} is not a regular file ({_file_type(status.st_mode)})")
    if path.name == "seqinfo.ini":
        return _open_mot(path.parent, fps)
    if path.suffix.lower() in IMAGE_EXTENSIONS:
        return ImageListSource([path], "images", f"image {path}", fps)
    return _open_video_file(path, fps, kind="video", description=f"video {path}")


def _capture_fps(capture: cv2.VideoCapture) -> float | None:
    value = capture.get(cv2.CAP_PROP_FPS)
    return float(value) if _valid_fps(value) else None


def _capture_count(capture: cv2.VideoCapture) -> int | None:
    value = capture.get(cv2.CAP_PROP_FRAME_COUNT)
    return int(value) if value and value > 0 and np.isfinite(value) else None


def _first_frame(capture: cv2.VideoCapture) -> np.ndarray | None:
    ok, frame = capture.read()
    if not ok or frame is None or frame.size == 0:
        return None
    return _to_bgr(frame)


def _open_video_file(path: Path, fps: float | None, *, kind: str,
                     description: str) -> CaptureSource:
    """The one way a video file is opened, given directly or beside a MOT
    ``seqinfo.ini``: a regular file (checked before OpenCV reads a byte), its first frame
    read, and the frame count of its header as the length it is expected to have, so a
    truncated file ends the run as truncated (:meth:`CaptureSource.read`) whichever way
    it came.  ``fps``: the rate to report (``None``: the header's).  A path that is not
    UTF-8 reaches OpenCV as ``/proc/self/fd/N`` of the file checked."""
    fd = _open_regular(path, "video")
    try:
        name = str(path) if is_utf8(str(path)) else fd_path(fd)
        capture, first = _capture_with_first(name)
    finally:
        os.close(fd)  # OpenCV holds its own descriptor
    if first is None:
        capture.release()
        raise UserError(f"not a readable video: {path}")
    count = _capture_count(capture)
    info = SourceInfo(kind=kind, description=description,
                      fps=fps if fps is not None else _capture_fps(capture),
                      frame_count=count, size=_size_of(first), is_live=False)
    return CaptureSource(capture, info, first, expected=count)


def _open_device(index: int, fps: float | None) -> FrameSource:
    if not 0 <= index <= MAX_DEVICE_INDEX:  # OpenCV takes a C int, and none is that high
        raise UserError(f"cannot open camera device {index}")
    return _live_source((index,), "device", f"camera device {index}", fps,
                        f"cannot open camera device {index}")


def _live_source(args: tuple[object, ...], kind: str, description: str,
                 fps: float | None, error: str) -> FrameSource:
    """A live source from ``cv2.VideoCapture(*args)``, or ``UserError(error)`` when it
    delivers no first frame."""
    capture, first = _capture_with_first(*args)
    if first is None:
        capture.release()
        raise UserError(error)
    info = SourceInfo(kind=kind, description=description,
                      fps=fps if fps is not None else _capture_fps(capture),
                      frame_count=None, size=_size_of(first), is_live=True)
    return CaptureSource(capture, info, first)


def _open_stream(url: str, fps: float | None, timeout_ms: int,
                 reconnect: float = 0.0) -> FrameSource:
    """Open a network stream through OpenCV (FFmpeg) with bounded open/read timeouts;
    with ``reconnect`` > 0 s, one opened again when it stops (:class:`ReconnectingSource`).

    The URL is handed to OpenCV as data, never to a shell. There is deliberately no
    retry without the timeouts when FFmpeg refuses the URL: an untimed retry is what
    could hang on a silent host.
    """
    if reconnect > 0:
        return ReconnectingSource(_open_stream(url, fps, timeout_ms),
                                  lambda: _open_stream(url, fps, timeout_ms), reconnect)
    if not is_utf8(url):
        raise UserError(f"cannot open stream {url}: the URL is not valid UTF-8")
    params = [
        cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(timeout_ms),
        cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(timeout_ms),
    ]
    error = f"cannot open stream {url}"
    with _ffmpeg_options(STREAM_FFMPEG_OPTIONS):
        try:
            return _live_source((url, cv2.CAP_FFMPEG, params), "stream", f"stream {url}",
                                fps, error)
        except (cv2.error, TypeError):  # no FFmpeg: any other backend, still timed out
            return _live_source((url, cv2.CAP_ANY, params), "stream", f"stream {url}",
                                fps, error)


@contextlib.contextmanager
def _ffmpeg_options(options: str) -> Iterator[None]:
    """OpenCV's FFmpeg options for the captures opened inside (it reads them from the
    environment as it opens one), unless the user set their own; restored after."""
    if FFMPEG_OPTIONS_VARIABLE in os.environ:
        yield
        return
    os.environ[FFMPEG_OPTIONS_VARIABLE] = options
    try:
        yield
    finally:
        os.environ.pop(FFMPEG_OPTIONS_VARIABLE, None)


def _open_folder(folder: Path, fps: float | None) -> FrameSource:
    files = _list_entries(folder, IMAGE_EXTENSIONS)
    if not files:
        raise UserError(f"no images in folder {folder}")
    return ImageListSource(files, "images", f"image folder {folder}", fps)


@dataclass(frozen=True)
class _Pattern:
    """A printf image pattern's file name, parsed: ``prefix``, one ``%[0][width]d``
    field, ``suffix`` (``%%`` read as ``%``), in the folder ``parent`` (taken as it is)."""

    parent: Path
    prefix: str
    zero: bool
    width: int
    suffix: str

    def path(self, number: int) -> Path:
        digits = f"{number:0{self.width}d}" if self.zero else f"{number:{self.width}d}"
        return self.parent / f"{self.prefix}{digits}{self.suffix}"


def _parse_pattern(pattern: Path) -> _Pattern:
    """``pattern``'s name as a :class:`_Pattern`, or a one-line :class:`UserError`.

    Parsed here rather than formatted with Python's ``%`` (which also takes ``%s``,
    ``%.300d``, ``%(key)d``), and the field width checked before any name is made: a
    name longer than the file system allows (``%0300d``) is refused at once, as is
    ``%0999999999d``, which ``%`` would spend seconds and gigabytes formatting.
    """
    name = pattern.name
    pieces = [""]  # the text before the field, then the text after it
    field: tuple[bool, str] | None = None
    position = 0
    for token in _PATTERN_TOKEN.finditer(name):
        pieces[-1] += name[position:token.start()]
        position = token.end()
        if token.group(1):  # %%: a literal %
            pieces[-1] += "%"
        elif token.group(0) == "%" or field is not None:  # a % of no field, a 2nd field
            raise UserError(f"bad image pattern (one %d-style field expected): {pattern}")
        else:
            field = (token.group(2) == "0", token.group(3))
            pieces.append("")
    pieces[-1] += name[position:]
    if field is None:
        raise UserError(f"bad image pattern (one %d-style field expected): {pattern}")
    prefix, suffix = pieces
    zero, digits = field
    try:
        name_max = os.pathconf(pattern.parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = NAME_MAX
    shown_width = digits.lstrip("0") or "0"
    width = int(shown_width) if len(shown_width) <= 6 else 10 ** 6  # never a huge int
    if len(os.fsencode(prefix + suffix)) + max(width, 1) > name_max:
        raise UserError(f"bad image pattern {pattern}: a field width of {shown_width} makes "
                        f"file names longer than {name_max} bytes (the file system's limit)")
    return _Pattern(pattern.parent, prefix, zero, width, suffix)


def _open_pattern(pattern: Path, fps: float | None) -> FrameSource:
    """A printf-numbered sequence: start at 0 or 1, stop at the first missing number.

    A number whose entry exists but is no readable image (a dangling symlink, a FIFO)
    belongs to the sequence and fails when its turn comes, as in a folder.
    """
    parsed = _parse_pattern(pattern)
    start = 0 if os.path.lexists(parsed.path(0)) else 1
    files: list[Path] = []
    index = start
    while os.path.lexists(candidate := parsed.path(index)):
        files.append(candidate)
        index += 1
    if not files:
        raise UserError(f"no files match pattern {pattern} (tried numbers 0 and 1)")
    return ImageListSource(files, "images", f"image pattern {pattern}", fps)


def _seqinfo_int(section: configparser.SectionProxy, key: str, ini: Path) -> int | None:
    raw = section.get(key)
    if raw is None or not raw.strip():
        return None
    if not _is_number(raw.strip()):
        raise UserError(f"malformed {ini}: {key}={shown(raw)} is not an integer")
    value = int(raw.strip())
    if value <= 0:
        raise UserError(f"malformed {ini}: {key}={shown(raw)} must be positive")
    return value


def _read_seqinfo(ini: Path) -> configparser.SectionProxy:
    """The ``[Sequence]`` section of a ``seqinfo.ini`` (``UserError`` naming the file)."""
    parser = configparser.ConfigParser(interpolation=None)
    try:
        with ini.open(encoding="utf-8") as handle:
            parser.read_file(handle)
    except (configparser.Error, UnicodeDecodeError) as exc:
        reason = " ".join(str(exc).split())
        raise UserError(f"malformed {ini}: {reason}") from None
    except OSError as exc:
        raise UserError(f"cannot read {ini}: {exc.strerror or exc}") from None
    if not parser.has_section("Sequence"):
        raise UserError(f"malformed {ini}: no [Sequence] section")
    return parser["Sequence"]


def _open_mot_video(seq_dir: Path, im_dir: str, name: str, rate: float | None,
                    seq_length: int | None, ini: Path) -> FrameSource:
    """A MOT sequence folder without its image folder: the video beside ``seqinfo.ini``,
    opened as a video given directly is (:func:`_open_video_file`: a cut-off file ends
    the run as truncated).  A ``seqLength`` that disagrees with the video's own count
    is a warning, as it is beside an image folder: the file's frames are what is run."""
    videos = _list_entries(seq_dir, VIDEO_EXTENSIONS)
    if not videos:
        raise UserError(f"MOT sequence {seq_dir} has no {im_dir}/ folder and no video")
    if len(videos) > 1:
        _warn(f"{seq_dir}: several videos, using {videos[0].name}")
    source = _open_video_file(videos[0], rate, kind="mot",
                              description=f"MOT sequence {name} ({videos[0]})")
    count = source.info.frame_count
    if seq_length is not None and count is not None and count != seq_length:
        _warn(f"{ini}: seqLength={seq_length} but the video {videos[0].name} has "
              f"{count} frames")
    return source


def _open_mot(seq_dir: Path, fps: float | None) -> FrameSource:
    """A MOTChallenge sequence directory described by its ``seqinfo.ini``."""
    ini = seq_dir / "seqinfo.ini"
    section = _read_seqinfo(ini)
    raw_rate = section.get("frameRate")
    try:
        frame_rate = float(raw_rate) if raw_rate is not None and raw_rate.isascii() else None
    except ValueError:
        frame_rate = None
    if not _valid_fps(frame_rate):
        raise UserError(f"malformed {ini}: frameRate={shown(raw_rate)} must be a number from "
                        f"{MIN_FPS:g} to {MAX_FPS:g}")
    seq_length = _seqinfo_int(section, "seqLength", ini)
    width = _seqinfo_int(section, "imWidth", ini)
    height = _seqinfo_int(section, "imHeight", ini)
    im_dir = (section.get("imDir") or "img1").strip()
    im_ext = (section.get("imExt") or ".jpg").strip().lower()
    if not im_ext.startswith("."):
        im_ext = "." + im_ext
    name = (section.get("name") or seq_dir.name).strip()
    rate = fps if fps is not None else frame_rate

    frames_dir = seq_dir / im_dir
    source: FrameSource
    if frames_dir.is_dir():
        files = _list_entries(frames_dir, frozenset({im_ext}))
        if not files:
            raise UserError(f"no images in folder {frames_dir} (imExt {im_ext})")
        if seq_length is not None and len(files) != seq_length:
            _warn(f"{ini}: seqLength={seq_length} but {len(files)} {im_ext} files in "
                  f"{frames_dir}")
        source = ImageListSource(files, "mot", f"MOT sequence {name} ({seq_dir})", rate)
    else:
        source = _open_mot_video(seq_dir, im_dir, name, rate, seq_length, ini)

    if width is not None and height is not None and source.info.size != (width, height):
        _warn(f"{ini}: imWidth x imHeight = {width}x{height} but frames are "
              f"{source.info.size[0]}x{source.info.size[1]}")  # type: ignore[index]
    return source


class ReconnectingSource(FrameSource):
    """A live stream opened again when it stops (a camera rebooting, a network cut):
    after a failed read, :meth:`read` tries ``reopen`` (one open timeout each, a
    second apart) for up to ``seconds``, and goes on with the first frame of the
    stream that answers.  Its frames are numbered on from the last one (the frames
    the camera sent meanwhile were never received); :attr:`reconnects` counts the
    times.  Not back in time: :class:`SourceReadError`.  ``clock`` and ``sleep``
    are the wall clock's, replaceable in tests."""

    RETRY_SECONDS = 1.0

    def __init__(self, inner: FrameSource, reopen: Callable[[], FrameSource],
                 seconds: float, *, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.inner: FrameSource | None = inner
        self.info = inner.info
        self.reconnects = 0
        self._reopen, self._seconds = reopen, seconds
        self._clock, self._sleep = clock, sleep

    def read(self) -> np.ndarray | None:
        if self.inner is None:
            return None
        try:
            frame = self.inner.read()
        except SourceReadError:
            frame = None
        return frame if frame is not None else self._reconnected()

    def _reconnected(self) -> np.ndarray | None:
        """The first frame of the stream opened again (see the class)."""
        if self.inner is not None:
            self.inner.close()
            self.inner = None
        deadline = self._clock() + self._seconds
        while True:
            try:
                self.inner = self._reopen()
            except UserError:
                pass
            else:
                frame = self.inner.read()
                if frame is not None:
                    self.reconnects += 1
                    return frame
                self.inner.close()
                self.inner = None
            remaining = deadline - self._clock()
            if remaining <= 0:
                raise SourceReadError(f"{self.info.description} stopped and did not answer "
                                      f"again within {self._seconds:g} s")
            self._sleep(min(self.RETRY_SECONDS, remaining))

    def close(self) -> None:
        if self.inner is not None:
            self.inner.close()
            self.inner = None


class _StartedAt(FrameSource):
    """``inner`` with its first ``skipped`` frames read and dropped (see :func:`start_at`)."""

    @property
    def reconnects(self) -> int:  # type: ignore[override]
        return self.inner.reconnects

    def __init__(self, inner: FrameSource, skipped: int) -> None:
        self.inner = inner
        self.skipped = skipped
        count = inner.info.frame_count
        self.info = replace(inner.info, first_index=inner.info.first_index + skipped,
                            frame_count=max(0, count - skipped) if count else count)

    def read(self) -> np.ndarray | None:
        return self.inner.read()

    def close(self) -> None:
        self.inner.close()


def continued(source: FrameSource, frames_read: int) -> FrameSource:
    """``source`` after a run read ``frames_read`` frames from it: the same open source,
    numbered on from there (a run that goes on with other settings)."""
    if isinstance(source, _StartedAt):
        source, frames_read = source.inner, frames_read + source.skipped
    return _StartedAt(source, frames_read) if frames_read else source


def start_at(source: FrameSource, frame: int) -> FrameSource:
    """``source`` from its frame ``frame`` (1-based) on, for seeking a file or folder.

    The frames before are decoded and dropped: exact for every format (a codec's own
    seek may land on another frame), at the cost of decoding them.  A live source
    cannot be sought (:class:`UserError`); a ``frame`` past the end gives a source
    that is already at its end.
    """
    if frame < 1:
        raise UserError(f"frame numbers start at 1, got {frame}")
    if source.info.is_live and frame > 1:
        raise UserError(f"cannot seek in a live source ({source.info.description})")
    skipped = 0
    while skipped < frame - 1 and source.read() is not None:
        skipped += 1
    return _StartedAt(source, skipped) if skipped else source
