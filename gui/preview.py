"""Random access to a file source's frames: the picture under the timeline's slider.

While the slider is dragged the GUI shows the frame under it without running the
pipeline there.  :class:`FramePreview` answers ``frame_at(index)`` (the 1-based source
position the pipeline numbers frames by) for the sources that can be read again:

* a video file: one private ``cv2.VideoCapture``; a nearby later frame is reached by
  decoding forward, any other by a ``CAP_PROP_POS_FRAMES`` seek whose landing position
  is checked (a seek that lands elsewhere is redone by decoding from the start, so the
  frame is always the one sequential decoding gives);
* an image folder, a MOT sequence's image folder, an image pattern or a single image:
  the very file list :func:`~objecttracker.camera.sources.open_source` reads, one file
  decoded per request;
* anything else that is not live (a MOT sequence stored as a video): decoded forward
  from the source's start, reopened for a frame behind the position.

A camera or a stream cannot be re-read: :attr:`FramePreview.available` is ``False`` and
``frame_at`` returns ``None``, as it does for an index outside the source.  Building a
preview opens and decodes nothing; the source is opened on the first ``frame_at``.  The
last few frames asked for are kept (:data:`CACHE_FRAMES`): a slider hovering over one
place decodes nothing more.  Frames handed out are read-only arrays shared with the
cache.  One lock makes a preview safe to call from several threads, one call at a time.
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict
from pathlib import Path

import cv2
import numpy as np

from objecttracker.camera.sources import FrameSource, ImageListSource, open_source
from objecttracker.core.errors import UserError
from objecttracker.core.paths import fd_path, is_utf8

__all__ = ["CACHE_FRAMES", "FORWARD_FRAMES", "FramePreview"]

#: Frames a preview keeps (the most recently asked for).
CACHE_FRAMES = 8
#: A video frame at most this far past the capture's position is reached by decoding
#: forward rather than by a seek (which decodes from a key frame before it anyway:
#: about 75 ms on the PETS09-S2L1 video, some 70 forward decodes).
FORWARD_FRAMES = 48


def _is_live_form(spec: str | int | Path) -> bool:
    """Whether ``open_source`` would take ``spec`` as a camera index or a stream URL
    (decided from its form, so nothing is opened to find out)."""
    if isinstance(spec, bool):
        return False
    if isinstance(spec, int):
        return True
    text = str(spec).strip()
    return (text.isascii() and text.isdecimal()) or (
        "://" in text and not text.lower().startswith("file://"))


def _video_path(spec: str | Path) -> str:
    """The path of a video ``spec`` as ``open_source`` reads it (``file://``, ``~``)."""
    text = str(spec).strip()
    if text.lower().startswith("file://"):
        text = text[len("file://"):]
    return str(Path(text).expanduser())


def _read_only(frame: np.ndarray) -> np.ndarray:
    frame.flags.writeable = False
    return frame


class _Sequential:
    """Frames of any file source by decoding forward, reopening to go back."""

    def __init__(self, spec: str | Path, opened: FrameSource) -> None:
        self._spec = spec
        self._source: FrameSource | None = opened
        self._next = 1  # the position the source's next read() returns

    def frame(self, index: int) -> np.ndarray | None:
        if self._source is None or index < self._next:
            self.close()
            self._source, self._next = open_source(self._spec), 1
        while self._next < index:
            if self._source.read() is None:
                return None
            self._next += 1
        frame = self._source.read()
        if frame is not None:
            self._next += 1
        return frame

    def close(self) -> None:
        if self._source is not None:
            self._source.close()
            self._source = None


class _Images:
    """Frames of an image list, one file decoded per request (as the source decodes)."""

    def __init__(self, files: list[Path]) -> None:
        self.files = files

    def frame(self, index: int) -> np.ndarray | None:
        if not 1 <= index <= len(self.files):
            return None
        try:
            with open_source(self.files[index - 1]) as one:  # the source's own decoding
                return one.read()
        except UserError:  # a broken file: no preview of it (the run reports it)
            return None

    def close(self) -> None:
        pass


class _Video:
    """Frames of a video file through one capture, sought exactly."""

    def __init__(self, path: str, count: int | None) -> None:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)  # open_source checked it already
        try:  # a name OpenCV cannot take goes as /proc/self/fd/N, as camera.sources does
            self._capture = cv2.VideoCapture(path if is_utf8(path) else fd_path(fd))
        finally:
            os.close(fd)
        self.count = count
        self._next = 1

    def _position(self) -> int:
        """The 1-based position of the frame the capture's next read returns."""
        return int(round(self._capture.get(cv2.CAP_PROP_POS_FRAMES))) + 1

    def _seek(self, index: int) -> None:
        """Put the capture before frame ``index``: a seek, checked, else from the start."""
        self._capture.set(cv2.CAP_PROP_POS_FRAMES, index - 1)
        self._next = self._position()
        if self._next != index:  # the backend landed elsewhere: from the start, exactly
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            self._next = 1

    def frame(self, index: int) -> np.ndarray | None:
        if index < 1 or (self.count is not None and index > self.count):
            return None
        if not self._next <= index <= self._next + FORWARD_FRAMES:
            self._seek(index)
        while self._next < index:
            if not self._capture.grab():
                return None
            self._next += 1
        ok, frame = self._capture.read()
        if not ok or frame is None or frame.size == 0:
            return None
        self._next += 1
        return frame if frame.ndim == 3 and frame.shape[2] == 3 else None

    def close(self) -> None:
        self._capture.release()


