"""The records that travel through the buffer: a frame and what has been learnt about
it (:class:`FrameSlot`), and a run of frames dropped on arrival (:class:`DropRun`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from objecttracker.core.types import Detection

COST_SMOOTHING = 0.2  # weight of a new cost measurement in the running means


@dataclass
class FrameSlot:
    """A frame on its way through the pipeline, and what has been learnt about it."""

    index: int  # 1-based, in source order
    timestamp: float  # seconds in source time
    captured_at: float  # time.monotonic() when the camera delivered it
    image: np.ndarray | None  # None for a frame dropped on arrival
    drop_reason: str | None = None
    key: bool = False  # chosen for detection
    requested: bool = False  # a key frame because the user asked (Run now)
    detections: list[Detection] | None = None
    detection_error: str | None = None
    detection_done: bool = False
    detection_seconds: float = 0.0
    decisions: list[dict[str, Any]] = field(default_factory=list)  # observation + decision
    thumb: np.ndarray | None = None  # for policies that measure scene change
    undecided: bool = False  # waiting for a planning policy's plan (see the buffer)
    gap: int | None = None  # key frame: frames since the previous one (None: the first)
    input_side: int | None = None  # key frame, InputSize auto: the side it is detected at

    @property
    def schedule_reason(self) -> str:
        """Why the policy did or did not pick this frame (its last decision)."""
        return self.decisions[-1]["reason"] if self.decisions else ""


@dataclass
class DropRun:
    """Consecutive frames dropped on arrival (live, buffer full): a record, not a slot."""

    first: int
    last: int
    reason: str
    first_timestamp: float
    last_timestamp: float
    first_captured: float
    last_captured: float

    def take_first(self) -> FrameSlot:
        """The run's first frame as a dropped slot; the run then starts one later."""
        span = self.last - self.first
        fraction = 0.0 if span == 0 else 1.0 / span
        slot = FrameSlot(self.first, self.first_timestamp, self.first_captured, None,
                         self.reason)
        self.first_timestamp += (self.last_timestamp - self.first_timestamp) * fraction
        self.first_captured += (self.last_captured - self.first_captured) * fraction
        self.first += 1
        return slot


def running_mean(mean: float | None, value: float) -> float:
    """``mean`` moved :data:`COST_SMOOTHING` of the way to ``value`` (``value`` itself
    for the first measurement): the pipeline's measured costs."""
    return value if mean is None else mean + COST_SMOOTHING * (value - mean)
