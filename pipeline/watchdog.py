"""The watchdog: what each pipeline stage is working on, and whether one is stuck.

A stage counts as stuck only while it *works* on one frame longer than the limit
(``Watchdog.Seconds``): the camera inside one source read (plus a live source's frame
period), a network thread on one key frame, the tracker on one frame.  Waiting for
input, for a free buffer place, or output held on purpose (the look-ahead) never
counts.  One more case is a bug, reported as such: the tracker waits for a key frame's
detections that no stage is working on or will take.

A stopped process (``kill -STOP``, a suspended VM or laptop) is not a stalled stage:
a ticker (:meth:`~objecttracker.pipeline.buffer.DelayedRealTimeBuffer.watch_for_stops`)
reports every :data:`STOP_TICK`; a tick more than :data:`STOP_SLACK` late means the
process did not run meanwhile, and every stage's work is taken to start that much
later.  While the ticker is behind (the process has just been continued), no stall is
reported.  A busy machine can delay a tick too: that makes the watchdog more lenient by
as much, never stricter.

No lock and no clock of its own: the buffer calls it under its lock, with the time.
"""

from __future__ import annotations

from typing import Iterable

from objecttracker.pipeline.slots import DropRun, FrameSlot

STOP_TICK = 0.25  # seconds between two ticks of the stop ticker
STOP_SLACK = 1.0  # a tick this much later than due: the process was stopped


class StageStalled(RuntimeError):
    """The watchdog saw a stage stuck on one frame; the message names it, in one line."""


class Watchdog:
    """The stages' current work, each with when it began (``time.monotonic`` seconds)."""

    def __init__(self, read_slack: float = 0.0) -> None:
        self.read_slack = read_slack  # how much longer than the limit one read may take
        self._reading: tuple[int, float] | None = None
        self._tracking: tuple[int, float] | None = None
        self._detecting: dict[int, tuple[FrameSlot, float]] = {}
        self._awaiting: tuple[FrameSlot, float] | None = None  # tracker at a key frame
        self._last_tick: float | None = None  # None: no stop ticker runs

    def ticked(self, now: float, late: float) -> None:
        """The stop ticker ran at ``now``, ``late`` seconds after it was due; later than
        :data:`STOP_SLACK`: the process was stopped, so each stage's work began ``late``
        seconds later than its clock says."""
        self._last_tick = now
        if late <= STOP_SLACK:
            return
        if self._reading is not None:
            self._reading = (self._reading[0], self._reading[1] + late)
        if self._tracking is not None:
            self._tracking = (self._tracking[0], self._tracking[1] + late)
        if self._awaiting is not None:
            self._awaiting = (self._awaiting[0], self._awaiting[1] + late)
        self._detecting = {i: (slot, since + late) for i, (slot, since) in self._detecting.items()}

    @property
    def detecting(self) -> int:
        """Key frames network threads are detecting now."""
        return len(self._detecting)

    def reading(self, index: int | None, now: float) -> None:
        """The camera starts reading frame ``index``, or (``None``) is not reading."""
        self._reading = None if index is None else (index, now)

    def detecting_started(self, slot: FrameSlot, now: float) -> None:
        self._detecting[slot.index] = (slot, now)

    def detecting_done(self, slot: FrameSlot) -> None:
        self._detecting.pop(slot.index, None)

    def tracking(self, index: int | None, now: float) -> None:
        """The tracker starts on frame ``index`` (it has it), or (``None``) is idle."""
        self._tracking = None if index is None else (index, now)
        if index is not None:
            self._awaiting = None

    def awaiting(self, slot: FrameSlot, now: float) -> None:
        """The tracker waits at key frame ``slot`` for its detections (since the first
        call for this slot)."""
        if self._awaiting is None or self._awaiting[0] is not slot:
            self._awaiting = (slot, now)

    def stalled(self, now: float, limit: float, head: FrameSlot | DropRun | None,
                queued: Iterable[FrameSlot]) -> tuple[str | None, float]:
        """The stuck stage's one-line report (else ``None``) and when to look again.

        ``head`` is the next record the tracker takes; ``queued`` the key frames
        waiting for a network thread.
        """
        if self._last_tick is not None and now - self._last_tick > STOP_TICK + STOP_SLACK:
            return None, now + STOP_TICK  # perhaps just continued: once the ticker has run
        watched = [(since, limit, "the network stage has been detecting frame "
                    f"{slot.index} for {{age:.1f}} s"
                    + (" (the tracker waits for it)" if head is slot else ""))
                   for slot, since in self._detecting.values()]
        if self._tracking is not None:
            frame, since = self._tracking
            watched.append((since, limit, f"the tracker stage has been tracking frame {frame} "
                            "for {age:.1f} s"))
        if self._reading is not None:
            frame, since = self._reading
            watched.append((since, limit + self.read_slack, "the camera stage has been "
                            f"waiting {{age:.1f}} s for frame {frame} from the source"))
        if self._awaiting is not None and self._awaiting[0].index not in self._detecting \
                and all(job is not self._awaiting[0] for job in queued):
            slot, since = self._awaiting
            watched.append((since, limit, f"the tracker has waited {{age:.1f}} s for the "
                            f"detections of frame {slot.index}, which no stage is working on"))
        for since, allowed, what in watched:
            if now - since >= allowed:
                return (f"pipeline stalled: {what.format(age=now - since)} "
                        f"(Watchdog.Seconds: {limit:g})"), now
        return None, min((since + allowed for since, allowed, _ in watched), default=now + limit)
