"""The schedule of key frames: what the buffer asks, whenever something happens, about
which frames the network detects on.

:class:`Scheduler` owns everything a decision depends on besides the frame queue — the
policy, the key frame the schedule counts from (the *anchor*) and its thumbnail, a
planning policy's plan and the frames waiting for it, a pending tracker alarm, the
GUI's Run now and Run continuous, the regime and the running cost means — builds each
:class:`~objecttracker.pipeline.policies.Observation`, asks the policy and records both
on the frame.  It has no lock and no thread of its own: the buffer
(:mod:`objecttracker.pipeline.buffer`) calls it under its lock and tells it what it
needs of the queue (is the network busy, how long is the backlog) through
:class:`QueueView`; a frame the policy picks is handed back to the buffer's network
queue through :attr:`QueueView.detect`.  With ``Network.InputSize: auto`` it also
decides, when a network thread takes a key frame, the side to detect at
(:class:`InputSizing`, :func:`~objecttracker.pipeline.policies.decide_input_side`), and
keeps each side's running cost.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from objecttracker.pipeline.policies import (ARRIVAL, INPUT_SIZE, KEY_FRAME, NETWORK_FREE,
                                             RUN_NOW, TRACKER_ALARM, Decision, Observation,
                                             SchedulingPolicy, decide_input_side)
from objecttracker.pipeline.slots import FrameSlot, running_mean
from objecttracker.tracker.multi import TrackMotion


@dataclass(frozen=True)
class QueueView:
    """What the scheduler reads of the buffer's queue, and how it hands over a key frame."""

    network_busy: Callable[[], bool]
    backlog: Callable[[], int]
    detect: Callable[[FrameSlot], None]


@dataclass(frozen=True)
class InputSizing:
    """``Network.InputSize: auto``: the detector's input sides and its own, the frame
    period (ms) a detection's budget keeps to (``None``: no budget), a live run's
    latency cap, and each side's measured cost (ms) before the first detection."""

    sides: tuple[int, ...]
    own_side: int
    period_ms: float | None
    max_latency_ms: float | None
    calibrated_ms: Mapping[int, float] = field(default_factory=dict)


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1000.0, 3)


