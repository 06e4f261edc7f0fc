"""Scheduling policies: which frames the network detects on (``Tracker.Scheduler``).

A policy is a pure strategy object: it holds its settings and nothing else, and turns
one :class:`Observation` — the frame index, the frames since the last detection, the
measured stage costs, the buffer's state and the tracker's report — into one
:class:`Decision`.  No locks, no threads, no clock: the buffer
(:mod:`objecttracker.pipeline.buffer`) owns all of that, builds the observation under its lock, asks
the policy, and records both in the frame's result.  The frame files therefore hold
every input of every decision (``schedule.decisions``), so a run's schedule can be
replayed and checked decision by decision without frames, threads or timing
(:func:`replay`).

Decisions are asked for on *events*:

* ``arrival``: a frame with an image enters the buffer;
* ``network_free``: the network posted its detections and is free (the thesis'
  ``buffer`` policy claims the newest frame the tracker has not reached);
* ``tracker_alarm``: the tracker lost a track (``adaptive`` re-decides the next frame
  the tracker will take);
* ``run_now``: the GUI's *Run now* (``requested``); *Run continuous* off is the
  ``paused`` flag of every observation.

A policy is asked only for the events in its :attr:`SchedulingPolicy.events`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, fields
from typing import Any, Iterable, Mapping

import cv2
import numpy as np

ARRIVAL, NETWORK_FREE, TRACKER_ALARM, RUN_NOW = "arrival", "network_free", "tracker_alarm", "run_now"
THUMBNAIL_SIZE = (64, 48)  # width, height of the adaptive policy's change thumbnails


@dataclass(frozen=True)
class Observation:
    """Everything a policy may decide from, for one frame at one event.

    Costs are running means in milliseconds (``None`` before the first measurement);
    the buffer rounds every float before deciding, so the recorded values are exactly
    the ones decided on.
    """

    frame: int  # the frame decided about (1-based)
    event: str  # ARRIVAL | NETWORK_FREE | TRACKER_ALARM | RUN_NOW
    since_key: int | None  # frames since the last key frame (None: no key frame yet)
    network_busy: bool  # a detection is running or queued
    backlog: int  # records waiting for the tracker (a run of drops counts once)
    regime: str  # the tracker's current regime: slow | normal | fast
    detect_ms: float | None  # running mean of one detection
    track_ms: float | None  # running mean of tracking one frame
    paused: bool = False  # GUI: Run continuous is off
    requested: bool = False  # GUI: Run now
    alarm: str | None = None  # the tracker's report (track_lost) not yet answered
    change: float | None = None  # adaptive: mean grey-level change since the last key frame
    border_change: float | None = None  # adaptive: the same in the border band

    def as_record(self) -> dict[str, Any]:
        """The observation as a frame-file mapping (``None`` and ``False`` left out)."""
        return {k: v for k, v in asdict(self).items() if v is not None and v is not False}

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> Observation:
        """The inverse of :meth:`as_record` (extra keys, such as the decision, ignored)."""
        names = {f.name for f in fields(cls)}
        values = {k: v for k, v in record.items() if k in names}
        values.setdefault("since_key", None)
        values.setdefault("detect_ms", None)
        values.setdefault("track_ms", None)
        values.setdefault("network_busy", False)
        return cls(**values)


@dataclass(frozen=True)
class Decision:
    """Detect on the frame or not, and why (the reason goes into the frame file)."""

    detect: bool
    reason: str


class SchedulingPolicy(ABC):
    """Decides per frame whether the network detects on it; see the module docstring."""

    name: str = ""
    events: frozenset[str] = frozenset({ARRIVAL, RUN_NOW})
    needs_change: bool = False  # the buffer measures Observation.change for this policy

    def decide(self, obs: Observation) -> Decision:
        """The decision for ``obs``: GUI commands first, then the policy's own rule."""
        if obs.requested:
            return Decision(True, "requested")
        if obs.paused:
            return Decision(False, "paused")
        return self._rule(obs)

    @abstractmethod
    def _rule(self, obs: Observation) -> Decision:
        """The policy's rule, with detection enabled and nothing requested."""

    def measure_change(self, thumb: np.ndarray, key_thumb: np.ndarray) -> tuple[float, float]:
        """``(change, border_change)`` between a frame's thumbnail and the last key frame's."""
        raise NotImplementedError(f"{self.name} does not measure change")


