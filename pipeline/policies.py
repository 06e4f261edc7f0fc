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
* ``tracker_alarm``: a visual tracker lost its track (``track_lost``) or follows it with
  falling confidence (``track_weak``); ``adaptive`` re-decides the next frame the
  tracker will take;
* ``key_frame``: the tracker has folded a key frame's detections into its tracks; a
  *planning* policy (``adaptive``) answers with the gap to the next key frame
  (:attr:`Decision.next_in`), from where the tracks are and where they are heading
  (:attr:`Observation.tracks`).  Until that plan exists the buffer decides nothing about
  the frames after the key frame, so decisions are made in frame order, each from
  complete information, whatever the threads' timing;
* ``run_now``: the GUI's *Run now* (``requested``); *Run continuous* off is the
  ``paused`` flag of every observation.

A policy is asked only for the events in its :attr:`SchedulingPolicy.events`.  One more
event is not the policy's: ``input_size``, when a network thread takes a key frame with
``Network.InputSize: auto``, is decided by :func:`decide_input_side` (which side, from
the measured costs and the budget model), recorded and replayed the same way.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Iterable, Mapping, Sequence

import cv2
import numpy as np

from objecttracker.tracker.geometry import iou_matrix
from objecttracker.tracker.multi import TrackMotion

ARRIVAL, NETWORK_FREE, TRACKER_ALARM, RUN_NOW = "arrival", "network_free", "tracker_alarm", "run_now"
KEY_FRAME = "key_frame"
INPUT_SIZE = "input_size"
#: The tracker's alarms (``Observation.alarm``): a visual tracker lost its track, or
#: follows it with falling confidence.
TRACK_LOST, TRACK_WEAK = "track_lost", "track_weak"
THUMBNAIL_SIZE = (64, 48)  # width, height of the adaptive policy's change thumbnails
#: Pixels from the frame's edge at which a box counts as reaching it (adaptive plan).
EDGE_PX = 1.0
#: Frames the adaptive plan looks ahead at most (it runs under the buffer's lock, and
#: ``Tracker.Adaptive.MaxInterval`` may be far larger): no risk by then plans the next
#: detection there (``horizon``), where a new plan looks further.
PLAN_HORIZON = 256


@dataclass(frozen=True)
class Observation:
    """Everything a policy may decide from, for one frame at one event.

    Costs are running means in milliseconds (``None`` before the first measurement);
    the buffer rounds every float before deciding, so the recorded values are exactly
    the ones decided on.
    """

    frame: int  # the frame decided about (1-based); KEY_FRAME: the key frame folded
    event: str  # ARRIVAL | NETWORK_FREE | TRACKER_ALARM | RUN_NOW | KEY_FRAME
    since_key: int | None  # frames since the last key frame (None: no key frame yet)
    network_busy: bool  # a detection is running or queued
    backlog: int  # records waiting for the tracker (a run of drops counts once)
    regime: str  # the tracker's current regime: slow | normal | fast
    detect_ms: float | None  # running mean of one detection
    track_ms: float | None  # running mean of tracking one frame
    paused: bool = False  # GUI: Run continuous is off
    requested: bool = False  # GUI: Run now
    alarm: str | None = None  # the tracker's report (track_lost, track_weak) not yet answered
    # adaptive: mean grey-level change in the border band since the last key frame
    border_change: float | None = None
    planned: int | None = None  # adaptive: the gap to the next key frame, as planned
    plan_reason: str | None = None  # adaptive: why the plan chose that gap
    tracks: tuple[TrackMotion, ...] | None = None  # KEY_FRAME: the tracks after folding
    frame_size: tuple[int, int] | None = None  # KEY_FRAME: width, height
    # INPUT_SIZE: the detector's sides, each one's running cost (ms, None: unmeasured),
    # the model's own side, the frame period the budget keeps to and the live cap.
    sides: tuple[int, ...] | None = None
    side_ms: tuple[float | None, ...] | None = None
    own_side: int | None = None
    period_ms: float | None = None
    max_latency_ms: float | None = None

    def as_record(self) -> dict[str, Any]:
        """The observation as a frame-file mapping (``None`` and ``False`` left out;
        tracks as lists in the order of :class:`TrackMotion`'s fields)."""
        record = {k: v for k, v in asdict(self).items() if v is not None and v is not False}
        if self.tracks is not None:
            record["tracks"] = [list(t) for t in self.tracks]
        for name in ("frame_size", "sides", "side_ms"):
            if getattr(self, name) is not None:
                record[name] = list(getattr(self, name))
        return record

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> Observation:
        """The inverse of :meth:`as_record` (extra keys, such as the decision, ignored)."""
        names = {f.name for f in fields(cls)}
        values = {k: v for k, v in record.items() if k in names}
        if values.get("tracks") is not None:
            values["tracks"] = tuple(TrackMotion(*t) for t in values["tracks"])
        for name in ("frame_size", "sides", "side_ms"):
            if values.get(name) is not None:
                values[name] = tuple(values[name])
        values.setdefault("since_key", None)
        values.setdefault("detect_ms", None)
        values.setdefault("track_ms", None)
        values.setdefault("network_busy", False)
        return cls(**values)


