"""Recording what the Output view shows: a video of the annotated frames, and snapshots.

No Qt here (OpenCV and numpy only), so it runs on whichever thread the caller likes;
one :class:`VideoRecorder` is used from one thread at a time.

Both write *atomically*: the video goes to a hidden temporary file beside the target
(``.<name>.<random>.tmp<ext>``; the extension stays last because it is what tells
OpenCV's FFmpeg writer the container) and is renamed onto the target by
:meth:`VideoRecorder.stop`, so the target is the old file or the whole new video, never
half a video.  :meth:`VideoRecorder.abort`, leaving a ``with`` block by an exception, or
dropping an unstopped recorder deletes the temporary file.  A snapshot is encoded in
memory and written the same way.  A path that cannot be written is one
:class:`~objecttracker.core.errors.UserError` whose one-line message names it and says why.

Codecs, by the target's extension (both written and read back by the OpenCV pip wheel,
whose FFmpeg has no H.264 encoder): ``.mp4``, ``.m4v``, ``.mov`` MPEG-4 part 2
(``mp4v``), ``.avi``, ``.mkv`` Motion-JPEG (``MJPG``, larger files, cheaper to seek).
MPEG-4 needs even sizes, so a size is rounded down to even numbers.  Frames of another
size than the recording's are scaled to fit it, keeping their aspect ratio, centred on
black.  ``python -m bench.timeline`` measures :meth:`VideoRecorder.write` per 768x576
frame.
"""

from __future__ import annotations

import errno
import math
import os
import secrets
import shutil
import tempfile
import threading
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from objecttracker.core.errors import UserError
from objecttracker.core.paths import is_utf8
from objecttracker.gui.render import Size, fit
from objecttracker.logger.folder import write_atomic

__all__ = ["CODECS", "IMAGE_TYPES", "RecordingInfo", "VideoRecorder", "letterbox", "save_snapshot",
           "temporary_name"]

#: Video extension -> FourCC written for it.
CODECS: dict[str, str] = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v",
                          ".avi": "MJPG", ".mkv": "MJPG"}
#: Image extensions a snapshot can be written as.
IMAGE_TYPES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
FILE_MODE = 0o644


@dataclass(frozen=True)
class RecordingInfo:
    """A finished recording: where it is, how many frames, their size and rate."""

    path: Path
    frames: int
    size: Size  # width, height of every frame in the file
    fps: float


def temporary_name(target: Path) -> Path:
    """A fresh hidden name beside ``target`` that keeps its extension last; in the
    temporary folder when ``target``'s path is not UTF-8 (OpenCV's binding crashes on
    such a name), moved onto it at the end all the same."""
    token = secrets.token_hex(4)
    if not is_utf8(str(target)):
        return Path(tempfile.gettempdir()) / f".objecttracker.{token}.tmp{target.suffix}"
    return target.with_name(f".{target.name}.{token}.tmp{target.suffix}")


def _move(tmp: Path, target: Path) -> None:
    """``tmp`` onto ``target``: atomically where both are on one file system."""
    try:
        os.replace(tmp, target)
    except OSError as exc:
        if exc.errno != errno.EXDEV:
            raise
        shutil.move(tmp, target)


def _reason(error: OSError) -> str:
    return error.strerror or str(error)


def _check_target(target: Path, failure: str) -> None:
    """A one-line :class:`UserError` (``failure``: its start, naming the target) unless
    ``target``'s folder exists and the target is not a folder."""
    if "\0" in str(target):  # no OS takes it (and it would not print)
        shown = failure.replace("\0", "\\0")
        raise UserError(f"{shown}: a path cannot hold a NUL byte")
    parent = target.parent
    if not parent.exists():
        raise UserError(f"{failure}: folder {parent} does not exist")
    if not parent.is_dir():
        raise UserError(f"{failure}: {parent} is not a folder")
    if target.is_dir():
        raise UserError(f"{failure}: it is a folder")


def _as_bgr(frame: np.ndarray) -> np.ndarray:
    """``frame`` as HxWx3 ``uint8`` BGR (grey and BGRA converted); ValueError otherwise."""
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8:
        raise ValueError(f"expected a uint8 image, got {getattr(frame, 'dtype', type(frame))}")
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.ndim == 3 and frame.shape[2] == 3:
        return frame
    if frame.ndim == 3 and frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    raise ValueError(f"expected an HxW, HxWx3 or HxWx4 image, got shape {frame.shape}")


def letterbox(frame: np.ndarray, size: Size) -> np.ndarray:
    """``frame`` scaled to fit ``size`` (width, height) keeping its aspect ratio,
    centred on black; ``frame`` itself (not a copy) when it already has that size."""
    height, width = frame.shape[:2]
    if (width, height) == tuple(size):
        return frame
    inner = fit((width, height), size)
    canvas = np.zeros((size[1], size[0], 3), np.uint8)
    x, y = (size[0] - inner[0]) // 2, (size[1] - inner[1]) // 2
    canvas[y:y + inner[1], x:x + inner[0]] = cv2.resize(frame, inner,
                                                         interpolation=cv2.INTER_AREA)
    return canvas