class IntervalPolicy(SchedulingPolicy):
    """``interval`` (and ``every_frame``, N = 1): every N-th frame, from the last key frame.

    Decided on arrival from the index alone, so a batch run's key frames are
    1, 1+N, 1+2N, … whatever the timing.
    """

    def __init__(self, interval: int, name: str = "interval") -> None:
        if interval < 1:
            raise ValueError("interval must be at least 1")
        self.interval, self.name = interval, name

    def _rule(self, obs: Observation) -> Decision:
        due = obs.since_key is None or obs.since_key >= self.interval
        return Decision(due, "interval" if due else "between_detections")


class NetworkFreePolicy(SchedulingPolicy):
    """``buffer``: the thesis' rule (Figure 4.2): whenever the network is free, it takes
    the newest frame the tracker has not reached yet (on ``network_free``), or the next
    frame to arrive if there is none."""

    name = "buffer"
    events = frozenset({ARRIVAL, NETWORK_FREE, RUN_NOW})

    def _rule(self, obs: Observation) -> Decision:
        if obs.network_busy:
            return Decision(False, "network_busy")
        return Decision(True, "network_free")


def thumbnail(frame: np.ndarray) -> np.ndarray:
    """A small grey float image of ``frame`` for cheap change measurement."""
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
    return cv2.resize(grey, THUMBNAIL_SIZE, interpolation=cv2.INTER_AREA).astype(np.float32)


class AdaptivePolicy(SchedulingPolicy):
    """``adaptive``: detect when it pays.  In this order:

    1. the first frame, and any frame ``max_interval`` frames after the last detection;
    2. never sooner than the budget allows: with a throughput target ``target_fps``, a
       detection costing ``d`` and a tracked frame ``t``, detecting every ``k``-th frame
       costs ``(d + (k - 1) t) / k`` per frame, so ``k >= (d - t) / (1/target - t)``;
    3. a track the tracker lost (``track_lost``) → the next frame;
    4. change near the borders, where new objects enter, since the last detection;
    5. change anywhere in the scene since the last detection.
    """

    name = "adaptive"
    events = frozenset({ARRIVAL, TRACKER_ALARM, RUN_NOW})
    needs_change = True

    def __init__(self, max_interval: int = 8, change_threshold: float = 6.0,
                 border_threshold: float = 10.0, border_fraction: float = 0.1,
                 target_fps: float | None = None) -> None:
        self.max_interval = max_interval
        self.change_threshold = change_threshold
        self.border_threshold = border_threshold
        self.border_fraction = border_fraction
        self.target_fps = target_fps

    def min_interval(self, obs: Observation) -> int:
        """The shortest detection interval the throughput budget allows (1 without one)."""
        if not self.target_fps or obs.detect_ms is None:
            return 1
        track = (obs.track_ms or 0.0) / 1000.0
        frame_budget = 1.0 / self.target_fps
        if frame_budget <= track:
            return self.max_interval  # tracking alone exceeds the budget
        needed = (obs.detect_ms / 1000.0 - track) / (frame_budget - track)
        return max(1, min(self.max_interval, math.ceil(needed)))

    def _rule(self, obs: Observation) -> Decision:
        if obs.since_key is None:
            return Decision(True, "first_frame")
        if obs.since_key >= self.max_interval:
            return Decision(True, "max_interval")
        if obs.since_key < self.min_interval(obs):
            return Decision(False, "budget")
        if obs.alarm is not None:
            return Decision(True, obs.alarm)
        if obs.event == TRACKER_ALARM:
            return Decision(False, "static")  # an alarm without one pending: nothing to do
        if obs.border_change is not None and obs.border_change >= self.border_threshold:
            return Decision(True, "border_change")
        if obs.change is not None and obs.change >= self.change_threshold:
            return Decision(True, "scene_change")
        return Decision(False, "static")

    def measure_change(self, thumb: np.ndarray, key_thumb: np.ndarray) -> tuple[float, float]:
        diff = np.abs(thumb - key_thumb)
        h, w = diff.shape
        bh, bw = max(1, round(h * self.border_fraction)), max(1, round(w * self.border_fraction))
        border = np.zeros(diff.shape, bool)
        border[:bh, :] = border[-bh:, :] = border[:, :bw] = border[:, -bw:] = True
        return float(diff.mean()), float(diff[border].mean())