@dataclass(frozen=True)
class Decision:
    """Detect on the frame or not, and why (the reason goes into the frame file); a
    plan (``KEY_FRAME``) gives the gap to the next key frame in ``next_in``, an
    ``INPUT_SIZE`` decision the side to detect at in ``input_side``.

    ``anchor``: a key frame the schedule counts from (``since_key``, the plan, the
    border thumbnail).  An extra detection, such as one answering a tracker's alarm,
    does not anchor: the plan and the frames already decided from it stand.
    """

    detect: bool
    reason: str
    next_in: int | None = None
    anchor: bool = True
    input_side: int | None = None

    def as_record(self) -> dict[str, Any]:
        record: dict[str, Any] = {"detect": self.detect, "reason": self.reason}
        if self.next_in is not None:
            record["next_in"] = self.next_in
        if not self.anchor:
            record["anchor"] = False
        if self.input_side is not None:
            record["input_side"] = self.input_side
        return record

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> Decision:
        """The inverse of :meth:`as_record` (the observation's keys ignored)."""
        return cls(record["detect"], record["reason"], record.get("next_in"),
                   record.get("anchor", True), record.get("input_side"))


def detection_budget_ms(period_ms: float, track_ms: float, gap: int) -> float:
    """The budget model: a detection and ``gap - 1`` tracked frames (``track_ms``
    each) fit ``gap`` frame periods, so one detection may cost this much."""
    return gap * period_ms - (gap - 1) * track_ms


def shortest_gap(detect_ms: float, track_ms: float, period_ms: float, longest: int) -> int:
    """The same model solved for the gap: the fewest frames per detection (at most
    ``longest``) whose :func:`detection_budget_ms` a detection of ``detect_ms`` fits."""
    if period_ms <= track_ms:
        return longest  # tracking alone exceeds the period
    return max(1, min(longest, math.ceil((detect_ms - track_ms) / (period_ms - track_ms))))


class SchedulingPolicy(ABC):
    """Decides per frame whether the network detects on it; see the module docstring."""

    name: str = ""
    events: frozenset[str] = frozenset({ARRIVAL, RUN_NOW})
    needs_change: bool = False  # the buffer measures Observation.border_change for it
    plans: bool = False  # answers KEY_FRAME with a plan; frames wait for it (see above)

    def decide(self, obs: Observation) -> Decision:
        """The decision for ``obs``: GUI commands first (a plan is made regardless:
        it only says when the next detection is due), then the policy's own rule."""
        if obs.event == KEY_FRAME:
            return self._rule(obs)
        if obs.requested:
            return Decision(True, "requested")
        if obs.paused:
            return Decision(False, "paused")
        return self._rule(obs)

    @abstractmethod
    def _rule(self, obs: Observation) -> Decision:
        """The policy's rule, with detection enabled and nothing requested."""

    def measure_change(self, thumb: np.ndarray, key_thumb: np.ndarray) -> float:
        """The border change between a frame's thumbnail and the last key frame's."""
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


@dataclass(frozen=True)
class PlanLimits:
    """The adaptive scheduler's thresholds (``Tracker.Adaptive.*``; see
    :class:`AdaptivePolicy` for what each one triggers)."""

    border_threshold: float = 10.0
    border_fraction: float = 0.1
    overlap_iou: float = 0.05
    motion_limit: float = 1.0
    confirm_interval: int = 2
    uncertainty_limit: float = 0.5


