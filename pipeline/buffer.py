"""The delayed-real-time frame buffer: the one place where the pipeline's threads meet.

Thesis Figure 4.2, made safe.  The Camera thread appends frames; the Network thread
detects on *key frames* chosen by the scheduler; the Tracker thread takes every frame
in order, waiting at each key frame for its detections, and carries the objects
through the frames in between.  While the network works on one key frame, the camera
keeps filling the buffer, so the output runs one buffer behind the input and every
input frame leaves the buffer exactly once (processed or marked dropped).

All shared state lives in :class:`DelayedRealTimeBuffer` behind one lock and one
condition variable; the threads never share anything else that changes.  Nothing
polls: every wait is on the condition and is woken by the change it waits for.

Key-frame choice (``Tracker.Scheduler``):

* ``interval`` N / ``every_frame`` (N = 1): decided when a frame arrives, from the
  last key frame's index, so a batch run is deterministic whatever the timing.
* ``buffer``: the thesis' rule: whenever the network is free it takes the newest
  frame that the tracker has not reached yet.

Back-pressure: a batch source blocks in :meth:`put` while ``capacity`` frames wait;
a live source never blocks, and a frame that finds the buffer full is kept as a
*dropped* placeholder (no image), so it is still accounted for.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from network.base import Detection
from pipeline.adaptive import AdaptiveScheduler


@dataclass
class FrameSlot:
    """A frame on its way through the pipeline, and what has been learnt about it."""

    index: int  # 1-based, in source order
    timestamp: float  # seconds in source time
    captured_at: float  # time.monotonic() when the camera delivered it
    image: np.ndarray | None  # None for a frame dropped on arrival
    drop_reason: str | None = None
    key: bool = False  # chosen for detection
    detections: list[Detection] | None = None
    detection_error: str | None = None
    detection_done: bool = False
    detection_seconds: float = 0.0
    schedule_reason: str = ""  # why the scheduler did or did not pick it for detection
    thumb: np.ndarray | None = None  # for the adaptive scheduler's change measure


class StageStalled(RuntimeError):
    """The watchdog saw no output for too long; the message names the stuck stage."""


class DelayedRealTimeBuffer:
    """Thread-safe buffer joining the Camera, Network and Tracker threads.

    ``interval`` is the scheduler's N (1 for ``every_frame``) or ``None`` for the
    ``buffer`` scheduler.  ``live`` selects dropping instead of blocking when full.
    """

    def __init__(self, capacity: int, interval: int | None, live: bool,
                 adaptive: AdaptiveScheduler | None = None) -> None:
        if capacity < 2:
            raise ValueError("capacity must be at least 2")
        self._capacity = capacity
        self._interval = None if adaptive is not None else interval
        self._adaptive = adaptive
        self._live = live
        self._cond = threading.Condition()
        self._slots: deque[FrameSlot] = deque()  # arrived, not yet taken by the tracker
        self._held = 0  # frames with an image not yet released by the tracker
        self._pending: deque[FrameSlot] = deque()  # key frames waiting for the network
        self._last_key_index: int | None = None
        # The thesis' buffer scheduler: no fixed interval and no adaptive rules.
        self._thesis_rule = interval is None and adaptive is None
        self._network_idle = self._thesis_rule  # buffer scheduler: the network starts free
        self._ended = False
        self._end_reason = "end_of_stream"
        self._aborted: str | None = None
        self._detect_requested = False
        self._detection_enabled = True
        self._results: deque[Any] = deque()  # tracker output, in frame order
        self._results_closed = False
        now = time.monotonic()
        self._progress = {"camera": now, "network": now, "tracker": now}  # last step of each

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

    def __len__(self) -> int:
        """Frames waiting for the tracker (the thesis' buffer length)."""
        with self._cond:
            return len(self._slots)

    # -- camera side -----------------------------------------------------------------
    def put(self, index: int, timestamp: float, image: np.ndarray,
            thumb: np.ndarray | None = None) -> bool:
        """Append a frame.  Blocks while full (batch); returns ``False`` once aborted.

        ``thumb`` (:func:`pipeline.adaptive.thumbnail`) feeds the adaptive scheduler.
        """
        with self._cond:
            if not self._live:
                while self._held >= self._capacity and self._aborted is None:
                    self._cond.wait()
            if self._aborted is not None:
                return False
            slot = FrameSlot(index, timestamp, time.monotonic(), image, thumb=thumb)
            if self._held >= self._capacity:
                slot.image = None
                slot.drop_reason = "buffer_full"
            else:
                self._held += 1
                self._schedule_on_arrival(slot)
            self._slots.append(slot)
            self._progress["camera"] = time.monotonic()
            self._cond.notify_all()
            return True

    def put_dropped(self, index: int, timestamp: float, reason: str) -> None:
        """Account for a frame that the source skipped (kept as a dropped placeholder)."""
        with self._cond:
            self._slots.append(FrameSlot(index, timestamp, time.monotonic(), None, reason))
            self._cond.notify_all()

    def finish(self, reason: str = "end_of_stream") -> None:
        """The source has no more frames; ``reason`` goes into the run's summary."""
        with self._cond:
            self._ended = True
            self._end_reason = reason
            self._cond.notify_all()

    def _schedule_on_arrival(self, slot: FrameSlot) -> None:
        since = None if self._last_key_index is None else slot.index - self._last_key_index
        if not self._detection_enabled:
            due, reason = False, "paused"
        elif self._adaptive is not None:
            due, reason = self._adaptive.decide(since, slot.thumb)
        elif self._interval is not None:
            due = since is None or since >= self._interval
            reason = "interval" if due else "between_detections"
        else:  # buffer scheduler: a free network takes the frame that just came
            due, reason = self._network_idle, "network_free" if self._network_idle \
                else "network_busy"
        if self._detect_requested:
            due, reason = True, "requested"
        slot.schedule_reason = reason
        if due:
            self._mark_key(slot)

    def _mark_key(self, slot: FrameSlot, reason: str | None = None) -> None:
        slot.key = True
        if reason is not None:
            slot.schedule_reason = reason
        self._network_idle = False
        if self._last_key_index is None or slot.index >= self._last_key_index:
            self._last_key_index = slot.index
            if self._adaptive is not None:
                self._adaptive.key_frame(slot.thumb)
        self._detect_requested = False
        self._pending.append(slot)

    # -- network side ----------------------------------------------------------------
    def next_detection_job(self) -> FrameSlot | None:
        """Block until a key frame needs detecting; ``None`` when there will be none."""
        with self._cond:
            while True:
                if self._aborted is not None:
                    return None
                if self._pending:
                    return self._pending.popleft()
                if self._ended and not self._slots:
                    # Only once the tracker has taken every frame: until then a tracker
                    # alarm or Run now may still make one of them a key frame.
                    return None
                self._cond.wait()

    def post_detections(self, slot: FrameSlot, detections: list[Detection] | None,
                        error: str | None = None, seconds: float = 0.0) -> None:
        """Publish the detections (or the error) for a key frame and wake the tracker."""
        with self._cond:
            slot.detections = detections
            slot.detection_error = error
            slot.detection_seconds = seconds
            slot.detection_done = True
            self._progress["network"] = time.monotonic()
            if self._adaptive is not None and error is None:
                self._adaptive.observe_detection(seconds)
            if self._thesis_rule:
                self._claim_newest()
            self._cond.notify_all()

    def _claim_newest(self) -> None:
        """Thesis rule: the network, now free, takes the newest frame not yet tracked.

        Done in the same critical section that publishes the detections, so the
        tracker cannot run past that frame before it is claimed; with no such frame,
        the next arrival is claimed (see :meth:`_schedule_on_arrival`).
        """
        after = self._last_key_index or 0
        newest = None
        if self._detection_enabled:
            newest = next((s for s in reversed(self._slots)
                           if s.image is not None and s.index > after), None)
        if newest is not None:
            self._mark_key(newest, "network_free")
        self._network_idle = newest is None

    def request_detection(self) -> None:
        """One detection now (GUI *Run now*), even while detection is disabled.

        It goes to the newest frame the tracker has not reached, so the tracks are
        re-seeded from there on; with no such frame, to the next one that arrives.
        """
        with self._cond:
            newest = next((s for s in reversed(self._slots)
                           if s.image is not None and not s.key), None)
            if newest is not None:
                self._mark_key(newest, "requested")
            else:
                self._detect_requested = True
            self._cond.notify_all()

    def report_tracking(self, seconds: float, alarm: str | None = None) -> None:
        """The tracker's cost for one frame, and an alarm (``track_lost``) if any.

        Used by the adaptive scheduler only: an alarm makes the next frame the tracker
        will take a key frame, when the budget allows, else the next frame to arrive.
        """
        if self._adaptive is None:
            return
        with self._cond:
            self._adaptive.observe_tracking(seconds)
            if alarm is None or not self._detection_enabled:
                return
            following = self._slots[0] if self._slots else None
            since = None if following is None or self._last_key_index is None \
                else following.index - self._last_key_index
            if following is not None and following.image is not None and not following.key \
                    and (since is None or since >= self._adaptive.min_interval):
                self._mark_key(following, alarm)
            else:
                self._adaptive.alarm(alarm)
            self._cond.notify_all()

    def set_detection_enabled(self, enabled: bool) -> None:
        """Turn scheduled detection on or off (GUI *Run continuous*).

        Off: no new key frames are scheduled, the network idles and the tracker keeps
        tracking every frame; :meth:`request_detection` still works.
        """
        with self._cond:
            self._detection_enabled = enabled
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
            while True:
                if self._aborted is not None:
                    return None, waited_for_input, 0
                if self._slots:
                    slot = self._slots[0]
                    if not slot.key or slot.detection_done:
                        self._slots.popleft()
                        return slot, waited_for_input, len(self._slots)
                    self._cond.wait()
                    continue
                if self._ended:
                    return None, waited_for_input, 0
                started = time.monotonic()
                self._cond.wait()
                waited_for_input += time.monotonic() - started

    def release(self, slot: FrameSlot) -> None:
        """The tracker is done with ``slot``: free its place for the camera."""
        with self._cond:
            if slot.image is not None:
                self._held -= 1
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
            self._progress["tracker"] = time.monotonic()
            self._cond.notify_all()
            return True

    def close_output(self) -> None:
        """The tracker has emitted its last result."""
        with self._cond:
            self._results_closed = True
            self._cond.notify_all()

    def next_result(self, timeout: float | None = None) -> Any | None:
        """The next result in frame order; ``None`` when the tracker has finished.

        After an abort the results already queued are still handed out.  With a
        ``timeout``, raises :class:`StageStalled` when no result came for that long.
        """
        with self._cond:
            deadline = None if timeout is None else time.monotonic() + timeout
            while not self._results:
                if self._results_closed:
                    return None
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    raise StageStalled(self._stall_report(timeout))
                self._cond.wait(left)
            result = self._results.popleft()
            self._cond.notify_all()
            return result

    def _stall_report(self, timeout: float | None) -> str:
        now = time.monotonic()
        ages = {stage: now - t for stage, t in self._progress.items()}
        waiting_for_network = bool(self._slots) and self._slots[0].key \
            and not self._slots[0].detection_done
        if waiting_for_network:
            culprit = "network"  # the tracker waits on a detection that never comes
        else:
            culprit = max(ages, key=ages.get)
        detail = ", ".join(f"{stage} {age:.1f} s ago" for stage, age in ages.items())
        return (f"pipeline stalled: no output for {timeout:.0f} s, the {culprit} stage is "
                f"not progressing (last progress: {detail})")

    # -- everyone --------------------------------------------------------------------
    def abort(self, reason: str) -> None:
        """Stop every stage now (interrupt, error); waiting calls return at once."""
        with self._cond:
            if self._aborted is None:
                self._aborted = reason
            self._cond.notify_all()

    def wait_for_change(self, timeout: float) -> None:
        """Sleep until something in the buffer changes or ``timeout`` passes (pacing)."""
        with self._cond:
            if self._aborted is None:
                self._cond.wait(timeout)
