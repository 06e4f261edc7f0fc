"""The detector interface every architecture implements."""

from __future__ import annotations

import abc
import math

import numpy as np

from objecttracker.core.types import Detection


class Detector(abc.ABC):
    """Turns a BGR frame (original resolution, ``uint8``, HxWx3) into detections."""

    @abc.abstractmethod
    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        """Detect objects in ``frame``; boxes are in the frame's own pixels.

        ``frame_index`` (1-based, in source order) is passed by the pipeline; network
        detectors ignore it, a detections-file detector looks its rows up by it.
        """

    @property
    def input_sizes(self) -> tuple[int, ...]:
        """The input sides :meth:`detect_at` can run at, smallest first (``()``: one,
        the detector's own; ``Network.InputSize: auto`` builds a
        :class:`~objecttracker.network.ladder.SizeLadder`)."""
        return ()

    @property
    def own_side(self) -> int | None:
        """With several :attr:`input_sizes`: the model's own (used without a budget)."""
        return None

    def detect_at(self, frame: np.ndarray, frame_index: int | None,
                  size: int | None) -> list[Detection]:
        """:meth:`detect` at input side ``size`` (one of :attr:`input_sizes`; ``None``
        or a detector with one size: its own)."""
        return self.detect(frame, frame_index)

    def warm_up(self, frame: np.ndarray) -> None:
        """Run once at each input side on ``frame`` (numbered 0: no source frame) and
        forget the result: a runtime's first inferences are slow (memory arenas,
        kernels chosen), and a live run's first frames must not pay for them."""
        for side in self.input_sizes or (None,):
            self.detect_at(frame, 0, side)

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the backend's resources (sessions, threads)."""


def finite_detection(det: Detection) -> bool:
    """Whether every number of ``det`` (box and score) is finite: what
    :func:`sanitize_detections` keeps, and what the library's ``Tracker.update`` takes."""
    return all(math.isfinite(v) for v in (*det.box, det.score))


def sanitize_detections(detections: list[Detection], width: int, height: int) -> list[Detection]:
    """Drop detections with non-finite values, clip boxes to the frame, drop empty ones,
    clamp scores to ``[0, 1]``.

    The pipeline applies this to every detector's output, so a buggy or foreign
    model (NaN scores, boxes outside the image or of no area, a score of 1e30) cannot
    poison the tracks or the MOT output.
    """
    clean = []
    for det in detections:
        if not finite_detection(det):
            continue
        x, y, w, h = det.box
        x0, y0 = min(max(x, 0.0), width), min(max(y, 0.0), height)
        x1, y1 = min(max(x + w, 0.0), width), min(max(y + h, 0.0), height)
        if x1 - x0 < 1.0 or y1 - y0 < 1.0:
            continue
        box = (x0, y0, x1 - x0, y1 - y0)
        score = min(max(det.score, 0.0), 1.0)
        if box != det.box or score != det.score:
            det = Detection(box, score, det.class_id, det.label)
        clean.append(det)
    return clean
