"""Look-ahead bridging: the frames between two detections corrected by the second one.

With a detector every N-th frame, the frames between two detection frames are carried
by the visual trackers (or the motion model) from the first detection alone, and their
boxes drift. The tracker thread already runs behind the camera (the delayed-real-time
buffer), so it can afford to wait for the next detection frame before it lets the
bridged frames go: :class:`LookaheadBridge` holds each bridged result until the next
detection frame has been folded into the tracks, then, for every track that a
detection placed at both ends, replaces its bridged boxes by the linear interpolation
between the two detected boxes, and adds it to the frames where it was not shown yet
(a track confirmed by its second detection, or recovered after a short occlusion).
Tracks not detected again keep their bridged boxes.

It costs no computation, only delay: a frame leaves the tracker once the next
detection frame has, or once ``max_held`` frames wait behind it (the scheduler's
longest gap, capped at ``Source.BufferSize``: :func:`objecttracker.pipeline.runner.lookahead_horizon`;
it also bounds the delay while detection is switched off in the GUI), uncorrected.
In a live run ``max_wait`` (``Live.MaxLatency``) bounds the delay in time as well: a
result leaves, uncorrected, as soon as holding it for one more frame period would take
it past that age. It belongs to the tracker thread and is not shared.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Protocol

from objecttracker.core.types import Box, TrackedObject


class BridgedResult(Protocol):
    """What the bridge needs of a frame's result (:class:`objecttracker.logger.writers.FrameResult`)."""

    index: int
    source: str
    objects: list[TrackedObject]
    captured_at: float  # time.monotonic() when the camera delivered the frame
    lookahead: dict[str, Any] | None  # set as it leaves: why, and its age then


#: Why a held result left (its frame file's ``lookahead.left``): with a detection frame
#: (its own or its correction) once the ``recovery`` frames after that came; ``Live.MaxLatency``: one more frame period would
#: make it late; ``max_held`` results wait behind it; the stream ended (or the frame
#: size changed).  ``lookahead.corrected`` says whether a later detection reached it.
DETECTION, DUE, FULL, FLUSHED = "detection", "due", "full", "flushed"


def due_age_ms(max_wait: float | None, frame_period: float) -> float | None:
    """The age (ms since capture) from which a held result is released as ``due``:
    ``max_wait`` less one frame period (``None``: no time limit).  Rounded like the
    recorded ages, so the record replays exactly (:func:`released_due`)."""
    return None if max_wait is None else round((max_wait - frame_period) * 1000.0, 3)


def age_ms(result: BridgedResult, now: float | None) -> float | None:
    """``result``'s age at ``now`` in ms, rounded as recorded (``None`` without a time)."""
    return None if now is None else round((now - result.captured_at) * 1000.0, 3)


def released_due(age: float | None, max_latency_ms: float | None,
                 frame_period: float) -> bool:
    """Whether a result released at ``age`` ms leaves as ``due`` under a live run's
    ``Live.MaxLatency`` (``None``: a batch run) and frame period (s): the rule the
    bridge applied, for the replay of a run's record."""
    due = due_age_ms(None if max_latency_ms is None else max_latency_ms / 1000.0,
                     frame_period)
    return age is not None and due is not None and age >= due


@dataclass(frozen=True)
class _Anchor:
    frame: int  # the frame a detection last placed the track on
    obj: TrackedObject


def interpolate(first: Box, second: Box, fraction: float) -> Box:
    """The box ``fraction`` (0..1) of the way from ``first`` to ``second``."""
    return tuple(a + (b - a) * fraction for a, b in zip(first, second))  # type: ignore[return-value]


