"""The delayed-real-time frame buffer: the one place where the pipeline's threads meet.

Thesis Figure 4.2, made safe.  The Camera thread appends frames; the Network thread
detects on *key frames* (one or more Network threads, ``Network.Workers``, each on its
own key frame); the Tracker thread takes every frame in order, waiting at each key frame
for its detections, and carries the objects through the frames in between.
While the network works on one key frame, the camera keeps filling the buffer, so the
output runs behind the input and every input frame leaves the buffer exactly once
(processed or marked dropped).

This module owns the frames, the lock and every wait; nothing else in the pipeline is
shared between threads.  Which frames are key frames is not decided here: the buffer
builds an :class:`~objecttracker.pipeline.policies.Observation` under its lock and asks the
scheduling policy (:mod:`objecttracker.pipeline.policies`, pure, no locks), then records the
observation and the decision on the frame.

Back-pressure: a batch source blocks in :meth:`DelayedRealTimeBuffer.put` while
``capacity`` frames with an image are held; a live source never blocks, and a frame
that finds the buffer full is dropped on arrival.  It is not held: consecutive drops
are one :class:`DropRun` record (first and last index), so the buffer never holds more
than ``capacity`` images and ``2 * capacity + 1`` records, however long the tracker is
blocked, and the tracker still hands out one dropped result per frame.

The watchdog (:meth:`DelayedRealTimeBuffer.next_result` with a limit) knows what each
stage is working on: it fires only when one stage has been on one frame longer than
the limit, and names that stage and the frame.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np

from objecttracker.core.types import Detection
from objecttracker.pipeline.policies import (ARRIVAL, KEY_FRAME, NETWORK_FREE, RUN_NOW,
                                             TRACKER_ALARM, Decision, IntervalPolicy, Observation,
                                             SchedulingPolicy)
from objecttracker.tracker.multi import TrackMotion

COST_SMOOTHING = 0.2  # weight of a new cost measurement in the running means
NOTHING_YET = object()  # next_result: no result within ``wait_at_most``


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
    network: dict[str, Any] | None = None  # key frame: the input side chosen, and why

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


class StageStalled(RuntimeError):
    """The watchdog saw a stage stuck on one frame; the message names it, in one line."""


def running_mean(mean: float | None, value: float) -> float:
    """``mean`` moved :data:`COST_SMOOTHING` of the way to ``value`` (``value`` itself
    for the first measurement): the pipeline's measured costs."""
    return value if mean is None else mean + COST_SMOOTHING * (value - mean)


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1000.0, 3)


