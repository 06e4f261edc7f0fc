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
"""

from __future__ import annotations

import abc
import configparser
import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np

from objecttracker.core.assets import missing_asset_hint
from objecttracker.core.errors import UserError

log = logging.getLogger(__name__)

#: File extensions (lower case) that count as images in a folder.
IMAGE_EXTENSIONS: frozenset[str] = frozenset(
    {".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp"}
)
#: File extensions (lower case) of a video sitting beside a MOT ``seqinfo.ini``.
VIDEO_EXTENSIONS: frozenset[str] = frozenset({".avi", ".mp4", ".mkv", ".mov"})
#: How long opening (and each read of) a network stream may block, in milliseconds.
STREAM_TIMEOUT_MS: int = 5000
#: The frame rates a source may have (``Source.Fps``, a header, ``seqinfo.ini``): a
#: frame every 1000 s to 1000 frames a second, so timestamps and ``--realtime`` sleeps
#: stay finite and sane. A header outside it counts as "rate unknown".
MIN_FPS: float = 0.001
MAX_FPS: float = 1000.0
#: The highest camera device index tried (``/dev/video<N>``).
MAX_DEVICE_INDEX: int = 9999
#: A video may end this long before its container's duration and still be complete.
END_TOLERANCE_MS: float = 500.0

_PRINTF_RE = re.compile(r"%0?[0-9]*d")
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


class FrameSource(abc.ABC):
    """A sequential supply of BGR frames; ``read()`` returns ``None`` at end of stream.

    Use as a context manager (closes on exit) or iterate over it to get every
    remaining frame. Reading after :meth:`close` returns ``None``.
    """

    info: SourceInfo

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

    def read(self) -> np.ndarray | None:
        if self._pending is not None:
            frame, self._pending = self._pending, None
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
    """Decode one image as BGR, raising :class:`SourceReadError` naming it on failure."""
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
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
    spec: str | int | Path,
    *,
    fps: float | None = None,
    stream_timeout_ms: int = STREAM_TIMEOUT_MS,
) -> FrameSource:
    """Open ``spec`` as a frame source, choosing the kind from its form.

    * an ``int`` or all-digit string: webcam device index;
    * a string with ``"://"``: network stream (rtsp, http, udp, ...), opened by OpenCV
      with ``stream_timeout_ms`` as open/read timeout where the backend supports it;
    * a directory with ``seqinfo.ini`` (or the ``seqinfo.ini`` itself): MOTChallenge
      sequence; frames from ``imDir``, or from a video beside ``seqinfo.ini`` when
      ``imDir`` is absent, at seqinfo's ``frameRate``;
    * any other directory: image folder in natural sort order;
    * a string with a printf pattern such as ``%06d``: numbered image sequence starting
      at 0 or 1 and ending at the first missing number;
    * a single image file: a one-frame image source;
    * any other file: video.

    ``fps`` overrides the detected frame rate for every kind. Raises a one-line
    :class:`UserError` naming the input when it cannot deliver a first frame.
    """
    if fps is not None and not _valid_fps(fps):
        raise UserError(f"fps must be from {MIN_FPS:g} to {MAX_FPS:g}, got {fps}")
    if isinstance(spec, bool):
        raise UserError(f"not a frame source: {spec!r}")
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
        return _open_stream(text, fps, stream_timeout_ms)

    path = Path(text).expanduser()
    if path.is_dir():
        if (path / "seqinfo.ini").is_file():
            return _open_mot(path, fps)
        return _open_folder(path, fps)
    if path.is_file():
        if path.name == "seqinfo.ini":
            return _open_mot(path.parent, fps)
        if path.suffix.lower() in IMAGE_EXTENSIONS:
            return ImageListSource([path], "images", f"image {path}", fps)
        return _open_video(path, fps)
    if _PRINTF_RE.search(path.name):
        return _open_pattern(path, fps)
    raise UserError(f"path does not exist: {path}{missing_asset_hint(path)}")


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


def _read_video(path: Path) -> tuple[cv2.VideoCapture, np.ndarray]:
    """Open a video file and read its first frame, or raise 'not a readable video'."""
    capture = cv2.VideoCapture(str(path))
    first = _first_frame(capture) if capture.isOpened() else None
    if first is None:
        capture.release()
        raise UserError(f"not a readable video: {path}")
    return capture, first


def _open_video(path: Path, fps: float | None) -> FrameSource:
    capture, first = _read_video(path)
    info = SourceInfo(
        kind="video",
        description=f"video {path}",
        fps=fps if fps is not None else _capture_fps(capture),
        frame_count=_capture_count(capture),
        size=_size_of(first),
        is_live=False,
    )
    return CaptureSource(capture, info, first, expected=info.frame_count)


def _open_device(index: int, fps: float | None) -> FrameSource:
    if not 0 <= index <= MAX_DEVICE_INDEX:  # OpenCV takes a C int, and none is that high
        raise UserError(f"cannot open camera device {index}")
    return _live_source(cv2.VideoCapture(index), "device", f"camera device {index}", fps,
                        f"cannot open camera device {index}")


def _live_source(capture: cv2.VideoCapture, kind: str, description: str,
                 fps: float | None, error: str) -> FrameSource:
    """A live source from an opened capture, or ``UserError(error)`` with no first frame."""
    first = _first_frame(capture) if capture.isOpened() else None
    if first is None:
        capture.release()
        raise UserError(error)
    info = SourceInfo(kind=kind, description=description,
                      fps=fps if fps is not None else _capture_fps(capture),
                      frame_count=None, size=_size_of(first), is_live=True)
    return CaptureSource(capture, info, first)


def _open_stream(url: str, fps: float | None, timeout_ms: int) -> FrameSource:
    """Open a network stream through OpenCV (FFmpeg) with bounded open/read timeouts.

    The URL is handed to OpenCV as data, never to a shell. There is deliberately no
    retry without the timeouts when FFmpeg refuses the URL: an untimed retry is what
    could hang on a silent host.
    """
    params = [
        cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(timeout_ms),
        cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(timeout_ms),
    ]
    try:
        capture = cv2.VideoCapture(url, cv2.CAP_FFMPEG, params)
    except (cv2.error, TypeError):  # no FFmpeg backend: any other, still with the timeouts
        capture = cv2.VideoCapture(url, cv2.CAP_ANY, params)
    return _live_source(capture, "stream", f"stream {url}", fps, f"cannot open stream {url}")


def _list_images(folder: Path, extensions: frozenset[str]) -> list[Path]:
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in extensions]
    return sorted(files, key=_natural_key)


def _open_folder(folder: Path, fps: float | None) -> FrameSource:
    files = _list_images(folder, IMAGE_EXTENSIONS)
    if not files:
        raise UserError(f"no images in folder {folder}")
    return ImageListSource(files, "images", f"image folder {folder}", fps)


def _open_pattern(pattern: Path, fps: float | None) -> FrameSource:
    """A printf-numbered sequence: start at 0 or 1, stop at the first missing number."""
    text = str(pattern)
    try:
        name_of = lambda i: Path(text % i)  # noqa: E731
        name_of(0)
    except (TypeError, ValueError):
        raise UserError(f"bad image pattern (one %d-style field expected): {pattern}") from None
    start = 0 if name_of(0).is_file() else 1
    files: list[Path] = []
    index = start
    while (candidate := name_of(index)).is_file():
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
        raise UserError(f"malformed {ini}: {key}={raw!r} is not an integer")
    value = int(raw.strip())
    if value <= 0:
        raise UserError(f"malformed {ini}: {key}={raw!r} must be positive")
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
                    seq_length: int | None) -> FrameSource:
    """A MOT sequence folder without its image folder: the video beside ``seqinfo.ini``."""
    videos = sorted(
        (p for p in seq_dir.iterdir() if p.is_file() and p.suffix.lower() in VIDEO_EXTENSIONS),
        key=_natural_key,
    )
    if not videos:
        raise UserError(f"MOT sequence {seq_dir} has no {im_dir}/ folder and no video")
    if len(videos) > 1:
        log.warning("%s: several videos, using %s", seq_dir, videos[0].name)
    capture, first = _read_video(videos[0])
    info = SourceInfo(
        kind="mot",
        description=f"MOT sequence {name} ({videos[0]})",
        fps=rate,
        frame_count=seq_length if seq_length is not None else _capture_count(capture),
        size=_size_of(first),
        is_live=False,
    )
    return CaptureSource(capture, info, first)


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
        raise UserError(f"malformed {ini}: frameRate={raw_rate!r} must be a number from "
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
        files = _list_images(frames_dir, frozenset({im_ext}))
        if not files:
            raise UserError(f"no images in folder {frames_dir} (imExt {im_ext})")
        if seq_length is not None and len(files) != seq_length:
            log.warning("%s: seqLength=%d but %d %s files in %s",
                        ini, seq_length, len(files), im_ext, frames_dir)
        source = ImageListSource(files, "mot", f"MOT sequence {name} ({seq_dir})", rate)
    else:
        source = _open_mot_video(seq_dir, im_dir, name, rate, seq_length)

    if width is not None and height is not None and source.info.size != (width, height):
        log.warning("%s: imWidth x imHeight = %dx%d but frames are %dx%d",
                    ini, width, height, *source.info.size)  # type: ignore[misc]
    return source


class _StartedAt(FrameSource):
    """``inner`` with its first ``skipped`` frames read and dropped (see :func:`start_at`)."""

    def __init__(self, inner: FrameSource, skipped: int) -> None:
        self.inner = inner
        count = inner.info.frame_count
        self.info = replace(inner.info, first_index=inner.info.first_index + skipped,
                            frame_count=max(0, count - skipped) if count else count)

    def read(self) -> np.ndarray | None:
        return self.inner.read()

    def close(self) -> None:
        self.inner.close()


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