class LookaheadBridge:
    """Holds bridged results until the next detection frame corrects them.

    Feed every result in frame order to :meth:`push` (with the tracks the detector
    placed on it, for a detection frame) and emit what it returns; call :meth:`flush`
    at the end of the stream for what is still held (left as bridged).
    """

    def __init__(self, max_age: int, max_held: int, max_wait: float | None = None,
                 frame_period: float = 0.0, recovery: int = 0) -> None:
        self.max_age = max_age  # a detection frame forgets anchors older than this
        self.max_held = max_held
        # Results of the last `recovery` frames stay held after a detection frame too:
        # a track the detector missed there and finds again is filled in over the gap.
        self.recovery = recovery
        self.max_wait = max_wait  # seconds a result may wait since its capture (live)
        self.frame_period = frame_period  # seconds until the next frame can release it
        self._due_ms = due_age_ms(max_wait, frame_period)
        self._last_detection = 0  # the latest detection frame pushed
        self._held: list[BridgedResult] = []
        self._anchors: dict[int, _Anchor] = {}

    def push(self, result: BridgedResult, detected: list[TrackedObject] | None = None,
             now: float | None = None) -> list[BridgedResult]:
        """Add one frame's result; return the results that may leave now, in order.

        ``detected`` (for a detection frame) are the tracks its detections placed,
        tentative ones included (:attr:`objecttracker.tracker.multi.MultiObjectTracker.detected`);
        ``None`` means a frame without detections, which is held. ``now`` (monotonic
        seconds) is needed with ``max_wait``.  Each result that was held leaves with
        its :attr:`~objecttracker.core.types.FrameResult.lookahead` record.
        """
        if detected is None:
            if not self._anchors and not self._held:  # nothing to correct towards yet
                return [result]
            self._held.append(result)
            overflow = max(len(self._held) - self.max_held, self._overdue(now))
            return self._release(max(overflow, 0), now, FULL)
        shown = {o.id for o in result.objects}
        for later in detected:
            anchor = self._anchors.get(later.id)
            if anchor is not None and later.id in shown:
                self._fill(anchor, result.index, later)
        self._held.append(result)
        self._last_detection = result.index
        for obj in detected:
            self._anchors[obj.id] = _Anchor(result.index, obj)
        self._anchors = {k: a for k, a in self._anchors.items()
                         if result.index - a.frame <= self.max_age}
        keep = sum(1 for held in self._held if held.index > result.index - self.recovery)
        keep = min(keep, self.max_held, len(self._held) - self._overdue(now))
        return self._release(len(self._held) - max(keep, 0), now, DETECTION)

    def _release(self, count: int, now: float | None, reason: str) -> list[BridgedResult]:
        """The oldest ``count`` held results, each with why it leaves: ``due`` when it
        cannot wait one more frame period (``max_wait``), else ``reason``."""
        released, self._held = self._held[:count], self._held[count:]
        for held in released:
            age = age_ms(held, now)
            due = age is not None and self._due_ms is not None and age >= self._due_ms
            held.lookahead = self._record(held, DUE if due else reason, age)
        return released

    def _record(self, held: BridgedResult, left: str, age: float | None) -> dict[str, Any]:
        """``held``'s ``lookahead`` record: why it left, its age then (ms), and whether
        a later detection frame was folded in before (its boxes corrected by it)."""
        return {"left": left, "age_ms": age, "corrected": held.index < self._last_detection}

    def _overdue(self, now: float | None) -> int:
        """Held results (from the oldest) that cannot wait one more frame period."""
        if self._due_ms is None or now is None:
            return 0
        return sum(1 for held in self._held if age_ms(held, now) >= self._due_ms)

    def flush(self, forget: bool = False) -> list[BridgedResult]:
        """The results still held (end of stream): their bridged boxes stand.
        ``forget``: also forget every track's last detection (the frame size changed)."""
        for held in self._held:
            held.lookahead = self._record(held, FLUSHED, None)
        released, self._held = self._held, []
        if forget:
            self._anchors = {}
        return released

    def _fill(self, anchor: _Anchor, frame: int, later: TrackedObject) -> None:
        """Interpolate one track over the held frames between its two detections, and
        show it at the first one if it was not shown there (a new track confirmed now)."""
        span = frame - anchor.frame
        for held in self._held:
            if held.source == "dropped" or not anchor.frame <= held.index < frame:
                continue
            if held.index == anchor.frame:
                if all(o.id != later.id for o in held.objects):
                    held.objects = sorted(held.objects + [anchor.obj], key=lambda o: o.id)
                continue
            box = interpolate(anchor.obj.box, later.box, (held.index - anchor.frame) / span)
            objects = [o for o in held.objects if o.id != later.id]
            bridged = next((o for o in held.objects if o.id == later.id), None)
            template = bridged if bridged is not None else anchor.obj
            objects.append(replace(template, box=box))
            held.objects = sorted(objects, key=lambda o: o.id)