def _discard(writer: cv2.VideoWriter, tmp: Path) -> None:
    """Release ``writer`` and delete ``tmp`` (an abandoned recording's clean-up)."""
    try:
        writer.release()
    finally:
        tmp.unlink(missing_ok=True)


class VideoRecorder:
    """Records frames into a video file with OpenCV's ``VideoWriter`` (FFmpeg).

    ::

        recorder = VideoRecorder()
        recorder.start("run.mp4", fps=25.0, size=(768, 576))
        recorder.write(frame)          # HxWx3 uint8 BGR, any size
        info = recorder.stop()         # RecordingInfo(path, frames, size, fps)

    or ``with VideoRecorder().start(...) as recorder:`` (stopped at the end of the block,
    aborted if it ends by an exception).  Not thread-safe: one thread at a time.
    """

    def __init__(self) -> None:
        self._writer: cv2.VideoWriter | None = None
        self._target: Path | None = None
        self._tmp: Path | None = None
        self._size: Size = (0, 0)
        self._fps = 0.0
        self._frames = 0
        self._finalizer: weakref.finalize | None = None

    # -- state -----------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        """Whether :meth:`start` was called and neither :meth:`stop` nor :meth:`abort`."""
        return self._writer is not None

    @property
    def frames(self) -> int:
        """Frames written to the current (or the last) recording so far."""
        return self._frames

    @property
    def path(self) -> Path | None:
        """The target of the current recording (``None`` when not recording)."""
        return self._target

    @property
    def size(self) -> Size:
        """The current recording's frame size (width, height; even numbers)."""
        return self._size

    # -- recording -------------------------------------------------------------------
    def start(self, path: str | os.PathLike[str], fps: float, size: Size) -> VideoRecorder:
        """Begin a recording of ``size`` (width, height) frames at ``fps`` into ``path``.

        Raises :class:`UserError` (one line) when ``path`` has no known video extension
        (:data:`CODECS`) or cannot be written, :class:`ValueError` for a bad ``fps`` or
        ``size`` and :class:`RuntimeError` when already recording.  Returns ``self``.
        """
        if self.recording:
            raise RuntimeError(f"already recording to {self._target}")
        try:
            rate = float(fps)
        except (TypeError, ValueError):
            rate = math.nan
        if not 0 < rate < 1000:
            raise ValueError(f"fps must be a number in (0, 1000), got {fps!r}")
        width, height = (int(v) for v in size)
        width, height = width - width % 2, height - height % 2
        if width < 2 or height < 2:
            raise ValueError(f"size must be at least 2x2 pixels, got {size!r}")
        target = Path(path).expanduser()
        fourcc = CODECS.get(target.suffix.lower())
        if fourcc is None:
            raise UserError(f"cannot record to {target}: unknown video type "
                            f"{target.suffix or '(no extension)'!r}; use one of "
                            f"{', '.join(CODECS)}")
        _check_target(target, f"cannot record to {target}")
        tmp = temporary_name(target)
        try:  # create it first: the way to learn whether (and why not) it can be written
            with open(tmp, "xb"):
                pass
        except OSError as exc:
            raise UserError(f"cannot record to {target}: {_reason(exc)}") from None
        writer = cv2.VideoWriter(str(tmp), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*fourcc),
                                 rate, (width, height))
        if not writer.isOpened():
            _discard(writer, tmp)
            raise UserError(f"cannot record to {target}: OpenCV could not open a "
                            f"{fourcc} writer for it")
        self._writer, self._target, self._tmp = writer, target, tmp
        self._size, self._fps, self._frames = (width, height), rate, 0
        self._finalizer = weakref.finalize(self, _discard, writer, tmp)
        return self

    def write(self, frame: np.ndarray) -> None:
        """Append one frame (HxWx3 ``uint8`` BGR; grey and BGRA are converted; another
        size is scaled to fit).  The frame is not modified.  Blocks while OpenCV encodes
        it (2-3 ms for 768x576 in mp4v, 4-6 ms in MJPG: ``bench.timeline``).

        Raises :class:`ValueError` for something that is not such an image, and
        :class:`UserError` when OpenCV reports a failed write (the recording is then
        aborted)."""
        writer = self._writer
        if writer is None:
            raise RuntimeError("not recording: call start() first")
        picture = letterbox(_as_bgr(frame), self._size)
        if writer.write(np.ascontiguousarray(picture)) is False:  # OpenCV 5 says so
            target, number = self._target, self._frames + 1
            self.abort()
            raise UserError(f"cannot record to {target}: OpenCV failed to write frame "
                            f"{number}; the recording is dropped")
        self._frames += 1

    def stop(self) -> RecordingInfo:
        """Finish the file and move it onto the target; returns what was recorded.

        A recording of no frames writes nothing (an old file at the target stays).
        Raises :class:`UserError` when the finished file cannot be moved into place (the
        temporary file is deleted then) and :class:`RuntimeError` when not recording."""
        writer, target, tmp = self._writer, self._target, self._tmp
        if writer is None or target is None or tmp is None:
            raise RuntimeError("not recording: call start() first")
        info = RecordingInfo(target, self._frames, self._size, self._fps)
        self._forget()
        if not info.frames:  # nothing to keep (most players cannot open an empty video)
            _discard(writer, tmp)
            return info
        try:
            writer.release()
            if tmp.stat().st_size == 0:
                raise UserError(f"cannot record to {target}: the video came out empty "
                                "(is the disk full?)")
            os.chmod(tmp, FILE_MODE)
            _move(tmp, target)
        except OSError as exc:
            raise UserError(f"cannot record to {target}: {_reason(exc)}") from None
        finally:
            tmp.unlink(missing_ok=True)
        return info

    def abort(self) -> None:
        """Drop the current recording: nothing at the target, no temporary file left.
        Does nothing when not recording."""
        writer, tmp = self._writer, self._tmp
        self._forget()
        if writer is not None and tmp is not None:
            _discard(writer, tmp)

    def _forget(self) -> None:
        if self._finalizer is not None:
            self._finalizer.detach()
        self._writer = self._target = self._tmp = self._finalizer = None

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if not self.recording:
            return
        if kind is None:
            self.stop()
        else:
            self.abort()


