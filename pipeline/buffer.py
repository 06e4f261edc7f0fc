"""The delayed-real-time frame buffer: the one place where the pipeline's threads meet.

Thesis Figure 4.2, made safe.  The Camera thread appends frames; the Network thread
detects on *key frames* (one or more Network threads, ``Network.Workers``, each on its
own key frame); the Tracker thread takes every frame in order, waiting at each key frame
for its detections, and carries the objects through the frames in between.
While the network works on one key frame, the camera keeps filling the buffer, so the
output runs behind the input and every input frame leaves the buffer exactly once
(processed or marked dropped).

This module owns the frames, the lock and every wait; nothing else in the pipeline is
shared between threads.  Which frames are key frames is not decided here: on every
event the buffer calls its :class:`~objecttracker.pipeline.scheduler.Scheduler` under
its lock, which asks the scheduling policy (:mod:`objecttracker.pipeline.policies`,
pure) and hands the frames it picks back to the buffer's network queue.

Back-pressure: a batch source blocks in :meth:`DelayedRealTimeBuffer.put` while
``capacity`` frames with an image are held; a live source never blocks, and a frame
that finds the buffer full is dropped on arrival.  It is not held: consecutive drops
are one :class:`DropRun` record (first and last index), so the buffer never holds more
than ``capacity`` images and ``2 * capacity + 1`` records, however long the tracker is
blocked, and the tracker still hands out one dropped result per frame.

The buffer tells its :class:`~objecttracker.pipeline.watchdog.Watchdog` what each stage
is working on; :meth:`DelayedRealTimeBuffer.next_result` with a limit raises when one
stage has been on one frame longer than that, naming the stage and the frame.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from typing import Any, Iterator

import numpy as np

from objecttracker.core.types import Detection
from objecttracker.pipeline.policies import NETWORK_FREE, IntervalPolicy, SchedulingPolicy
from objecttracker.pipeline.scheduler import InputSizing, QueueView, Scheduler
from objecttracker.pipeline.slots import DropRun, FrameSlot
from objecttracker.pipeline.watchdog import STOP_TICK, StageStalled, Watchdog
from objecttracker.tracker.multi import TrackMotion

NOTHING_YET = object()  # next_result: no result within ``wait_at_most``


class Playback:
    """When the camera may read its next frame (the GUI's transport, a real-time
    replay's pace): paused, with the steps asked for, or played as fast as possible or
    at one frame per ``period``.  Behind by more than a frame (a slow stage), the pace
    goes on from now, or with ``catch_up`` (a replay standing in for a camera, which
    goes on producing frames) reads the frames due at once.  A pause or another pace
    starts the schedule again from then.  No lock: the buffer calls it under its own."""

    def __init__(self) -> None:
        self.paused = False
        self.steps = 0  # frames allowed while paused
        self.period: float | None = None  # None: as fast as possible
        self._next_due: float | None = None
        self._paused_since: float | None = None
        self._paused_total = 0.0
        self.catch_up = False

    def set(self, paused: bool, period: float | None, now: float = 0.0, *,
            catch_up: bool = False) -> None:
        """Pause or play (at ``now``), one frame per ``period`` s or as fast as possible."""
        if paused != self.paused or period != self.period:
            self._next_due = None  # the pace restarts from now
        self.catch_up = catch_up
        if paused and self._paused_since is None:
            self._paused_since = now
        elif not paused and self._paused_since is not None:
            self._paused_total += max(0.0, now - self._paused_since)
            self._paused_since = None
        self.paused, self.period = paused, period
        if not paused:
            self.steps = 0

    def paused_seconds(self, now: float) -> float:
        """Seconds spent paused up to ``now``: not the pipeline's time (its FPS)."""
        running = now - self._paused_since if self._paused_since is not None else 0.0
        return self._paused_total + max(0.0, running)

    def step(self) -> bool:
        """One more frame while paused; ``False`` (nothing to do) while playing."""
        if self.paused:
            self.steps += 1
        return self.paused

    def turn(self, now: float) -> float | None:
        """``0.0``: read now (the turn is taken); else how long to wait before asking
        again (``None``: until something changes)."""
        if self.paused:
            if self.steps:
                self.steps -= 1
                return 0.0
            return None
        if self.period is None:
            return 0.0
        if self._next_due is not None and self._next_due > now:
            return self._next_due - now
        due = self._next_due if self._next_due is not None \
            and (self.catch_up or self._next_due > now - self.period) else now
        self._next_due = due + self.period
        return 0.0


class DelayedRealTimeBuffer:
    """Thread-safe buffer joining the Camera, Network and Tracker threads.

    ``policy`` decides the key frames (default: every frame); ``live`` selects dropping
    instead of blocking when full.  ``read_slack`` is how long, beyond the watchdog
    limit, one source read may take (a live source's frame period).  ``sizing``: the
    detector has several input sides (``Network.InputSize: auto``), one chosen per key
    frame as a network thread takes it (:attr:`FrameSlot.input_side`).
    """

    def __init__(self, capacity: int, policy: SchedulingPolicy | None = None, *,
                 live: bool = False, read_slack: float = 0.0, network_workers: int = 1,
                 sizing: InputSizing | None = None) -> None:
        if capacity < 2:
            raise ValueError("capacity must be at least 2")
        if network_workers < 1:
            raise ValueError("network_workers must be at least 1")
        self._network_workers = network_workers
        self._capacity = capacity
        self._scheduler = Scheduler(
            policy if policy is not None else IntervalPolicy(1, "every_frame"),
            QueueView(network_busy=self._network_busy, backlog=lambda: len(self._slots),
                      detect=self._pending_append), sizing)
        self._live = live
        self._watchdog = Watchdog(read_slack)
        self._cond = threading.Condition()
        self._slots: deque[FrameSlot | DropRun] = deque()  # not yet taken by the tracker
        self._held = 0  # frames with an image not yet released by the tracker
        self._dropped_on_arrival = 0
        self._pending: deque[FrameSlot] = deque()  # key frames waiting for the network
        self._playback = Playback()  # the GUI's transport: pause, step, pace
        self._ended = False
        self._end_reason = "end_of_stream"
        self._input_end: str | None = None  # the camera reads no more: why (end_input)
        self._aborted: str | None = None
        self._results: deque[Any] = deque()  # tracker output, in frame order
        self._results_closed = False

    # -- state shared with observers -------------------------------------------------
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
    def set_playback(self, *, paused: bool, frame_period: float | None,
                     catch_up: bool = False) -> None:
        """Pause the source (the camera waits before its next read; the other stages
        finish what they hold) or play it, as fast as possible (``frame_period`` None)
        or one frame per ``frame_period`` seconds (``catch_up``: see :class:`Playback`)."""
        with self._cond:
            self._playback.set(paused, frame_period, time.monotonic(), catch_up=catch_up)
            self._cond.notify_all()

    def paused_seconds(self) -> float:
        """Seconds the source has been paused so far (the GUI's transport)."""
        with self._cond:
            return self._playback.paused_seconds(time.monotonic())

    def step(self) -> None:
        """While paused: let the camera read one more frame."""
        with self._cond:
            if self._playback.step():
                self._cond.notify_all()

    def wait_for_turn(self) -> bool:
        """Camera side, before each read: wait while paused (until a step or play) and
        until the next frame is due; ``False`` once aborted.  Waiting here is on purpose:
        the watchdog does not count it.  ``False`` too once :meth:`end_input` was called."""
        with self._cond:
            while self._aborted is None and self._input_end is None:
                wait = self._playback.turn(time.monotonic())
                if wait == 0.0:
                    return True
                self._cond.wait(wait)
            return False

    # -- camera side -----------------------------------------------------------------
    def reading(self, index: int | None) -> None:
        """The camera starts reading frame ``index`` from the source, or (``None``) has
        it; the watchdog watches only the time spent inside the read."""
        with self._cond:
            self._watchdog.reading(index, time.monotonic())

    def put(self, index: int, timestamp: float, image: np.ndarray,
            thumb: np.ndarray | None = None) -> bool:
        """Append a frame.  Blocks while full (batch); returns ``False`` once aborted.

        ``thumb`` (:func:`objecttracker.pipeline.policies.thumbnail`) feeds policies that measure
        scene change.
        """
        with self._cond:
            self._watchdog.reading(None, 0.0)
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
                self._scheduler.arrived(slot)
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
        """The source has no more frames; ``reason`` goes into the run's summary (the
        one :meth:`end_input` gave, when the camera stopped for it)."""
        with self._cond:
            self._watchdog.reading(None, 0.0)
            self._ended = True
            self._end_reason = self._input_end or reason
            self._cond.notify_all()

    def end_input(self, reason: str) -> None:
        """Read no more frames, but finish the ones read: the camera stops before its
        next read and every frame already in the buffer is detected and tracked as
        usual, so the run ends cleanly on a frame boundary with ``reason``."""
        with self._cond:
            if self._input_end is None:
                self._input_end = reason
            self._cond.notify_all()

    # -- what the scheduler reads (under the lock) --------------------------------------
    def _network_busy(self) -> bool:
        return self._watchdog.detecting >= self._network_workers or bool(self._pending)

    def _pending_append(self, slot: FrameSlot) -> None:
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
                    self._watchdog.detecting_started(slot, time.monotonic())
                    slot.input_side = self._scheduler.input_side(slot)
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
            self._watchdog.detecting_done(slot)
            if error is None:
                self._scheduler.detection_cost(seconds, slot.input_side)
            if self._scheduler.acts_on(NETWORK_FREE) and not self._pending:
                self._scheduler.network_free(self._untracked())
            self._cond.notify_all()

    @property
    def track_ms(self) -> float | None:
        """The running mean of tracking one frame, in ms (``None`` before the first)."""
        with self._cond:
            return self._scheduler.track_ms

    # -- commands (GUI) --------------------------------------------------------------
    def request_detection(self) -> None:
        """One detection now (GUI *Run now*), even while detection is paused.

        It goes to the newest frame the tracker has not reached, so the tracks are
        re-seeded from there on; with no such frame, to the next one that arrives.
        That frame is marked :attr:`FrameSlot.requested`: the tracker shows what it
        detects there at once (no ``Tracker.MinHits``).
        """
        with self._cond:
            self._scheduler.run_now(next(self._untracked(), None))
            self._cond.notify_all()

    def set_detection_enabled(self, enabled: bool) -> None:
        """Turn scheduled detection on or off (GUI *Run continuous*).

        Off: every observation says ``paused``, so no policy schedules a key frame, the
        network idles and the tracker keeps tracking every frame;
        :meth:`request_detection` still works.
        """
        with self._cond:
            self._scheduler.set_paused(not enabled)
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
            self._watchdog.tracking(None, 0.0)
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
                        self._scheduler.reached(head)
                        self._cond.notify_all()  # a key frame now: wake the network
                        continue
                    if not head.key or head.detection_done:
                        self._slots.popleft()
                        self._scheduler.took(head)
                        self._watchdog.tracking(head.index, time.monotonic())
                        return head, waited_for_input, len(self._slots)
                    self._watchdog.awaiting(head, time.monotonic())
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
            self._watchdog.tracking(None, 0.0)
            self._cond.notify_all()

    def report_tracking(self, seconds: float, regime: str, alarm: str | None = None) -> None:
        """The tracker's cost for one frame, its regime, and an alarm (``track_lost``,
        ``track_weak``): the scheduler may make the next frame a key frame
        (:meth:`~objecttracker.pipeline.scheduler.Scheduler.tracked`)."""
        with self._cond:
            following = self._slots[0] if self._slots else None
            self._scheduler.tracked(seconds, regime, alarm,
                                    following if isinstance(following, FrameSlot) else None)
            self._cond.notify_all()

    def report_key_frame(self, slot: FrameSlot, tracks: list[TrackMotion],
                         frame_size: tuple[int, int]) -> None:
        """The tracker has folded key frame ``slot`` (detections, or a failed detection)
        into ``tracks`` (:class:`~objecttracker.tracker.multi.TrackMotion`): a planning
        policy plans the next key frame from them, and the frames waiting for that plan
        are decided.  Recorded with the frame's decisions (event ``key_frame``)."""
        if not self._scheduler.policy.plans:
            return
        with self._cond:
            self._scheduler.folded(slot, tracks, frame_size)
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
            self._watchdog.tracking(None, 0.0)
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
                    stalled, deadline = self._stalled(now, watchdog)
                    if stalled is not None:
                        raise StageStalled(stalled)
                    wake = deadline if wake is None else min(wake, deadline)
                self._cond.wait(None if wake is None else max(wake - now, 0.001))
            result = self._results.popleft()
            self._cond.notify_all()
            return result

    def _stalled(self, now: float, limit: float) -> tuple[str | None, float]:
        return self._watchdog.stalled(now, limit, self._slots[0] if self._slots else None,
                                      self._pending)

    def stalled_stage(self, limit: float, now: float | None = None) -> str | None:
        """The watchdog's report at ``now`` (default: the present) for ``limit``
        seconds: the stage stuck on one frame, or ``None``."""
        with self._cond:
            return self._stalled(time.monotonic() if now is None else now, limit)[0]

    @contextlib.contextmanager
    def stop_ticker(self) -> Iterator[None]:
        """Run :meth:`watch_for_stops` on a thread of its own while the block runs."""
        halt = threading.Event()
        ticker = threading.Thread(target=self.watch_for_stops, args=(halt,),
                                  name="stop-ticker", daemon=True)
        ticker.start()
        try:
            yield
        finally:
            halt.set()
            ticker.join()

    def watch_for_stops(self, halt: threading.Event) -> None:
        """The watchdog's stop ticker, until ``halt`` is set: tells the watchdog when
        the process was stopped (:meth:`Watchdog.ticked`)."""
        with self._cond:
            self._watchdog.ticked(time.monotonic(), 0.0)
        while True:
            due = time.monotonic() + STOP_TICK
            if halt.wait(STOP_TICK):
                return
            now = time.monotonic()
            with self._cond:
                self._watchdog.ticked(now, now - due)

    # -- everyone --------------------------------------------------------------------
    def abort(self, reason: str) -> None:
        """Stop every stage now (interrupt, error); waiting calls return at once."""
        with self._cond:
            if self._aborted is None:
                self._aborted = reason
            self._cond.notify_all()

