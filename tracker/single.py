"""Single-object visual trackers (OpenCV and dlib) behind one small interface.

The multi-object tracker creates one :class:`VisualTracker` per object, seeds it
with a detection box and then calls :meth:`VisualTracker.update` on every frame
(possibly from a thread pool) to bridge frames where the detector is not run or
misses the object.  Every implementation reports a :class:`TrackerUpdate` with
the same conventions whatever the library:

* boxes are ``(x, y, w, h)`` floats in pixels, top-left origin;
* ``confidence`` is normalised to ``0..1`` so that trackers can be compared and
  thresholded uniformly;
* ``ok`` is False when the library says it lost the target *or* when the box it
  returns is unusable (NaN, ``w`` or ``h`` <= 1 px, or no longer overlapping the
  frame), so callers only need to look at ``ok``.

Instances share no state, so updating different instances concurrently is safe.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable

import cv2
import numpy as np

from objecttracker.core.errors import UserError, shown
from objecttracker.core.extras import require
from objecttracker.core.types import Box

#: Tracker types per library, in the order shown to the user.
TRACKER_TYPES: dict[str, tuple[str, ...]] = {
    "opencv": ("KCF", "CSRT", "MOSSE", "MEDIANFLOW", "MIL", "TLD", "BOOSTING"),
    "dlib": ("CORRELATION",),
}

# Where each OpenCV tracker lives in OpenCV 5.x: (module path, factory name, legacy API).
# The main-namespace trackers take integer rects and their init() returns None;
# the cv2.legacy ones take float rects and init() returns a bool.
_OPENCV_FACTORIES: dict[str, tuple[str, str, bool]] = {
    "KCF": ("cv2", "TrackerKCF_create", False),
    "CSRT": ("cv2", "TrackerCSRT_create", False),
    "MIL": ("cv2", "TrackerMIL_create", False),
    "MOSSE": ("cv2.legacy", "TrackerMOSSE_create", True),
    "MEDIANFLOW": ("cv2.legacy", "TrackerMedianFlow_create", True),
    "TLD": ("cv2.legacy", "TrackerTLD_create", True),
    "BOOSTING": ("cv2.legacy", "TrackerBoosting_create", True),
}

#: Trackers seeded on the central part of the box (width, height fractions), the
#: reported box being scaled back.  MedianFlow follows the median motion of a point
#: grid over its box; on a pedestrian most of the box is static background, so the
#: median says "no motion" and the box stays behind (measured on TUD-Campus: minimum
#: IoU over 10 frames >= 0.5 on 7 of 15 pedestrians with the full box, 9 of 15 with 0.6).
SEED_FRACTIONS: dict[str, tuple[float, float]] = {"MEDIANFLOW": (0.6, 0.6)}

#: Smallest usable box side, in pixels; anything at or below it is a failure.
MIN_SIDE_PX = 1.0

DEFAULT_PSR_THRESHOLD = 7.0


@dataclass(frozen=True)
class TrackerUpdate:
    """The result of one :meth:`VisualTracker.update` call.

    ``box`` is always finite.  On failure (``ok`` False) it is the library's own
    estimate when that is usable (dlib keeps estimating at low PSR; confidence
    then < 0.5), otherwise the last good box with confidence 0.0 (OpenCV reports
    no box when it loses the target).
    """

    box: Box  # x, y, w, h in pixels
    confidence: float  # normalised 0..1
    ok: bool


# --------------------------------------------------------------------------- names


def validate_tracker(lib: str, kind: str) -> tuple[str, str]:
    """Check a library/type pair and return it normalised, e.g. ``("opencv", "KCF")``.

    Case-insensitive.  Used by config validation so that a typo is reported
    before any video is opened.  Raises :class:`UserError` (one line listing the
    valid choices) for an unknown library, an unknown type, or a type that
    belongs to the other library.
    """
    lib_n = str(lib).strip().lower()
    kind_n = str(kind).strip().upper()
    if lib_n not in TRACKER_TYPES:
        raise UserError(
            f"unknown tracker library {shown(str(lib))}; valid: {', '.join(TRACKER_TYPES)}"
        )
    valid = TRACKER_TYPES[lib_n]
    if kind_n not in valid:
        owner = next((name for name, types in TRACKER_TYPES.items() if kind_n in types), None)
        hint = f" (that is a {owner} tracker)" if owner else ""
        raise UserError(
            f"unknown tracker type {shown(kind_n)} for {lib_n}{hint}; valid: {', '.join(valid)}"
        )
    return lib_n, kind_n


def create_visual_tracker(
    lib: str, kind: str, *, psr_threshold: float = DEFAULT_PSR_THRESHOLD
) -> VisualTracker:
    """Create an uninitialised single-object tracker of type ``kind`` from ``lib``.

    ``psr_threshold`` only applies to dlib's correlation tracker.  Raises
    :class:`UserError` for unknown names or a bad threshold, or when the
    installed OpenCV lacks the tracker (e.g. no contrib build).
    """
    lib_n, kind_n = validate_tracker(lib, kind)
    if lib_n == "dlib":
        return DlibCorrelationTracker(psr_threshold=psr_threshold)
    return OpenCVTracker(kind_n)


# --------------------------------------------------------------------------- geometry


def clip_box(box: Box, frame_shape: tuple[int, ...]) -> Box:
    """Clip ``(x, y, w, h)`` to a frame of ``frame_shape`` (``(H, W[, C])``).

    Raises ValueError when the box is not finite or has no area inside the frame,
    because no tracker can be seeded from it.
    """
    height, width = frame_shape[:2]
    x, y, w, h = (float(v) for v in box)
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        raise ValueError(f"box is not finite: {box}")
    x0, y0 = max(x, 0.0), max(y, 0.0)
    x1, y1 = min(x + w, float(width)), min(y + h, float(height))
    if x1 - x0 <= 0 or y1 - y0 <= 0:
        raise ValueError(f"box {box} has zero area inside the {width}x{height} frame")
    return (x0, y0, x1 - x0, y1 - y0)


def box_usable(box: Box, frame_shape: tuple[int, ...]) -> bool:
    """True when a tracker's output box is finite, not degenerate and still in the frame.

    "In the frame" means its overlap with the frame is more than ``MIN_SIDE_PX``
    in both directions, so a target that walks out of view counts as lost while
    one that is partly cut by the border is still tracked.
    """
    height, width = frame_shape[:2]
    x, y, w, h = box
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        return False
    if w <= MIN_SIDE_PX or h <= MIN_SIDE_PX:
        return False
    overlap_w = min(x + w, width) - max(x, 0.0)
    overlap_h = min(y + h, height) - max(y, 0.0)
    return overlap_w > MIN_SIDE_PX and overlap_h > MIN_SIDE_PX


def _check_frame(frame: np.ndarray) -> None:
    """Reject frames no tracker can use; these are programming errors, not user input."""
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8:
        raise ValueError("frame must be a uint8 numpy array")
    if frame.ndim not in (2, 3) or (frame.ndim == 3 and frame.shape[2] != 3):
        raise ValueError(f"frame must be HxW grey or HxWx3 BGR, got shape {frame.shape}")


# --------------------------------------------------------------------------- trackers


class VisualTracker(ABC):
    """One object, one tracker: seed with :meth:`init`, then :meth:`update` per frame.

    Attributes:
        lib: ``"opencv"`` or ``"dlib"``.
        kind: normalised tracker type, e.g. ``"KCF"`` or ``"CORRELATION"``.
    """

    lib: str
    kind: str

    def __init__(self) -> None:
        self._last_box: Box | None = None

    def init(self, frame: np.ndarray, box: Box) -> None:
        """Start tracking ``box`` (x, y, w, h) in ``frame`` (BGR or grey uint8).

        The box is clipped to the frame first; ValueError if nothing is left of
        it, or if the library refuses it.  Calling init again restarts tracking.
        """
        _check_frame(frame)
        clipped = clip_box(box, frame.shape)
        self._last_box = None  # a failed (re)init leaves the tracker unusable, not stale
        self._start(frame, clipped)
        self._last_box = clipped

    def update(self, frame: np.ndarray) -> TrackerUpdate:
        """Track into the next ``frame``; see :class:`TrackerUpdate` for the conventions."""
        if self._last_box is None:
            raise RuntimeError(f"{self.kind} tracker: update() called before init()")
        _check_frame(frame)
        found, box, confidence = self._step(frame)
        if box is None or not box_usable(box, frame.shape):
            # Nothing usable to report: fall back to the last good box so values stay finite.
            return TrackerUpdate(box=self._last_box, confidence=0.0, ok=False)
        if found:
            self._last_box = box
        # A low-confidence dlib estimate is still reported (ok False), as dlib keeps using it.
        return TrackerUpdate(box=box, confidence=confidence, ok=found)

    @abstractmethod
    def _start(self, frame: np.ndarray, box: Box) -> None:
        """Library-specific init on an already clipped box."""

    @abstractmethod
    def _step(self, frame: np.ndarray) -> tuple[bool, Box | None, float]:
        """Library-specific update: (library says found, box or None, confidence 0..1)."""


class OpenCVTracker(VisualTracker):
    """An OpenCV tracker (KCF, CSRT, MIL, or legacy MOSSE/MEDIANFLOW/TLD/BOOSTING).

    OpenCV gives only a found/lost flag, so confidence is 1.0 or 0.0.
    """

    lib = "opencv"

    def __init__(self, kind: str) -> None:
        super().__init__()
        _, self.kind = validate_tracker("opencv", kind)
        module_path, factory_name, _ = _OPENCV_FACTORIES[self.kind]
        # cv2.legacy only exists in contrib builds.
        module: Any = getattr(cv2, "legacy", None) if module_path == "cv2.legacy" else cv2
        factory = getattr(module, factory_name, None)
        if factory is None:
            raise UserError(
                f"this OpenCV build has no {module_path}.{factory_name} for tracker "
                f"{self.kind}; install opencv-contrib-python"
            )
        self._factory: Callable[[], Any] = factory
        self._tracker: Any = None
        self._seed = SEED_FRACTIONS.get(self.kind, (1.0, 1.0))

    def _start(self, frame: np.ndarray, box: Box) -> None:
        # A fresh object per init: OpenCV trackers are not reliably re-initialisable.
        tracker = self._factory()
        box = scale_box(box, *self._seed)
        # Integer rects for every OpenCV tracker: the new API accepts nothing else, and
        # legacy BOOSTING segfaults on fractional sizes (OpenCV 5.1).  Round outwards,
        # then stay inside the frame.
        height, width = frame.shape[:2]
        x0, y0 = int(math.floor(box[0])), int(math.floor(box[1]))
        x1 = min(int(math.ceil(box[0] + box[2])), width)
        y1 = min(int(math.ceil(box[1] + box[3])), height)
        rect = (x0, y0, x1 - x0, y1 - y0)
        try:
            started = tracker.init(frame, rect)
        except cv2.error as exc:  # e.g. KCF on a box too small for its features
            raise ValueError(f"{self.kind} could not start on box {box}: {exc}") from exc
        if started is False:  # legacy API reports failure; the new one returns None
            raise ValueError(f"{self.kind} could not start on box {box}")
        self._tracker = tracker

    def _step(self, frame: np.ndarray) -> tuple[bool, Box | None, float]:
        try:
            found, rect = self._tracker.update(frame)
        except cv2.error:
            return False, None, 0.0
        if not found:
            return False, None, 0.0
        x, y, w, h = (float(v) for v in rect)
        return True, scale_box((x, y, w, h), 1.0 / self._seed[0], 1.0 / self._seed[1]), 1.0


def scale_box(box: Box, fx: float, fy: float) -> Box:
    """``box`` scaled about its centre by ``fx`` in width and ``fy`` in height."""
    x, y, w, h = box
    return (x + w * (1.0 - fx) / 2.0, y + h * (1.0 - fy) / 2.0, w * fx, h * fy)


def psr_to_confidence(psr: float, threshold: float = DEFAULT_PSR_THRESHOLD) -> float:
    """Map dlib's peak-to-side-lobe ratio to 0..1: ``psr / (psr + threshold)``.

    Monotonic, 0.5 exactly at the threshold (the ok/lost boundary) and tending to
    1 for confident matches; negative or NaN PSR maps to 0.
    """
    if not math.isfinite(psr) or psr <= 0:
        return 0.0
    return psr / (psr + threshold)


class DlibCorrelationTracker(VisualTracker):
    """dlib's correlation tracker (DSST); its PSR gives a graded confidence.

    ``ok`` is ``psr >= psr_threshold``; dlib's own documentation suggests PSR
    around 7 and above means a confident lock.
    """

    lib = "dlib"
    kind = "CORRELATION"

    def __init__(self, psr_threshold: float = DEFAULT_PSR_THRESHOLD) -> None:
        super().__init__()
        try:
            threshold = float(psr_threshold)
        except (TypeError, ValueError):
            threshold = float("nan")
        if not math.isfinite(threshold) or threshold <= 0:
            raise UserError(f"psr_threshold must be a positive number, got {shown(psr_threshold)}")
        self._dlib: Any = require("dlib", "the dlib tracker (Tracker.Lib: dlib)")
        self.psr_threshold = threshold
        self._tracker: Any = None
        self.last_psr: float = float("nan")

    @staticmethod
    def _to_dlib_image(frame: np.ndarray) -> np.ndarray:
        # dlib wants contiguous uint8 grey or RGB; cvtColor returns a fresh contiguous array.
        if frame.ndim == 2:
            return np.ascontiguousarray(frame)
        return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)

    def _start(self, frame: np.ndarray, box: Box) -> None:
        x, y, w, h = box
        tracker = self._dlib.correlation_tracker()
        # drectangle keeps sub-pixel boxes; we always convert via right-left, so dlib's
        # inclusive-corner convention cancels out.
        try:
            tracker.start_track(self._to_dlib_image(frame), self._dlib.drectangle(x, y, x + w, y + h))
        except RuntimeError as exc:
            raise ValueError(f"dlib could not start on box {box}: {exc}") from exc
        self._tracker = tracker

    def _step(self, frame: np.ndarray) -> tuple[bool, Box | None, float]:
        psr = float(self._tracker.update(self._to_dlib_image(frame)))
        self.last_psr = psr
        pos = self._tracker.get_position()
        box = (float(pos.left()), float(pos.top()),
               float(pos.right() - pos.left()), float(pos.bottom() - pos.top()))
        ok = math.isfinite(psr) and psr >= self.psr_threshold
        return ok, box, psr_to_confidence(psr, self.psr_threshold)