class AdaptivePolicy(SchedulingPolicy):
    """``adaptive``: detect when bridging without a detection is about to go wrong.

    **The plan** (``key_frame``): once the tracker has folded a key frame's detections,
    every track is extrapolated at its Kalman velocity, one frame at a time up to
    ``max_interval`` frames, and the next detection is due on the first frame where

    * a tentative track has waited ``confirm_interval`` frames for the detection that
      confirms it (``new_track``);
    * two tracks apart now (IoU below ``overlap_iou``) come into contact: the detection
      comes as the occlusion begins, while both are still seen (``occlusion``); two
      tracks in contact now come apart: the detection comes once both are seen again,
      none while one hides the other, when detections merge and swap identities
      (``separation``);
    * a track's box, clear of the frame's edge now, reaches it: the object starts to
      leave (``border``; one already at the edge triggers nothing more);
    * a track has moved ``motion_limit`` box widths from where it was detected, where
      extrapolating and visual trackers drift most (``motion``);
    * the motion model's uncertainty of a track's position reaches
      ``uncertainty_limit`` box widths: the Kalman filter's position and velocity
      standard deviations grown over the frames ahead, plus what the track's
      acceleration (its velocity's change between its last two detections) puts off a
      constant-velocity path (``uncertain``: a young track whose speed is not known
      yet, one the detector placed inconsistently, one speeding up or turning);
    * else ``max_interval`` frames on (``max_interval``; ``empty`` without tracks), or
      :data:`PLAN_HORIZON` frames on when that is nearer (``horizon``).

    The gap is never shorter than the throughput budget allows: with a target
    ``target_fps``, a detection costing ``d`` and a tracked frame ``t``, detecting every
    ``k``-th frame costs ``(d + (k - 1) t) / k`` per frame, so
    ``k >= (d - t) / (1/target - t)`` (``budget``).

    **On arrival**, in this order: the first frame; the budget; change in the border
    band since the last key frame, where new objects enter (``border_change``); a track
    the tracker lost or follows weakly (``track_lost``, ``track_weak``); the plan's
    frame (the plan's reason); else ``planned`` (``no_plan`` for a frame that had to be
    decided before the plan).  Every input is in the observation, so a run replays
    exactly.
    """

    name = "adaptive"
    events = frozenset({ARRIVAL, TRACKER_ALARM, RUN_NOW, KEY_FRAME})
    needs_change = True
    plans = True

    def __init__(self, max_interval: int = 6, target_fps: float | None = None,
                 limits: PlanLimits | None = None, **changes: Any) -> None:
        """``limits`` (default :class:`PlanLimits`) with ``changes`` to its fields."""
        limits = replace(limits or PlanLimits(), **changes)
        if max_interval < 1 or limits.confirm_interval < 1:
            raise ValueError("max_interval and confirm_interval must be at least 1")
        self.max_interval = max_interval
        self.target_fps = target_fps
        self.limits = limits

    def min_interval(self, obs: Observation) -> int:
        """The shortest detection interval the throughput budget allows (1 without one)."""
        if not self.target_fps or obs.detect_ms is None:
            return 1
        return shortest_gap(obs.detect_ms, obs.track_ms or 0.0, 1000.0 / self.target_fps,
                            self.max_interval)

    def _rule(self, obs: Observation) -> Decision:
        if obs.event == KEY_FRAME:
            return self.plan(obs)
        if obs.since_key is None:
            return Decision(True, "first_frame")
        if obs.since_key < self.min_interval(obs):
            return Decision(False, "budget")
        if obs.border_change is not None and obs.border_change >= self.limits.border_threshold:
            return Decision(True, "border_change")
        if obs.alarm is not None:
            return Decision(True, obs.alarm, anchor=False)
        if obs.event == TRACKER_ALARM:
            return Decision(False, "planned")  # an alarm without one pending: nothing to do
        if obs.planned is None:
            return Decision(False, "no_plan")  # decided before its plan (Run now)
        if obs.since_key >= obs.planned:
            return Decision(True, obs.plan_reason or "planned")
        return Decision(False, "planned")

    def plan(self, obs: Observation) -> Decision:
        """The gap to the next key frame after the key frame ``obs`` reports."""
        shortest = self.min_interval(obs)
        gap, reason = self.first_risk(obs.tracks or (), obs.frame_size)
        if gap < shortest:
            return Decision(False, "budget", shortest)
        return Decision(False, reason, gap)

    def first_risk(self, tracks: Sequence[TrackMotion],
                   frame_size: tuple[int, int] | None) -> tuple[int, str]:
        """``(frames ahead, reason)`` of the first risk the tracks run into, or
        ``(max_interval, "max_interval" | "empty")`` when none within the limit."""
        if not tracks:
            return self.max_interval, "empty"
        boxes = np.array([t[:4] for t in tracks], np.float64)
        velocity = np.array([(t.vx, t.vy, 0.0, 0.0) for t in tracks], np.float64)
        confirmed = np.array([t.confirmed for t in tracks])
        position_std = np.array([t.position_std for t in tracks], np.float64)
        velocity_std = np.array([t.velocity_std for t in tracks], np.float64)
        acceleration = np.array([t.acceleration for t in tracks], np.float64)
        widths = np.maximum(boxes[:, 2], 1.0)
        pairs = np.triu(np.ones((len(tracks), len(tracks)), bool), 1)
        in_contact = (iou_matrix(boxes, boxes) >= self.limits.overlap_iou) & pairs
        now_out = self._at_edge(boxes, frame_size) if frame_size is not None else None
        horizon = min(self.max_interval, PLAN_HORIZON)
        for ahead in range(1, horizon + 1):
            if ahead >= self.limits.confirm_interval and not confirmed.all():
                return ahead, "new_track"
            future = boxes + velocity * ahead
            if len(tracks) > 1:
                contact = (iou_matrix(future, future) >= self.limits.overlap_iou) & pairs
                if (contact & ~in_contact).any():
                    return ahead, "occlusion"
                if (in_contact & ~contact).any():
                    return ahead, "separation"
            if now_out is not None and frame_size is not None \
                    and (self._at_edge(future, frame_size) & ~now_out).any():
                return ahead, "border"
            if (np.hypot(velocity[:, 0], velocity[:, 1]) * ahead
                    >= self.limits.motion_limit * widths).any():
                return ahead, "motion"
            drift = np.sqrt(position_std ** 2 + (velocity_std * ahead) ** 2
                            + (0.5 * acceleration * ahead ** 2) ** 2)
            if (drift >= self.limits.uncertainty_limit * widths).any():
                return ahead, "uncertain"
        return (self.max_interval, "max_interval") if horizon == self.max_interval \
            else (horizon, "horizon")

    @staticmethod
    def _at_edge(boxes: np.ndarray, frame_size: tuple[int, int]) -> np.ndarray:
        """Which boxes reach the frame's edge (within :data:`EDGE_PX`): detections are
        clipped to the frame, so a leaving object's box stays there as it shrinks."""
        width, height = frame_size
        x, y, w, h = boxes.T
        out = np.maximum.reduce([-x, x + w - width, -y, y + h - height])
        return out >= -EDGE_PX

    def measure_change(self, thumb: np.ndarray, key_thumb: np.ndarray) -> float:
        diff = np.abs(thumb - key_thumb)
        h, w = diff.shape
        fraction = self.limits.border_fraction
        bh, bw = max(1, round(h * fraction)), max(1, round(w * fraction))
        border = np.zeros(diff.shape, bool)
        border[:bh, :] = border[-bh:, :] = border[:, :bw] = border[:, -bw:] = True
        return float(diff[border].mean())