class DelayedRealTimeBuffer:
    """Thread-safe buffer joining the Camera, Network and Tracker threads.

    ``policy`` decides the key frames (default: every frame); ``live`` selects dropping
    instead of blocking when full.  ``read_slack`` is how long, beyond the watchdog
    limit, one source read may take (a live source's frame period).
    """

    def __init__(self, capacity: int, policy: SchedulingPolicy | None = None, *,
                 live: bool = False, read_slack: float = 0.0, network_workers: int = 1) -> None:
        if capacity < 2:
            raise ValueError("capacity must be at least 2")
        if network_workers < 1:
            raise ValueError("network_workers must be at least 1")
        self._network_workers = network_workers
        self._capacity = capacity
        self._policy = policy if policy is not None else IntervalPolicy(1, "every_frame")
        self._live = live
        self._read_slack = read_slack
        self._cond = threading.Condition()
        self._slots: deque[FrameSlot | DropRun] = deque()  # not yet taken by the tracker
        self._held = 0  # frames with an image not yet released by the tracker
        self._dropped_on_arrival = 0
        self._pending: deque[FrameSlot] = deque()  # key frames waiting for the network
        # Key frames a network thread is detecting, with when it started (the watchdog).
        self._detecting: dict[int, tuple[FrameSlot, float]] = {}
        # The last key frame that *anchors* the schedule (its plan, the frames since it);
        # a key frame an alarm asked for is detected without moving it.
        self._last_key_index: int | None = None
        self._taken_key: int | None = None  # the last key frame the tracker took
        self._key_thumb: np.ndarray | None = None
        self._alarm: str | None = None  # a tracker alarm no key frame has answered yet
        # A planning policy's plan: (key frame it was made for, gap, reason), and the
        # frames that arrived after that key frame before its plan did, in order.
        self._plan: tuple[int, int, str] | None = None
        self._undecided: deque[FrameSlot] = deque()
        self._requested = False  # Run now with no frame to put it on yet
        self._paused = False
        # Playback (the GUI's transport): the source paused, frames allowed while paused,
        # the period to deliver frames at (None: as fast as possible) and the next due time.
        self._source_paused = False
        self._steps = 0
        self._frame_period: float | None = None
        self._next_due: float | None = None
        self._regime = "normal"
        self._detect_seconds: float | None = None
        self._track_seconds: float | None = None
        self._ended = False
        self._end_reason = "end_of_stream"
        self._aborted: str | None = None
        self._results: deque[Any] = deque()  # tracker output, in frame order
        self._results_closed = False
        # What each stage is working on, for the watchdog: (frame, since).
        self._reading: tuple[int, float] | None = None
        self._tracking: tuple[int, float] | None = None
        self._awaiting: tuple[FrameSlot, float] | None = None  # tracker at a key frame

    # -- state shared with observers -------------------------------------------------
    @property
    def aborted(self) -> str | None:
        """The reason the buffer was aborted, or ``None``."""
        with self._cond:
            return self._aborted

    @property
    def end_reason(self) -> str:
        with self._cond:
            return self._aborted or self._end_reason

    @property
    def dropped_on_arrival(self) -> int:
        """Frames dropped because the buffer was full when they arrived (live)."""
        with self._cond:
            return self._dropped_on_arrival

    @property
    def records(self) -> int:
        """Records waiting for the tracker: frames, and runs of frames dropped on arrival
        (at most ``2 * capacity + 1``: runs of drops lie between held frames)."""
        with self._cond:
            return len(self._slots)

    def __len__(self) -> int:
        """Frames waiting for the tracker (the thesis' buffer length)."""
        with self._cond:
            return sum(s.last - s.first + 1 if isinstance(s, DropRun) else 1
                       for s in self._slots)

    # -- playback ------------------------------------------------------------------------
    def set_playback(self, *, paused: bool, frame_period: float | None) -> None:
        """Pause the source (the camera waits before its next read; the other stages
        finish what they hold) or play it, as fast as possible (``frame_period`` None)
        or one frame per ``frame_period`` seconds."""
        with self._cond:
            if paused != self._source_paused or frame_period != self._frame_period:
                self._next_due = None  # the pace restarts from now
            self._source_paused, self._frame_period = paused, frame_period
            if not paused:
                self._steps = 0
            self._cond.notify_all()

    def step(self) -> None:
        """While paused: let the camera read one more frame."""
        with self._cond:
            if self._source_paused:
                self._steps += 1
                self._cond.notify_all()

    def wait_for_turn(self) -> bool:
        """Camera side, before each read: wait while paused (until a step or play) and
        until the next frame is due; ``False`` once aborted.  Waiting here is on purpose:
        the watchdog does not count it."""
        with self._cond:
            while self._aborted is None:
                if self._source_paused:
                    if self._steps:
                        self._steps -= 1
                        return True
                    self._cond.wait()
                    continue
                period, now = self._frame_period, time.monotonic()
                if period is None:
                    return True
                if self._next_due is not None and self._next_due > now:
                    self._cond.wait(self._next_due - now)
                    continue
                # Behind by more than a frame (a slow stage): go on from now, no burst.
                due = self._next_due if self._next_due is not None \
                    and self._next_due > now - period else now
                self._next_due = due + period
                return True
            return False

    # -- camera side -----------------------------------------------------------------
    def reading(self, index: int | None) -> None:
        """The camera starts reading frame ``index`` from the source, or (``None``) has
        it; the watchdog watches only the time spent inside the read."""
        with self._cond:
            self._reading = None if index is None else (index, time.monotonic())

    def put(self, index: int, timestamp: float, image: np.ndarray,
            thumb: np.ndarray | None = None) -> bool:
        """Append a frame.  Blocks while full (batch); returns ``False`` once aborted.

        ``thumb`` (:func:`objecttracker.pipeline.policies.thumbnail`) feeds policies that measure
        scene change.
        """
        with self._cond:
            self._reading = None
            if not self._live:
                while self._held >= self._capacity and self._aborted is None:
                    self._cond.wait()
            if self._aborted is not None:
                return False
            now = time.monotonic()
            if self._held >= self._capacity:
                self._drop_on_arrival(index, timestamp, now, "buffer_full")
            else:
                slot = FrameSlot(index, timestamp, now, image, thumb=thumb)
                self._held += 1
                self._slots.append(slot)
                if self._awaiting_plan():
                    slot.undecided = True
                    self._undecided.append(slot)
                else:
                    self._decide(slot, ARRIVAL)
            self._cond.notify_all()
            return True

    def _drop_on_arrival(self, index: int, timestamp: float, now: float, reason: str) -> None:
        self._dropped_on_arrival += 1
        last = self._slots[-1] if self._slots else None
        if isinstance(last, DropRun) and last.reason == reason and last.last == index - 1:
            last.last, last.last_timestamp, last.last_captured = index, timestamp, now
        else:
            self._slots.append(DropRun(index, index, reason, timestamp, timestamp, now, now))

    def finish(self, reason: str = "end_of_stream") -> None:
        """The source has no more frames; ``reason`` goes into the run's summary."""
        with self._cond:
            self._reading = None
            self._ended = True
            self._end_reason = reason
            self._cond.notify_all()

    # -- scheduling (under the lock) -----------------------------------------------------
    def _current_plan(self) -> tuple[int, str] | None:
        """The plan made for the last key frame, ``(gap, reason)``, if there is one."""
        plan = self._plan
        if plan is None or plan[0] != self._last_key_index:
            return None
        return plan[1], plan[2]

    def _awaiting_plan(self) -> bool:
        """A planning policy has a key frame whose plan is not made yet: decisions on
        the frames after it wait (they are then made in order, from the plan)."""
        return (self._policy.plans and self._last_key_index is not None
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
                self._decide(slot, ARRIVAL)
            if through is not None and slot.index >= through.index:
                return

    def _observe(self, slot: FrameSlot, event: str, requested: bool = False,
                 alarm: str | None = None, since_from: int | None = None,
                 **extra: Any) -> Observation:
        """``since_from``: the key frame to count ``since_key`` from (default: the
        anchor)."""
        since_from = self._last_key_index if since_from is None else since_from
        since = None if since_from is None else slot.index - since_from
        border = None
        if self._policy.needs_change and slot.thumb is not None and self._key_thumb is not None:
            border = round(self._policy.measure_change(slot.thumb, self._key_thumb), 3)
        plan = self._current_plan() if self._policy.plans else None
        return Observation(
            frame=slot.index, event=event, since_key=since,
            network_busy=len(self._detecting) >= self._network_workers or bool(self._pending),
            backlog=len(self._slots), regime=self._regime,
            detect_ms=_ms(self._detect_seconds), track_ms=_ms(self._track_seconds),
            paused=self._paused, requested=requested or self._requested,
            alarm=alarm or self._alarm, border_change=border,
            planned=plan[0] if plan else None, plan_reason=plan[1] if plan else None,
            **extra)

    def _decide(self, slot: FrameSlot, event: str, **observed: Any) -> Decision:
        """Ask the policy about ``slot`` at ``event``; record both; mark a key frame."""
        obs = self._observe(slot, event, **observed)
        decision = self._policy.decide(obs)
        slot.decisions.append({**obs.as_record(), **decision.as_record()})
        if event == KEY_FRAME:
            return decision
        if decision.detect and not slot.key:
            slot.requested = obs.requested  # Run now: its new tracks are shown at once
            if obs.since_key is not None and obs.since_key > 0:
                slot.gap = obs.since_key
            self._mark_key(slot, anchor=decision.anchor)
        return decision

    def _mark_key(self, slot: FrameSlot, anchor: bool = True) -> None:
        slot.key = True
        if anchor and (self._last_key_index is None or slot.index >= self._last_key_index):
            self._last_key_index = slot.index
            if slot.thumb is not None:
                self._key_thumb = slot.thumb
        self._alarm = None
        self._requested = False
        self._pending.append(slot)

    def _untracked(self) -> Iterator[FrameSlot]:
        """Frames the tracker has not reached and the network will not detect on, newest
        first (a frame in the buffer keeps its image until the tracker releases it)."""
        return (s for s in reversed(self._slots) if isinstance(s, FrameSlot) and not s.key)

    # -- network side ----------------------------------------------------------------
    def next_detection_job(self) -> FrameSlot | None:
        """Block until a key frame needs detecting; ``None`` when there will be none."""
        with self._cond:
            while True:
                if self._aborted is not None:
                    return None
                if self._pending:
                    slot = self._pending.popleft()
                    self._detecting[slot.index] = (slot, time.monotonic())
                    return slot
                if self._ended and not self._slots:
                    # Only once the tracker has taken every frame: until then a tracker
                    # alarm or Run now may still make one of them a key frame.
                    return None
                self._cond.wait()

    def post_detections(self, slot: FrameSlot, detections: list[Detection] | None,
                        error: str | None = None, seconds: float = 0.0) -> None:
        """Publish the detections (or the error) for a key frame and wake the tracker.

        The network is then free: a policy that acts on ``network_free`` decides, in the
        same critical section, about the newest frame the tracker has not reached, so
        the tracker cannot run past that frame first.
        """
        with self._cond:
            slot.detections = detections
            slot.detection_error = error
            slot.detection_seconds = seconds
            slot.detection_done = True
            self._detecting.pop(slot.index, None)
            if error is None:
                self._detect_seconds = running_mean(self._detect_seconds, seconds)
            if NETWORK_FREE in self._policy.events and not self._pending:
                newest = next((s for s in self._untracked()
                               if self._last_key_index is None
                               or s.index > self._last_key_index), None)
                if newest is not None:
                    self._decide(newest, NETWORK_FREE)
            self._cond.notify_all()

    @property
    def track_ms(self) -> float | None:
        """The running mean of tracking one frame, in ms (``None`` before the first)."""
        with self._cond:
            return _ms(self._track_seconds)

    # -- commands (GUI) --------------------------------------------------------------
    def request_detection(self) -> None:
        """One detection now (GUI *Run now*), even while detection is paused.

        It goes to the newest frame the tracker has not reached, so the tracks are
        re-seeded from there on; with no such frame, to the next one that arrives.
        That frame is marked :attr:`FrameSlot.requested`: the tracker shows what it
        detects there at once (no ``Tracker.MinHits``).
        """
        with self._cond:
            newest = next(self._untracked(), None)
            if newest is not None:
                if newest.undecided:  # the frames before it are decided first
                    self._settle(through=newest)
                self._decide(newest, RUN_NOW, requested=True)
            else:
                self._requested = True
            self._cond.notify_all()

    def set_detection_enabled(self, enabled: bool) -> None:
        """Turn scheduled detection on or off (GUI *Run continuous*).

        Off: every observation says ``paused``, so no policy schedules a key frame, the
        network idles and the tracker keeps tracking every frame;
        :meth:`request_detection` still works.
        """
        with self._cond:
            self._paused = not enabled
            self._cond.notify_all()

    # -- tracker side ----------------------------------------------------------------
    def next_frame(self) -> tuple[FrameSlot | None, float, int]:
        """Take the next frame in order, once its detections (if a key frame) are done.

        Returns ``(slot, seconds waited for the camera, frames still waiting behind
        it)``; ``slot`` is ``None`` at the end of the stream or after an abort.
        Time spent waiting for the network counts as work, not as waiting: it is
        the pipeline's own slowness, which the regime controller must see.
        """
        waited_for_input = 0.0
        with self._cond:
            self._tracking = None
            while True:
                if self._aborted is not None:
                    return None, waited_for_input, 0
                if self._slots:
                    head = self._slots[0]
                    if isinstance(head, DropRun):
                        slot = head.take_first()
                        if head.first > head.last:
                            self._slots.popleft()
                        return slot, waited_for_input, len(self._slots)
                    if head.undecided:  # no plan came (none can now): decide it
                        self._settle(through=head)
                        self._decide(head, ARRIVAL)
                        self._cond.notify_all()  # a key frame now: wake the network
                        continue
                    if not head.key or head.detection_done:
                        self._slots.popleft()
                        if head.key:
                            self._taken_key = head.index
                        self._awaiting = None
                        self._tracking = (head.index, time.monotonic())
                        return head, waited_for_input, len(self._slots)
                    if self._awaiting is None or self._awaiting[0] is not head:
                        self._awaiting = (head, time.monotonic())
                    self._cond.wait()
                    continue
                if self._ended:
                    return None, waited_for_input, 0
                started = time.monotonic()
                self._cond.wait()
                waited_for_input += time.monotonic() - started

    def release(self, slot: FrameSlot) -> None:
        """The tracker is done with ``slot``: free its place (and its image)."""
        with self._cond:
            if slot.image is not None:
                self._held -= 1
            slot.image = None
            slot.thumb = None
            self._tracking = None
            self._cond.notify_all()

    def report_tracking(self, seconds: float, regime: str, alarm: str | None = None) -> None:
        """The tracker's cost for one frame, its regime, and an alarm (``track_lost``,
        ``track_weak``).

        A policy that acts on ``tracker_alarm`` re-decides the next frame the tracker
        will take; if that does not answer the alarm, it stays pending for later
        observations until a key frame is scheduled.
        """
        with self._cond:
            self._track_seconds = running_mean(self._track_seconds, seconds)
            self._regime = regime
            if alarm is None or TRACKER_ALARM not in self._policy.events:
                return
            following = self._slots[0] if self._slots else None
            if isinstance(following, FrameSlot) and not following.key:
                # Counted from the key frame the tracker last took, not from a planned
                # one ahead of it, so the answer does not depend on how far the camera is.
                self._decide(following, TRACKER_ALARM, alarm=alarm, since_from=self._taken_key)
            if not (isinstance(following, FrameSlot) and following.key):
                self._alarm = alarm  # unanswered: pending for the next observations
            self._cond.notify_all()

    def report_key_frame(self, slot: FrameSlot, tracks: list[TrackMotion],
                         frame_size: tuple[int, int]) -> None:
        """The tracker has folded key frame ``slot`` (detections, or a failed detection)
        into ``tracks`` (:class:`~objecttracker.tracker.multi.TrackMotion`): a planning
        policy plans the next key frame from them, and the frames waiting for that plan
        are decided.  Recorded with the frame's decisions (event ``key_frame``)."""
        if not self._policy.plans:
            return
        with self._cond:
            # Rounded as the frame files keep them, so a replay decides on the same values.
            rounded = tuple(TrackMotion(*(round(float(v), 2) for v in t[:-2]), int(t.hits),
                                        bool(t.confirmed)) for t in tracks)
            decision = self._decide(slot, KEY_FRAME, tracks=rounded,
                                    frame_size=(int(frame_size[0]), int(frame_size[1])))
            if slot.index == self._last_key_index and decision.next_in is not None:
                self._plan = (slot.index, decision.next_in, decision.reason)
                self._settle()
            self._cond.notify_all()

    # -- output side (tracker -> writers/GUI) ------------------------------------------
    def emit(self, result: Any) -> bool:
        """Queue one frame's result for the consumer; blocks while ``capacity`` wait.

        Returns ``False`` (result discarded) once the run has been aborted.
        """
        with self._cond:
            while len(self._results) >= self._capacity and self._aborted is None:
                self._cond.wait()
            if self._aborted is not None:
                return False
            self._results.append(result)
            self._cond.notify_all()
            return True

    def close_output(self) -> None:
        """The tracker has emitted its last result."""
        with self._cond:
            self._tracking = None
            self._results_closed = True
            self._cond.notify_all()

    def next_result(self, watchdog: float | None = None,
                    wait_at_most: float | None = None) -> Any | None:
        """The next result in frame order; ``None`` when the tracker has finished.

        After an abort the results already queued are still handed out.  With a
        ``watchdog`` limit (seconds), raises :class:`StageStalled` once a stage has
        been working on one frame for longer than that; waiting for input, output
        held on purpose (the look-ahead) or a slow source never count.  With
        ``wait_at_most`` (seconds) it returns :data:`NOTHING_YET` when no result came
        in that time, so that the caller can look at other things (stop signals).
        """
        give_up = None if wait_at_most is None else time.monotonic() + wait_at_most
        with self._cond:
            while not self._results:
                if self._results_closed:
                    return None
                now = time.monotonic()
                if give_up is not None and now >= give_up:
                    return NOTHING_YET
                wake = give_up
                if watchdog is not None:
                    stalled, deadline = self._stall(now, watchdog)
                    if stalled is not None:
                        raise StageStalled(stalled)
                    wake = deadline if wake is None else min(wake, deadline)
                self._cond.wait(None if wake is None else max(wake - now, 0.001))
            result = self._results.popleft()
            self._cond.notify_all()
            return result

    def _stall(self, now: float, limit: float) -> tuple[str | None, float]:
        """The stuck stage's one-line report, or ``None`` and when to look again."""
        watched: list[tuple[float, float, str]] = []  # (since, allowed seconds, what)
        for slot, since in self._detecting.values():
            waiter = " (the tracker waits for it)" if self._slots and \
                self._slots[0] is slot else ""
            watched.append((since, limit, "the network stage has been "
                            f"detecting frame {slot.index} for {{age:.1f}} s{waiter}"))
        if self._tracking is not None:
            frame, since = self._tracking
            watched.append((since, limit, f"the tracker stage has been tracking frame {frame} "
                            "for {age:.1f} s"))
        if self._reading is not None:
            frame, since = self._reading
            watched.append((since, limit + self._read_slack, "the camera stage has been "
                            f"waiting {{age:.1f}} s for frame {frame} from the source"))
        if self._awaiting is not None and self._awaiting[0].index not in self._detecting \
                and all(job is not self._awaiting[0] for job in self._pending):
            slot, since = self._awaiting  # a key frame no stage will ever detect: a bug
            watched.append((since, limit, f"the tracker has waited {{age:.1f}} s for the "
                            f"detections of frame {slot.index}, which no stage is working on"))
        for since, allowed, what in watched:
            if now - since >= allowed:
                return (f"pipeline stalled: {what.format(age=now - since)} "
                        f"(Watchdog.Seconds: {limit:g})"), now
        return None, min((since + allowed for since, allowed, _ in watched), default=now + limit)

    # -- everyone --------------------------------------------------------------------
    def abort(self, reason: str) -> None:
        """Stop every stage now (interrupt, error); waiting calls return at once."""
        with self._cond:
            if self._aborted is None:
                self._aborted = reason
            self._cond.notify_all()