class LatencyFirstPolicy(SchedulingPolicy):
    """Live runs (a device, a stream, ``--realtime``): the configured policy, made to
    serve latency first.

    * **Spare capacity** (the ``fast`` regime): any frame whose detection fits the
      latency budget is detected (``spare_capacity``) — when the network is free and
      one detection plus one tracked frame take at most ``max_latency_ms`` and the
      detection at most one frame period.  With a detector that keeps up, that is every
      frame, and nothing waits for a later key frame.
    * **A busy network**: a detection the configured policy wants while the network is
      still working on the previous one is deferred to the first frame that finds it
      free (``network_busy``), so detections never queue behind each other and the
      interval widens to what the network sustains (the ``slow`` regime drops frames
      on the tracker side in addition).
    * Otherwise the configured policy decides.
    """

    def __init__(self, base: SchedulingPolicy, max_latency_ms: float,
                 frame_period_ms: float | None) -> None:
        self.base = base
        self.max_latency_ms = max_latency_ms
        self.frame_period_ms = frame_period_ms
        self.name = base.name
        self.events = base.events
        self.needs_change = base.needs_change

    def _rule(self, obs: Observation) -> Decision:
        decision = self.base._rule(obs)  # GUI commands were handled by decide()
        if obs.event != ARRIVAL or obs.since_key is None:
            return decision
        if decision.detect:
            return Decision(False, "network_busy") if obs.network_busy else decision
        if obs.regime == "fast" and not obs.network_busy and self._fits(obs):
            return Decision(True, "spare_capacity")
        return decision

    def _fits(self, obs: Observation) -> bool:
        if obs.detect_ms is None:
            return False
        if self.frame_period_ms is not None and obs.detect_ms > self.frame_period_ms:
            return False
        return obs.detect_ms + (obs.track_ms or 0.0) <= self.max_latency_ms

    def measure_change(self, thumb: np.ndarray, key_thumb: np.ndarray) -> tuple[float, float]:
        return self.base.measure_change(thumb, key_thumb)


def make_policy(config: Mapping[str, Any], *, live: bool,
                source_fps: float | None) -> SchedulingPolicy:
    """The policy ``Tracker.Scheduler`` names; wrapped in :class:`LatencyFirstPolicy`
    for a live run (``Live.MaxLatency``, ``source_fps`` gives the frame period)."""
    scheduler = config["Tracker.Scheduler"]
    policy: SchedulingPolicy
    if scheduler == "buffer":
        policy = NetworkFreePolicy()
    elif scheduler == "adaptive":
        policy = AdaptivePolicy(
            max_interval=config["Tracker.Adaptive.MaxInterval"],
            change_threshold=config["Tracker.Adaptive.ChangeThreshold"],
            border_threshold=config["Tracker.Adaptive.BorderThreshold"],
            border_fraction=config["Tracker.Adaptive.BorderFraction"],
            target_fps=config["Tracker.Adaptive.TargetFps"])
    elif scheduler == "every_frame":
        policy = IntervalPolicy(1, "every_frame")
    else:
        policy = IntervalPolicy(config["Tracker.Interval"])
    if not live:
        return policy
    period = 1000.0 / source_fps if source_fps else None
    return LatencyFirstPolicy(policy, config["Live.MaxLatency"], period)


def replay(policy: SchedulingPolicy,
           frames: Iterable[Mapping[str, Any]]) -> list[tuple[int, Decision, Decision]]:
    """Feed every decision recorded in ``frames`` (frame-file mappings) to ``policy``.

    Returns ``(frame, recorded, replayed)`` for every decision where the two differ:
    an empty list means the policy reproduces the run's schedule exactly.
    """
    mismatches = []
    for frame in frames:
        for record in (frame.get("schedule") or {}).get("decisions", ()):
            recorded = Decision(record["detect"], record["reason"])
            replayed = policy.decide(Observation.from_record(record))
            if replayed != recorded:
                mismatches.append((frame["frame"], recorded, replayed))
    return mismatches