def save_snapshot(path: str | os.PathLike[str], frame: np.ndarray) -> Path:
    """Write ``frame`` (HxWx3 ``uint8`` BGR; grey, BGRA too) as an image at ``path``,
    its type from the extension (:data:`IMAGE_TYPES`), atomically; returns the path.

    Raises :class:`UserError` (one line) when the type is unknown or the path cannot be
    written; no temporary file is left either way."""
    target = Path(path).expanduser()
    suffix = target.suffix.lower()
    if suffix not in IMAGE_TYPES:
        raise UserError(f"cannot save snapshot {target}: unknown image type "
                        f"{target.suffix or '(no extension)'!r}; use one of "
                        f"{', '.join(IMAGE_TYPES)}")
    _check_target(target, f"cannot save snapshot {target}")
    picture = _as_bgr(frame)
    try:
        ok, encoded = cv2.imencode(suffix, picture)
    except cv2.error as exc:
        raise UserError(f"cannot save snapshot {target}: OpenCV cannot encode "
                        f"{suffix}: {str(exc).strip().splitlines()[-1]}") from None
    if not ok:
        raise UserError(f"cannot save snapshot {target}: OpenCV cannot encode {suffix}")
    try:
        write_atomic(target, encoded.tobytes())
    except OSError as exc:
        raise UserError(f"cannot save snapshot {target}: {_reason(exc)}") from None
    return target


def annotate(result: Any) -> np.ndarray:
    """The Output view's picture of ``result`` at the frame's own size: tracks with
    their IDs and the caption (a copy: the frame itself is never drawn on)."""
    from objecttracker.gui.render import draw_caption, draw_tracks

    picture = draw_tracks(np.ascontiguousarray(result.image).copy(), result.objects, 1.0)
    return draw_caption(picture, f"frame {result.index}  {result.source}  "
                                 f"{len(result.objects)} objects")


class OutputRecording:
    """A sink of the pipeline (worker thread) that writes every output frame, annotated,
    to a video while the GUI thread has it recording.

    :meth:`start` and :meth:`stop` come from the GUI thread, the frames from the
    worker thread; one lock keeps them apart.  A dropped frame repeats the last picture,
    so the video has one frame per output frame and keeps the source's timing.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._recorder: VideoRecorder | None = None
        self._last: np.ndarray | None = None
        self.error: str | None = None  # why the last recording was abandoned (a full disk)

    @property
    def recording(self) -> bool:
        with self._lock:
            return self._recorder is not None

    def start(self, path: str | os.PathLike[str], fps: float, size: Size) -> None:
        with self._lock:
            if self._recorder is not None:
                raise UserError("already recording")
            self._recorder = VideoRecorder().start(path, fps, size)
            self._last, self.error = None, None

    def stop(self) -> RecordingInfo | None:
        """End the recording and publish the video; ``None`` when none was running."""
        with self._lock:
            recorder, self._recorder = self._recorder, None
        return recorder.stop() if recorder is not None else None

    def __call__(self, result: Any) -> None:
        with self._lock:
            recorder = self._recorder
            if recorder is None:
                return
            try:
                if result.image is not None:
                    self._last = annotate(result)
                if self._last is not None:
                    recorder.write(self._last)
            except UserError as exc:  # the run goes on; the window shows why
                self.error, self._recorder = str(exc), None
                recorder.abort()