class LatencyFirstPolicy(SchedulingPolicy):
    """Live runs (a device, a stream, ``--realtime``): the configured policy, made to
    serve latency first.

    * **Spare capacity** (the ``fast`` regime): any frame whose detection fits the
      latency budget is detected (``spare_capacity``) — when the network is free and
      one detection plus one tracked frame take at most ``max_latency_ms`` and the
      detection at most one frame period.  With a detector that keeps up, that is every
      frame, and nothing waits for a later key frame.  Not when the budget holds the
      whole look-ahead (``lookahead_frames`` and one more frame period, plus a
      detection): the delay then goes to the look-ahead, and the run detects, and
      tracks, as the same configuration does offline.
    * **A busy network**: a detection the configured policy wants while the network is
      still working on the previous one is deferred to the first frame that finds it
      free (``network_busy``), so detections never queue behind each other and the
      interval widens to what the network sustains (the ``slow`` regime drops frames
      on the tracker side in addition).
    * Otherwise the configured policy decides.
    """

    def __init__(self, base: SchedulingPolicy, max_latency_ms: float,
                 frame_period_ms: float | None, lookahead_frames: int = 0) -> None:
        self.base = base
        self.max_latency_ms = max_latency_ms
        self.frame_period_ms = frame_period_ms
        self.lookahead_frames = lookahead_frames  # results the look-ahead would hold
        self.name = base.name
        self.events = base.events
        self.needs_change = base.needs_change
        self.plans = base.plans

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
        if self.frame_period_ms is not None and (
                obs.detect_ms > self.frame_period_ms or self._holds_lookahead(obs)):
            return False
        return obs.detect_ms + (obs.track_ms or 0.0) <= self.max_latency_ms

    def _holds_lookahead(self, obs: Observation) -> bool:
        """The budget holds the whole look-ahead: its frames, the period after them
        that the release rule keeps free, and the detection that ends them."""
        if not self.lookahead_frames or self.frame_period_ms is None:
            return False
        wanted = (self.lookahead_frames + 1) * self.frame_period_ms + (obs.detect_ms or 0.0)
        return self.max_latency_ms >= wanted

    def measure_change(self, thumb: np.ndarray, key_thumb: np.ndarray) -> float:
        return self.base.measure_change(thumb, key_thumb)