class FramePreview:
    """The frames of the file source ``path`` by position (see the module docstring).

    ::

        preview = FramePreview("video.avi")
        image = preview.frame_at(120)   # BGR, read-only; None outside the source
        preview.close()
    """

    def __init__(self, path: str | int | Path, *, cache_frames: int = CACHE_FRAMES) -> None:
        self.path = path
        self._available = not _is_live_form(path)
        self._reader: _Sequential | _Images | _Video | None = None
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._cache_frames = max(1, int(cache_frames))
        self._lock = threading.Lock()

    @property
    def available(self) -> bool:
        """Whether frames can be shown: ``False`` for a camera or a stream, and once the
        source turned out not to open (a missing file)."""
        return self._available

    def _open(self) -> _Sequential | _Images | _Video | None:
        """The reader for the source, opened on first use (``None``: not available)."""
        if self._reader is None and self._available:
            try:
                opened = open_source(self.path)  # type: ignore[arg-type]
            except UserError:
                self._available = False
                return None
            if opened.info.is_live:
                opened.close()
                self._available = False
                return None
            self._reader = self._reader_for(opened)
        return self._reader

    def _reader_for(self, opened: FrameSource) -> _Sequential | _Images | _Video:
        """The fastest exact reader for the opened source (closed if it is not used)."""
        if isinstance(opened, ImageListSource):
            files = list(opened.files)
            opened.close()
            return _Images(files)
        if opened.info.kind == "video":
            count = opened.info.frame_count
            opened.close()
            return _Video(_video_path(self.path), count)  # type: ignore[arg-type]
        return _Sequential(self.path, opened)  # type: ignore[arg-type]

    def frame_at(self, index: int) -> np.ndarray | None:
        """The frame at source position ``index`` (1-based), as sequential decoding
        gives it (BGR ``uint8``, read-only); ``None`` when unavailable or out of range."""
        with self._lock:
            cached = self._cache.get(index)
            if cached is not None:
                self._cache.move_to_end(index)
                return cached
            reader = self._open() if index >= 1 else None
            try:
                frame = reader.frame(index) if reader is not None else None
            except UserError:  # a file that broke since (the run reports such things)
                frame = None
            if frame is None:
                return None
            self._cache[index] = _read_only(frame)
            while len(self._cache) > self._cache_frames:
                self._cache.popitem(last=False)
            return frame

    def close(self) -> None:
        """Release the capture and the cache; a later ``frame_at`` opens it again."""
        with self._lock:
            if self._reader is not None:
                self._reader.close()
                self._reader = None
            self._cache.clear()

    def __enter__(self) -> FramePreview:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