class Scheduler:
    """Decides the key frames; see the module docstring.  Called under the buffer's lock."""

    def __init__(self, policy: SchedulingPolicy, queue: QueueView,
                 sizing: InputSizing | None = None) -> None:
        self.policy = policy
        self._queue = queue
        self._sizing = sizing
        self._side_ms: dict[int, float] = dict(sizing.calibrated_ms) if sizing else {}
        # The last key frame that *anchors* the schedule (its plan, the frames since it);
        # an extra detection (Decision.anchor false) is detected without moving it.
        self._anchor: int | None = None
        self._taken_key: int | None = None  # the last key frame the tracker took
        self._key_thumb: np.ndarray | None = None
        self._alarm: str | None = None  # a tracker alarm no key frame has answered yet
        # A planning policy's plan: (key frame it was made for, gap, reason), and the
        # frames that arrived after that key frame before its plan did, in order.
        self._plan: tuple[int, int, str] | None = None
        self._undecided: deque[FrameSlot] = deque()
        self._requested = False  # Run now with no frame to put it on yet
        self._paused = False
        self._regime = "normal"
        self._detect_seconds: float | None = None
        self._track_seconds: float | None = None

    # -- what the buffer reads -------------------------------------------------------
    @property
    def track_ms(self) -> float | None:
        """The running mean of tracking one frame, in ms (``None`` before the first)."""
        return _ms(self._track_seconds)

    def acts_on(self, event: str) -> bool:
        return event in self.policy.events

    # -- events ----------------------------------------------------------------------
    def arrived(self, slot: FrameSlot) -> None:
        """A frame with an image entered the buffer: decide it, or let it wait for the
        plan of the key frame before it (decisions are then made in frame order)."""
        if self._awaiting_plan():
            slot.undecided = True
            self._undecided.append(slot)
        else:
            self.decide(slot, ARRIVAL)

    def reached(self, slot: FrameSlot) -> None:
        """The tracker reached a frame still waiting for a plan (none can come now)."""
        self._settle(through=slot)
        self.decide(slot, ARRIVAL)

    def took(self, slot: FrameSlot) -> None:
        """The tracker took ``slot`` from the buffer."""
        if slot.key:
            self._taken_key = slot.index

    def detection_cost(self, seconds: float, side: int | None = None) -> None:
        """A detection (at input ``side``) finished in ``seconds``: the running means
        of its cost, and of that side's."""
        self._detect_seconds = running_mean(self._detect_seconds, seconds)
        if side is not None:
            self._side_ms[side] = running_mean(self._side_ms.get(side), seconds * 1000.0)

    def input_side(self, slot: FrameSlot) -> int | None:
        """A network thread takes key frame ``slot``: the input side to detect at
        (``None``: the detector has one), decided and recorded as ``input_size``."""
        sizing = self._sizing
        if sizing is None:
            return None
        costs = tuple(None if self._side_ms.get(s) is None else round(self._side_ms[s], 3)
                      for s in sizing.sides)
        obs = Observation(
            frame=slot.index, event=INPUT_SIZE, since_key=slot.gap,
            network_busy=self._queue.network_busy(), backlog=self._queue.backlog(),
            regime=self._regime, detect_ms=_ms(self._detect_seconds),
            track_ms=_ms(self._track_seconds), sides=sizing.sides, side_ms=costs,
            own_side=sizing.own_side, period_ms=sizing.period_ms,
            max_latency_ms=sizing.max_latency_ms)
        decision = decide_input_side(obs)
        slot.decisions.append({**obs.as_record(), **decision.as_record()})
        return decision.input_side

    def network_free(self, untracked: Iterable[FrameSlot]) -> None:
        """The network is free with nothing queued: a policy acting on ``network_free``
        decides about the newest of the ``untracked`` frames (newest first) after the
        anchor, in the critical section that freed it, so the tracker cannot run past
        that frame first."""
        if not self.acts_on(NETWORK_FREE):
            return
        newest = next((s for s in untracked if self._anchor is None or s.index > self._anchor),
                      None)
        if newest is not None:
            self.decide(newest, NETWORK_FREE)

    def run_now(self, newest: FrameSlot | None) -> None:
        """GUI *Run now*: detect on ``newest`` (the newest frame the tracker has not
        reached), or on the next frame to arrive when there is none."""
        if newest is None:
            self._requested = True
            return
        if newest.undecided:  # the frames before it are decided first
            self._settle(through=newest)
        self.decide(newest, RUN_NOW, requested=True)

    def set_paused(self, paused: bool) -> None:
        """GUI *Run continuous* off: every observation says ``paused``."""
        self._paused = paused

    def tracked(self, seconds: float, regime: str, alarm: str | None,
                following: FrameSlot | None) -> None:
        """The tracker's cost for one frame, its regime and its alarm; ``following`` is
        the next frame in the buffer.  A policy acting on ``tracker_alarm`` re-decides
        that frame; an alarm it does not answer stays pending until a key frame."""
        self._track_seconds = running_mean(self._track_seconds, seconds)
        self._regime = regime
        if alarm is None or not self.acts_on(TRACKER_ALARM):
            return
        if following is not None and not following.key:
            # Counted from the key frame the tracker last took, not from a planned one
            # ahead of it, so the answer does not depend on how far the camera is.
            self.decide(following, TRACKER_ALARM, alarm=alarm, since_from=self._taken_key)
        if following is None or not following.key:
            self._alarm = alarm

    def folded(self, slot: FrameSlot, tracks: list[TrackMotion],
               frame_size: tuple[int, int]) -> None:
        """The tracker folded key frame ``slot`` into ``tracks``: a planning policy plans
        the next key frame, and the frames waiting for that plan are decided."""
        if not self.policy.plans:
            return
        # Rounded as the frame files keep them, so a replay decides on the same values.
        rounded = tuple(TrackMotion(*(round(float(v), 2) for v in t[:-2]), int(t.hits),
                                    bool(t.confirmed)) for t in tracks)
        decision = self.decide(slot, KEY_FRAME, tracks=rounded,
                               frame_size=(int(frame_size[0]), int(frame_size[1])))
        if slot.index == self._anchor and decision.next_in is not None:
            self._plan = (slot.index, decision.next_in, decision.reason)
            self._settle()

    # -- deciding --------------------------------------------------------------------
    def decide(self, slot: FrameSlot, event: str, **observed: Any) -> Decision:
        """Ask the policy about ``slot`` at ``event``; record both; hand a new key frame
        to the network."""
        obs = self._observe(slot, event, **observed)
        decision = self.policy.decide(obs)
        slot.decisions.append({**obs.as_record(), **decision.as_record()})
        if event == KEY_FRAME:
            return decision
        if decision.detect and not slot.key:
            slot.requested = obs.requested  # Run now: its new tracks are shown at once
            if obs.since_key is not None and obs.since_key > 0:
                slot.gap = obs.since_key
            slot.key = True
            if decision.anchor and (self._anchor is None or slot.index >= self._anchor):
                self._anchor = slot.index
                if slot.thumb is not None:
                    self._key_thumb = slot.thumb
            self._alarm = None
            self._requested = False
            self._queue.detect(slot)
        return decision

    def _current_plan(self) -> tuple[int, str] | None:
        """The plan made for the anchor, ``(gap, reason)``, if there is one."""
        plan = self._plan
        if plan is None or plan[0] != self._anchor:
            return None
        return plan[1], plan[2]

    def _awaiting_plan(self) -> bool:
        """A planning policy has a key frame whose plan is not made yet."""
        return (self.policy.plans and self._anchor is not None
                and (bool(self._undecided) or self._current_plan() is None))

    def _settle(self, through: FrameSlot | None = None) -> None:
        """Decide the waiting frames in order: while a plan exists (they stop at a new
        key frame), or, with ``through``, every one up to that frame whatever the plan
        (the tracker has reached it, or Run now chose a frame after them)."""
        while self._undecided:
            if through is None and self._current_plan() is None:
                return
            slot = self._undecided.popleft()
            slot.undecided = False
            if slot is not through:
                self.decide(slot, ARRIVAL)
            if through is not None and slot.index >= through.index:
                return

    def _observe(self, slot: FrameSlot, event: str, requested: bool = False,
                 alarm: str | None = None, since_from: int | None = None,
                 **extra: Any) -> Observation:
        """``since_from``: the key frame to count ``since_key`` from (default: the
        anchor)."""
        since_from = self._anchor if since_from is None else since_from
        since = None if since_from is None else slot.index - since_from
        border = None
        if self.policy.needs_change and slot.thumb is not None and self._key_thumb is not None:
            border = round(self.policy.measure_change(slot.thumb, self._key_thumb), 3)
        plan = self._current_plan() if self.policy.plans else None
        return Observation(
            frame=slot.index, event=event, since_key=since,
            network_busy=self._queue.network_busy(), backlog=self._queue.backlog(),
            regime=self._regime, detect_ms=_ms(self._detect_seconds),
            track_ms=_ms(self._track_seconds), paused=self._paused,
            requested=requested or self._requested, alarm=alarm or self._alarm,
            border_change=border, planned=plan[0] if plan else None,
            plan_reason=plan[1] if plan else None, **extra)
