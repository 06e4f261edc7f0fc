"""The adaptive detection scheduler (``Tracker.Scheduler: adaptive``): detect when it pays.

Decides, for each arriving frame, whether the network should detect on it:

1. the first frame, and any frame ``max_interval`` frames after the last detection;
2. never sooner than the budget allows: with a throughput target ``target_fps``, a
   detection costing ``d`` s and a tracked frame ``t`` s, detecting every ``k``-th
   frame costs ``(d + (k - 1) t) / k`` per frame, so ``k >= (d - t) / (1/target - t)``;
3. a track the tracker lost (reported by the tracker thread) → the next frame;
4. change near the borders, where new objects enter, since the last detection;
5. change anywhere in the scene since the last detection.

Change is the mean absolute difference of small grey thumbnails (computed by the
camera thread, outside the buffer's lock).  Given the same frames and the same
measured costs the decisions are the same; each one carries its reason, which the
per-frame YAML records (``schedule``).  The class holds no lock: the buffer calls it
under its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

THUMBNAIL_SIZE = (64, 48)  # width, height


def thumbnail(frame: np.ndarray) -> np.ndarray:
    """A small grey float image of ``frame`` for cheap change measurement."""
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    return cv2.resize(grey, THUMBNAIL_SIZE, interpolation=cv2.INTER_AREA).astype(np.float32)


@dataclass
class AdaptiveScheduler:
    """Per-frame detect-or-track decisions; see the module docstring for the rules."""

    max_interval: int = 8
    change_threshold: float = 6.0  # mean |Δ grey level| over the whole thumbnail
    border_threshold: float = 10.0  # the same, over the border band only
    border_fraction: float = 0.1  # width of the border band, as a fraction of each side
    target_fps: float | None = None
    cost_smoothing: float = 0.2  # weight of a new cost measurement in the running mean
    detect_seconds: float | None = field(default=None, init=False)
    track_seconds: float | None = field(default=None, init=False)
    _alarm: str | None = field(default=None, init=False)
    _key_thumb: np.ndarray | None = field(default=None, init=False)
    _border: np.ndarray | None = field(default=None, init=False)

    # -- feedback from the stages ------------------------------------------------------
    def observe_detection(self, seconds: float) -> None:
        self.detect_seconds = self._smooth(self.detect_seconds, seconds)

    def observe_tracking(self, seconds: float) -> None:
        self.track_seconds = self._smooth(self.track_seconds, seconds)

    def alarm(self, reason: str) -> None:
        """The tracker lost a track (or confidence fell): detect on the next frame."""
        self._alarm = reason

    def _smooth(self, mean: float | None, value: float) -> float:
        return value if mean is None else mean + self.cost_smoothing * (value - mean)

    # -- decisions -----------------------------------------------------------------------
    @property
    def min_interval(self) -> int:
        """The shortest detection interval the throughput budget allows (1 without one)."""
        if not self.target_fps or self.detect_seconds is None:
            return 1
        track = self.track_seconds or 0.0
        frame_budget = 1.0 / self.target_fps
        if frame_budget <= track:
            return self.max_interval  # tracking alone exceeds the budget
        needed = (self.detect_seconds - track) / (frame_budget - track)
        return max(1, min(self.max_interval, math.ceil(needed)))

    def decide(self, since_key: int | None, thumb: np.ndarray | None) -> tuple[bool, str]:
        """``(detect, reason)`` for a frame ``since_key`` frames after the last detection.

        The caller reports the frames it makes key frames with :meth:`key_frame`.
        """
        if since_key is None or self._key_thumb is None or thumb is None:
            return True, "first_frame"
        if since_key >= self.max_interval:
            return True, "max_interval"
        if since_key < self.min_interval:
            return False, "budget"
        if self._alarm is not None:
            return True, self._alarm
        diff = np.abs(thumb - self._key_thumb)
        if float(diff[self._border_mask(diff.shape)].mean()) >= self.border_threshold:
            return True, "border_change"
        if float(diff.mean()) >= self.change_threshold:
            return True, "scene_change"
        return False, "static"

    def key_frame(self, thumb: np.ndarray | None) -> None:
        """A detection happens on the frame of ``thumb``: changes are measured from it."""
        if thumb is not None:
            self._key_thumb = thumb
        self._alarm = None

    def _border_mask(self, shape: tuple[int, ...]) -> np.ndarray:
        if self._border is None or self._border.shape != shape:
            h, w = shape
            bh, bw = max(1, round(h * self.border_fraction)), max(1, round(w * self.border_fraction))
            mask = np.zeros(shape, bool)
            mask[:bh, :] = mask[-bh:, :] = mask[:, :bw] = mask[:, -bw:] = True
            self._border = mask
        return self._border