def choose_input_size(sizes: Sequence[int], costs: Mapping[int, float | None],
                      budget_ms: float | None, own_side: int) -> tuple[int, str]:
    """``Network.InputSize: auto``: the input side of one detection, and why.

    The largest side whose measured cost (running mean, ms) fits ``budget_ms``
    (``fits``); the smallest when none does (``over_budget``); the model's own side
    ``own_side`` without a budget (``no_budget``: a batch run without
    ``Tracker.TargetFps`` has no frame rate to keep up with).
    """
    if budget_ms is None:
        return own_side, "no_budget"
    fitting = [s for s in sizes if costs.get(s) is not None and costs[s] <= budget_ms]  # type: ignore[operator]
    if fitting:
        return max(fitting), "fits"
    return min(sizes), "over_budget"


def input_budget_ms(obs: Observation) -> float | None:
    """What the detection of ``obs.frame`` may cost (ms): :func:`detection_budget_ms`
    over the frames since the previous key frame, within ``max_latency_ms`` when set;
    ``None`` without a frame period."""
    if obs.period_ms is None:
        return None
    budget = detection_budget_ms(obs.period_ms, obs.track_ms or 0.0, obs.since_key or 1)
    if obs.max_latency_ms is not None:
        budget = min(budget, obs.max_latency_ms)
    return round(budget, 3)


def decide_input_side(obs: Observation) -> Decision:
    """The ``INPUT_SIZE`` decision: :func:`choose_input_size` on the observation's sides,
    costs and :func:`input_budget_ms`.  Pure, so it replays from the record."""
    sides = obs.sides or ()
    side, reason = choose_input_size(sides, dict(zip(sides, obs.side_ms or ())),
                                     input_budget_ms(obs), obs.own_side or sides[0])
    return Decision(True, reason, input_side=side)


def replay(policy: SchedulingPolicy,
           frames: Iterable[Mapping[str, Any]]) -> list[tuple[int, Decision, Decision]]:
    """Feed every decision recorded in ``frames`` (frame-file mappings) to ``policy``
    (``input_size`` ones to :func:`decide_input_side`).

    Returns ``(frame, recorded, replayed)`` for every decision where the two differ:
    an empty list means the run's schedule and input sides replay exactly.
    """
    mismatches = []
    for frame in frames:
        for record in (frame.get("schedule") or {}).get("decisions", ()):
            recorded = Decision.from_record(record)
            obs = Observation.from_record(record)
            replayed = decide_input_side(obs) if obs.event == INPUT_SIZE else policy.decide(obs)
            if replayed != recorded:
                mismatches.append((frame["frame"], recorded, replayed))
    return mismatches
