"""The data that crosses the layers: boxes, detections, tracked objects, frame results
and the run summary.

Producers (detectors, the tracker, the pipeline) and consumers (writers, the GUI,
evaluation, benchmarks) import these from here, and only from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, TypedDict

__all__ = ["Box", "Detection", "TrackedObject", "FrameResult", "RunSummary"]

#: ``(x, y, w, h)`` in pixels of the original frame: top-left corner, width, height.
Box = tuple[float, float, float, float]


@dataclass(frozen=True)
class Detection:
    """One detected object.

    ``box`` is in pixels of the original frame, so writers and trackers never need to
    know the network's input size.  ``label`` is the class name (``"person"``).
    """

    box: Box
    score: float
    class_id: int
    label: str


@dataclass(frozen=True)
class TrackedObject:
    """One object in one output frame, under the ID it keeps for its whole track."""

    id: int
    box: Box
    score: float  # last detection score, decayed while bridged
    class_id: int
    label: str


@dataclass
class FrameResult:
    """The pipeline's verdict on one input frame: its objects, or that it was dropped.

    ``image`` is the frame itself, kept only when a display asked for it (never logged)."""

    index: int
    timestamp: float
    source: str  # "network" | "tracker" | "dropped"
    regime: str
    buffer_len: int
    latency_ms: float
    objects: list[TrackedObject] = field(default_factory=list)
    drop_reason: str | None = None
    error: str | None = None
    schedule: str = ""  # the scheduler's reason to detect on this frame, or not to
    decisions: list[dict[str, Any]] = field(default_factory=list)  # policy inputs + outputs
    # How the look-ahead let it go (tracker.lookahead): {left: detection | due | full |
    # flushed, age_ms: ms since capture then, corrected: a later detection reached it};
    # None: never held.
    lookahead: dict[str, Any] | None = None
    image: Any = field(default=None, repr=False)  # the frame, for display sinks; not logged
    captured_at: float = field(default=0.0, repr=False)  # monotonic capture time; not logged

    @property
    def input_side(self) -> int | None:
        """The input side the frame was detected at (``Network.InputSize: auto``), from
        its ``input_size`` decision; ``None`` otherwise."""
        return next((d["input_side"] for d in self.decisions if "input_side" in d), None)

    def as_dict(self) -> dict[str, Any]:
        record: dict[str, Any] = {
            "frame": self.index,
            "timestamp": round(self.timestamp, 4),
            "source": self.source,
            "regime": self.regime,
            "buffer_len": self.buffer_len,
            "latency_ms": round(self.latency_ms, 2),
            "objects": [
                {"id": o.id, "label": o.label, "score": round(float(o.score), 4),
                 "box": [round(float(v), 2) for v in o.box]}
                for o in self.objects
            ],
        }
        if self.schedule:
            record["schedule"] = {"detect": self.source == "network" or bool(
                self.error), "reason": self.schedule}
            if self.decisions:
                record["schedule"]["decisions"] = self.decisions
        if self.lookahead is not None:
            record["lookahead"] = {k: v for k, v in self.lookahead.items() if v is not None}
        if self.drop_reason:
            record["drop_reason"] = self.drop_reason
        if self.error:
            record["error"] = self.error
        return record


class RunSummary(TypedDict, total=False):
    """What a run reports at its end (``summary.yml``, ``Pipeline.run``'s return value).

    Rates are frames per busy second of a stage (``fps_network``: of one network
    thread, with ``network_workers`` of them); ``fps_pipeline`` is frames out per wall
    second.  ``end_reason``: ``end_of_stream``, ``interrupted``, ``max_frames``, a stall or
    source error, or ``incomplete`` (the marker a run leaves until it finishes).
    """

    frames_in: int
    frames_out: int
    frames_dropped: int
    detections_run: int
    network_workers: int
    detection_errors: int
    first_detection_error: str | None
    fps_network: float
    fps_tracker: float
    fps_pipeline: float
    wall_seconds: float
    end_reason: str
    live: bool
    source_fps: float | None
    source_identity: dict[str, Any] | None  # what the source's files were (batch resume)
    policy: str
    regime_enabled: bool
    regime_fps: list[float]  # the (slow, fast) thresholds the controller used
    source: str
    config: dict[str, Any]
    abandoned_stages: list[str]
    error: str
