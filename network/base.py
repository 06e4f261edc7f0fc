"""The detector interface every architecture implements."""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Detection:
    """One detected object.

    ``box`` is ``(x, y, w, h)`` in pixels of the original frame (top-left corner,
    width, height), so writers and trackers never need to know the network's input size.
    """

    box: tuple[float, float, float, float]
    score: float
    class_id: int
    label: str


class Detector(abc.ABC):
    """Turns a BGR frame (original resolution, ``uint8``, HxWx3) into detections."""

    @abc.abstractmethod
    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        """Detect objects in ``frame``; boxes are in the frame's own pixels.

        ``frame_index`` (1-based, in source order) is passed by the pipeline; network
        detectors ignore it, a detections-file detector looks its rows up by it.
        """

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the backend's resources (sessions, threads)."""
