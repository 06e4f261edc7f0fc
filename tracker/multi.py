"""Multi-object tracking by detection: visual trackers bridge frames, detections refresh them.

On a frame with detections, each detection is matched to an existing track by optimal
assignment on IoU (``scipy.optimize.linear_sum_assignment``); a match keeps the
track's ID and re-initialises its visual tracker on the detection box, an unmatched
detection starts a new track with the next ID.  On every other frame each track's
visual tracker carries its box forward; a track whose visual tracker fails is dropped,
and so is one that no detection has confirmed for ``max_age`` frames.

IDs start at 1 for each :class:`MultiObjectTracker` and are never reused: the counter
is per instance, never global.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from network.base import Detection
from tracker.geometry import iou_matrix
from tracker.single import VisualTracker, create_visual_tracker

Box = tuple[float, float, float, float]


@dataclass(frozen=True)
class TrackedObject:
    """One object in one output frame."""

    id: int
    box: Box  # x, y, w, h in original frame pixels
    score: float  # the score of the detection that last confirmed the track
    class_id: int
    label: str


@dataclass
class _Track:
    id: int
    box: Box
    score: float
    class_id: int
    label: str
    visual: VisualTracker | None
    frames_since_detection: int = 0

    def as_object(self) -> TrackedObject:
        return TrackedObject(self.id, self.box, self.score, self.class_id, self.label)


class MultiObjectTracker:
    """Keeps identities across frames; owned by the tracker thread alone."""

    def __init__(self, lib: str = "opencv", kind: str = "MEDIANFLOW", *,
                 iou_threshold: float = 0.3, max_age: int = 30,
                 psr_threshold: float = 7.0) -> None:
        self.lib, self.kind = lib, kind
        self.iou_threshold = iou_threshold
        self.max_age = max_age
        self.psr_threshold = psr_threshold
        self._tracks: list[_Track] = []
        self._ids = itertools.count(1)

    @property
    def tracks(self) -> list[TrackedObject]:
        return [t.as_object() for t in self._tracks]

    def _new_visual(self, frame: np.ndarray, box: Box) -> VisualTracker | None:
        visual = create_visual_tracker(self.lib, self.kind, psr_threshold=self.psr_threshold)
        try:
            visual.init(frame, box)
        except ValueError:  # box of no area inside the frame: nothing to follow visually
            return None
        return visual

    def update(self, frame: np.ndarray, detections: list[Detection]) -> list[TrackedObject]:
        """Fold a frame's detections into the tracks; return the frame's objects."""
        unmatched_tracks = set(range(len(self._tracks)))
        unmatched_dets = set(range(len(detections)))
        if self._tracks and detections:
            overlap = iou_matrix(np.array([t.box for t in self._tracks]),
                                 np.array([d.box for d in detections]))
            rows, cols = linear_sum_assignment(overlap, maximize=True)
            for r, c in zip(rows, cols):
                if overlap[r, c] >= self.iou_threshold:
                    self._refresh(self._tracks[r], frame, detections[c])
                    unmatched_tracks.discard(r)
                    unmatched_dets.discard(c)
        survivors = [t for i, t in enumerate(self._tracks)
                     if i not in unmatched_tracks or self._follow(t, frame)]
        for c in sorted(unmatched_dets):
            det = detections[c]
            survivors.append(_Track(next(self._ids), det.box, det.score, det.class_id,
                                    det.label, self._new_visual(frame, det.box)))
        self._tracks = survivors
        return self.tracks

    def track(self, frame: np.ndarray) -> list[TrackedObject]:
        """Carry every track through a frame without detections."""
        self._tracks = [t for t in self._tracks if self._follow(t, frame)]
        return self.tracks

    def _refresh(self, track: _Track, frame: np.ndarray, det: Detection) -> None:
        track.box, track.score = det.box, det.score
        track.class_id, track.label = det.class_id, det.label
        track.frames_since_detection = 0
        track.visual = self._new_visual(frame, det.box)

    def _follow(self, track: _Track, frame: np.ndarray) -> bool:
        """Advance one track by its visual tracker; ``False`` when it should be dropped."""
        track.frames_since_detection += 1
        if track.visual is None or track.frames_since_detection > self.max_age:
            return False
        result = track.visual.update(frame)
        if not result.ok:
            return False
        track.box = result.box
        return True
