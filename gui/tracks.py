"""Which tracks exist, how long each has lived, and where it walked (no Qt).

* :class:`TrackHistory`, a pipeline sink (worker thread, no Qt object): per track ID its
  label, first and last frame, last score, the frames it was seen on (as spans) and a
  trail of its feet (the box's bottom centre) over the last :data:`TRAIL_FRAMES` frames
  it was seen.  The GUI thread reads it with :meth:`TrackHistory.rows` (for the list)
  and :meth:`TrackHistory.trails` (for :func:`objecttracker.gui.render.draw_tracks`),
  for the newest frame or an older one under review.  Memory is bounded: at most
  :data:`MAX_TRACKS` tracks, the ones unseen longest are forgotten.
* :class:`~objecttracker.gui.track_list.TrackListWidget` shows it as a list.

Typical use on the GUI thread, per display tick::

    track_list.show_rows(history.rows(shown_frame))
    draw_tracks(picture, objects, scale, highlight=track_list.selected_id,
                trails=history.trails(shown_frame))
"""

from __future__ import annotations

import heapq
import threading
from bisect import bisect_right
from collections import OrderedDict, deque
from dataclasses import dataclass, field

from objecttracker.core.types import FrameResult, TrackedObject

__all__ = ["TRAIL_FRAMES", "MAX_TRACKS", "MAX_ROWS", "TrackRow", "TrackHistory"]

#: Trail length: a track's feet on the last this many frames it was seen.
TRAIL_FRAMES = 50
#: Tracks remembered at most; beyond, the ones unseen longest are forgotten.
MAX_TRACKS = 5000
#: Rows :meth:`TrackHistory.rows` returns at most: a longer list helps nobody.
MAX_ROWS = 200
#: Spans of consecutive frames kept per track (for "on screen" at an older frame): a
#: track seen on and off more often than this forgets its oldest spans.
MAX_SPANS = 64


@dataclass(frozen=True, slots=True)
class TrackRow:
    """One track as the list shows it, as of the frame asked for.

    ``age`` is in frames (``last_frame - first_frame + 1``, gaps included);
    ``last_score`` is the score on ``last_frame`` (the newest score when that frame has
    left the trail window); ``on_screen``: the track was seen on that frame."""

    id: int
    label: str
    age: int
    last_score: float
    first_frame: int
    last_frame: int
    on_screen: bool


@dataclass(slots=True)
class _Track:
    """What is remembered of one track (mutable, guarded by the history's lock)."""

    label: str
    first_frame: int
    last_frame: int
    last_score: float
    trail: deque  # (frame, x, y, score) of the feet, oldest first
    spans: list[list[int]] = field(default_factory=list)  # [first, last] seen, in order

    def seen(self, frame: int, x: float, y: float, score: float) -> None:
        if self.spans and frame <= self.spans[-1][1] + 1:
            self.spans[-1][1] = max(self.spans[-1][1], frame)
        else:
            self.spans.append([frame, frame])
            if len(self.spans) > MAX_SPANS:
                del self.spans[0]
        if self.trail and self.trail[-1][0] == frame:  # the same ID twice on one frame
            self.trail.pop()
        self.trail.append((frame, x, y, score))
        self.last_frame, self.last_score = frame, score

    def last_seen(self, frame: int) -> int | None:
        """The last frame at or before ``frame`` it was seen on (``None``: not within
        the kept spans)."""
        at = bisect_right(self.spans, frame, key=lambda span: span[0]) - 1
        return None if at < 0 else min(self.spans[at][1], frame)

    def row(self, track_id: int, frame: int) -> TrackRow:
        """The track as of ``frame`` (at or after its first frame)."""
        last = self.last_seen(frame)
        if last is None:  # seen then, but its spans from that time are forgotten
            last = self.first_frame
        score = self.last_score if last == self.last_frame else next(
            (s for f, _, _, s in reversed(self.trail) if f <= last), self.last_score)
        return TrackRow(track_id, self.label, last - self.first_frame + 1, score,
                        self.first_frame, last, last == frame)


class TrackHistory:
    """Every track the pipeline reported, for the tracks list and the trails.

    A result sink: call it with every :class:`~objecttracker.core.types.FrameResult`
    in frame order (the pipeline's worker thread); read it from any thread (one lock,
    held only for dictionary work).  Dropped results add nothing.  A result at or
    before the newest frame recorded starts a new history, as after a seek back or a
    restart (the new run's IDs are not the old ones); :meth:`clear` does it at once.
    """

    def __init__(self, *, max_tracks: int = MAX_TRACKS, trail_frames: int = TRAIL_FRAMES) -> None:
        if max_tracks < 1 or trail_frames < 1:
            raise ValueError("max_tracks and trail_frames must be at least 1")
        self.max_tracks = max_tracks
        self.trail_frames = trail_frames
        self._lock = threading.Lock()
        self._tracks: OrderedDict[int, _Track] = OrderedDict()  # least recently seen first
        self._newest: int | None = None

    def __call__(self, result: FrameResult) -> None:
        if result.source == "dropped":
            return
        with self._lock:
            if self._newest is not None and result.index <= self._newest:
                self._tracks.clear()
            self._newest = result.index
            for obj in result.objects:
                self._record(result.index, obj)
            while len(self._tracks) > self.max_tracks:
                self._tracks.popitem(last=False)

    def _record(self, frame: int, obj: TrackedObject) -> None:
        x, y, w, h = (float(v) for v in obj.box)
        track = self._tracks.get(obj.id)
        if track is None:
            track = self._tracks[obj.id] = _Track(obj.label, frame, frame, float(obj.score),
                                                  deque(maxlen=self.trail_frames))
        else:
            self._tracks.move_to_end(obj.id)
        track.seen(frame, x + w / 2, y + h, float(obj.score))

    def clear(self) -> None:
        """Forget every track (a new run)."""
        with self._lock:
            self._tracks.clear()
            self._newest = None

    @property
    def newest_frame(self) -> int | None:
        """The newest frame recorded (dropped ones aside), ``None`` before the first."""
        with self._lock:
            return self._newest

    def __len__(self) -> int:
        with self._lock:
            return len(self._tracks)

    def rows(self, frame: int | None = None, *, limit: int = MAX_ROWS) -> list[TrackRow]:
        """The tracks seen at or before ``frame`` (default: the newest frame recorded),
        as of that frame: those on screen then first, by ID, then the others, most
        recently seen first; ``limit`` rows at most."""
        with self._lock:
            if self._newest is None:  # nothing recorded (or cleared by a restart)
                return []
            frame = self._newest if frame is None else frame
            if frame >= self._newest:  # live: on screen = seen last, at the end
                rows = [track.row(track_id, frame) for track_id, track in
                        self._newest_first(limit, on_screen_at=frame)]
            else:
                rows = [track.row(track_id, frame) for track_id, track in
                        self._seen_by(frame, limit)]
        on_screen = sorted((r for r in rows if r.on_screen), key=lambda r: r.id)
        others = sorted((r for r in rows if not r.on_screen),
                        key=lambda r: (-r.last_frame, r.id))
        return (on_screen + others)[:limit]

    def _newest_first(self, limit: int, on_screen_at: int) -> list[tuple[int, _Track]]:
        """The most recently seen tracks: all seen on ``on_screen_at``, then up to
        ``limit`` in all, plus those last seen on the same frame as the last one taken
        (so that cutting the sorted rows is the same whatever order they came in; lock
        held)."""
        chosen: list[tuple[int, _Track]] = []
        for track_id, track in reversed(self._tracks.items()):
            if len(chosen) >= limit and track.last_frame != on_screen_at and (
                    not chosen or track.last_frame != chosen[-1][1].last_frame):
                break
            chosen.append((track_id, track))
        return chosen

    def _seen_by(self, frame: int, limit: int) -> list[tuple[int, _Track]]:
        """The tracks to list for an older ``frame``: all seen on it, then up to
        ``limit`` in all of those seen before it, most recently first (lock held).  One
        cheap pass over the tracks: rows are made only for the chosen ones."""
        on_screen, others = [], []
        for track_id, track in self._tracks.items():
            if track.first_frame > frame:
                continue
            last = track.last_frame if track.last_frame <= frame else track.last_seen(frame)
            if last == frame:
                on_screen.append((track_id, track))
            else:
                others.append((track.first_frame if last is None else last, -track_id,
                               track_id, track))
        recent = heapq.nlargest(max(0, limit - len(on_screen)), others,
                                key=lambda entry: entry[:2])
        return on_screen + [(track_id, track) for _, _, track_id, track in recent]

    def trails(self, frame: int) -> dict[int, list[tuple[float, float]]]:
        """ID -> the feet points (image pixels, oldest first) of the tracks on screen
        at ``frame``, on frames up to ``frame``: the trails as they were then.  A track
        whose trail window no longer reaches back to ``frame`` has none."""
        trails: dict[int, list[tuple[float, float]]] = {}
        with self._lock:
            newest = self._newest
            if newest is None:
                return trails
            tracks = self._newest_first(0, frame) if frame >= newest else \
                self._tracks.items()
            for track_id, track in tracks:
                trail = track.trail
                if trail[0][0] <= frame <= trail[-1][0]:
                    points = [(x, y) for f, x, y, _ in trail if f <= frame]
                    if any(f == frame for f, _, _, _ in trail):
                        trails[track_id] = points
        return trails
