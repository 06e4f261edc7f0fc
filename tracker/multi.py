"""Multi-object tracking by detection: strong identities, visual trackers between detections.

Every track has a constant-velocity Kalman filter (:mod:`objecttracker.tracker.kalman`) and a visual
single-object tracker (``Tracker.Type``) that carries its box through the frames the
detector does not see.  The visual tracker starts lazily, from the detection frame, when
the first frame without detections needs it: frames passed in are kept by reference
and must not be modified afterwards (draw overlays on copies).

On a frame with detections (ByteTrack's two passes):

1. detections scoring at least ``high_score`` are assigned to all tracks by optimal
   assignment (``scipy.optimize.linear_sum_assignment``) on IoU with each track's
   current box, gated at ``iou_threshold`` (pairs under the gate are dropped after
   the optimum, not kept out of it: see :func:`match`); with ``iou_buffer`` > 0 both boxes are
   first grown by that fraction of their size on each side (buffered IoU), so a
   track still matches a detection several frames on; with ``appearance_weight`` > 0
   each pair's IoU is lowered by that weight × (1 − the colour similarity of detection
   and track, :mod:`objecttracker.tracker.appearance`), in every pass, so that where
   two people cross each keeps the detection that looks like it;
2. with ``reid_similarity`` > 0, tracks the detector has lost for a while are
   *re-identified*: given the high-score detections still unmatched where their motion
   can have taken them and that look like them (:func:`reidentify`);
3. the lower-scoring detections are assigned to the confirmed tracks left over,
   gated at ``low_iou_threshold``;
4. a matched track takes the detection's box, score and class, corrects its Kalman
   filter and re-initialises its visual tracker there;
5. an unmatched high-score detection starts a *tentative* track; a tentative track
   missed once is removed;
6. an unmatched confirmed track becomes *lost*: it keeps predicting (not shown) and
   is recovered, with its ID, by a later detection.

A tentative track is confirmed after ``min_hits`` detections (at once on the first
detection frame of a run, and on a detection the user asked for: ``update(...,
confirm_new=True)``).  On frames without detections each shown track follows its
visual tracker; when that fails (confidence below threshold) the track falls back to
its Kalman prediction until the next detection.  ``kind="NONE"`` uses the motion model
alone.  Visual trackers of different tracks are updated on a thread pool of
``workers`` threads (OpenCV and dlib release the GIL).

A track ends once neither the detector nor its visual tracker has placed it for more
than ``max_age`` frames in a row (``_Track.frames_unseen``: reset by a matched
detection and by every successful visual-tracker update).  A track its visual tracker
keeps following lives on without detections (detection switched off in the GUI); one
the detector missed on a key frame (lost, its visual tracker dropped) or whose visual
tracker failed ends ``max_age`` frames later unless a detection finds it again.  The
frames since the last *detection* (``frames_since_detection``) still decay the score
and tell :attr:`MultiObjectTracker.detected` which tracks a detection placed.

A track whose box is wholly outside the frame on a frame without detections (carried
out by its motion model) is *lost* there, as one a key frame missed: not shown or
written, its visual tracker dropped, unseen from then on, so it ends ``max_age`` frames
later unless a detection finds it again (a tentative one is removed at once).  A box
partly inside stays as it is (people leaving are annotated so).  A confirmed track is
not removed at once: every track takes part in the assignment's optimum (:func:`match`)
and in re-identification, so removing it changes which detections the others get
(PETS09-S2L1, adaptive scheduler: IDF1 81.6 % with the track lost, 76.2 % removed).

:meth:`MultiObjectTracker.reconfigure` changes the settings between frames and keeps the
tracks (a visual tracker of a new kind starts on the next frame, at the track's box).

IDs start at 1 for each :class:`MultiObjectTracker` and are never reused.
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields, replace
from enum import Enum
from typing import Any, Callable, NamedTuple

import numpy as np

from objecttracker.core.errors import UserError, shown
from objecttracker.core.types import Box, Detection, TrackedObject
from objecttracker.network.base import finite_detection
from objecttracker.network.profiles import GENERIC
from objecttracker.tracker import appearance
from objecttracker.tracker.geometry import buffered, iou_matrix
from objecttracker.tracker.kalman import BoxKalman
from objecttracker.tracker.single import (TRACKER_TYPES, TrackerUpdate, VisualTracker,
                                          create_visual_tracker, validate_tracker)

VisualFactory = Callable[..., VisualTracker]  # (lib, kind, *, psr_threshold) -> tracker
MOTION_ONLY = "NONE"
_VISUAL_NOISE = 2.0  # a visual tracker's box counts as a measurement 2x noisier than a detection
#: A visual tracker still following its target with a confidence under this is about
#: to lose it (dlib: a peak-to-side-lobe ratio under 1.5x its threshold; OpenCV's
#: trackers report only 1 or 0).
WEAK_CONFIDENCE = 0.6
#: A track's appearance is this much its past and the rest its latest lone detection.
APPEARANCE_MEMORY = 0.9
ISOLATION_IOU = 0.1  # a detection overlapping another this much does not update looks
#: Re-identification gates (:func:`reidentify`): Mahalanobis distance of the centre
#: (chi-square 95 % for two degrees of freedom is 2.45), distance from the last detected
#: centre in heights, and the largest change of height (ratio).
REID_GATE = 2.45
REID_STILL = 0.5
REID_SIZE = 1.3
#: A re-identification needs the track to resemble the detection by this much more than
#: any other lost track does.
REID_MARGIN = 0.05
REID_EDGE = 0.02  # of the frame's longer side: a box this close to an edge is leaving


class TrackState(str, Enum):
    TENTATIVE = "tentative"
    CONFIRMED = "confirmed"
    LOST = "lost"


class TrackMotion(NamedTuple):
    """Where a track is and where it is heading: what a scheduler plans from
    (:meth:`MultiObjectTracker.motion`)."""

    x: float
    y: float
    w: float
    h: float
    vx: float  # centre motion, pixels per frame (the Kalman filter's estimate)
    vy: float
    position_std: float  # the filter's uncertainty of the centre, px
    velocity_std: float  # and of its motion, px per frame
    acceleration: float  # change of its velocity between its last two detections, px/frame²
    hits: int  # detections that placed it
    confirmed: bool  # shown (False: tentative, waiting for Tracker.MinHits)


@dataclass
class _Track:
    id: int
    box: Box
    score: float
    class_id: int
    label: str
    kalman: BoxKalman
    state: TrackState = TrackState.TENTATIVE
    hits: int = 1
    frames_since_detection: int = 0  # frames since a detection placed it (score decay)
    # Frames since a detection or a successful visual-tracker update placed it: the
    # track is removed once this exceeds max_age.
    frames_unseen: int = 0
    # The velocity a detection last left it with, and the change per frame from the one
    # before (the constant-velocity model's blind spot).
    detected_velocity: tuple[float, float] | None = None
    acceleration: float = 0.0
    descriptor: np.ndarray | None = field(default=None, repr=False)  # appearance cue
    observed: Box = (0.0, 0.0, 0.0, 0.0)  # the box a detection last placed it at
    visual: VisualTracker | None = field(default=None, repr=False)
    # (frame, box) the visual tracker starts from, once a frame without detections
    # needs it: with a detection on every frame no visual tracker is ever built.
    seed: tuple[np.ndarray, Box] | None = field(default=None, repr=False)
    # The visual-tracker kind changed (reconfigure): start one of the new kind on the
    # next frame without detections, at the track's predicted box there.
    reseed: bool = False

    def as_object(self, score_decay: float) -> TrackedObject:
        score = self.score * score_decay ** self.frames_since_detection
        return TrackedObject(self.id, self.box, score, self.class_id, self.label)


def match(tracks: list[Box], detections: list[Box], min_iou: float,
          buffer: float = 0.0, similar: np.ndarray | None = None,
          weight: float = 0.0) -> tuple[list[tuple[int, int]], list[int], list[int]]:
    """Optimal one-to-one assignment on IoU, pairs below ``min_iou`` refused.

    ``buffer`` > 0 compares the boxes grown by that fraction of their size on each
    side (:func:`objecttracker.tracker.geometry.buffered`). Returns ``(pairs of (track, detection)
    indices, unmatched tracks, unmatched detections)``.  Either side may be empty.
    """
    if not tracks or not detections:
        return [], list(range(len(tracks))), list(range(len(detections)))
    overlap = iou_matrix(buffered(np.array(tracks), buffer),
                         buffered(np.array(detections), buffer))
    allowed = overlap >= min_iou
    score = overlap if similar is None else overlap - weight * (1.0 - similar)
    # Every pair takes part in the optimum with its own score and the refused ones are
    # dropped after it, as SORT does. Keeping refused pairs out of the optimum (a huge
    # negative score) maximises the number of pairs first: it trades one good pair for
    # two poor ones, and where people meet that is an identity switch.
    # Imported on first use, on the tracker thread: scipy.optimize takes ~0.4 s to
    # import, half of a headless run's start-up, which then overlaps the first detection.
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(score, maximize=True)
    pairs = [(int(r), int(c)) for r, c in zip(rows, cols) if allowed[r, c]]
    matched_t = {r for r, _ in pairs}
    matched_d = {c for _, c in pairs}
    return (pairs, [i for i in range(len(tracks)) if i not in matched_t],
            [j for j in range(len(detections)) if j not in matched_d])


MAX_GAP = 1_000_000  # frames a track may go unseen (the schema's other gap keys share it)
MAX_THREADS = 64  # visual-tracker workers (and onnxruntime threads: 300 made it crash)


class TrackerSettingsError(UserError, ValueError):
    """A :class:`TrackerSettings` value out of its range or choices: a ``ValueError`` to
    a library user, a one-line :class:`UserError` to the command line."""


@dataclass(frozen=True)
class Bound:
    """The valid values of one numeric setting: ``low`` to ``high`` (``low`` itself
    excluded with ``open_low``), whole numbers only with ``integer``.

    The one statement of a ``Tracker.*`` range: :class:`TrackerSettings` checks its
    fields against these, and the config schema's checks and messages are made from the
    same ones (:func:`tracker_bound`)."""

    low: float
    high: float
    open_low: bool = False
    integer: bool = False

    def holds(self, value: Any) -> bool:
        """Whether ``value`` is a finite number (an integer where asked) in range;
        ``bool`` is never a number here."""
        kind = numbers.Integral if self.integer else numbers.Real
        if isinstance(value, bool) or not isinstance(value, kind):
            return False
        if not self.integer and not math.isfinite(value):
            return False
        return (value > self.low if self.open_low else value >= self.low) \
            and value <= self.high

    @property
    def expect(self) -> str:
        """What :meth:`holds` wants, for an error message ("a number in (0, 1]")."""
        if self.integer:
            return f"an integer >= {self.low} and <= {self.high}"
        return f"a number in {'(' if self.open_low else '['}{self.low:g}, {self.high:g}]"


def _bounded(default: float, bound: Bound) -> Any:
    """A :class:`TrackerSettings` field with its default and its :class:`Bound`."""
    return field(default=default, metadata={"bound": bound})


@dataclass(frozen=True)
class TrackerSettings:
    """How a :class:`MultiObjectTracker` tracks: the ``Tracker.*`` keys it reads, whose
    defaults in the config's schema are these (so the library and a run track alike).
    ``high_score`` is the generic one; a run resolves ``auto`` per model
    (:mod:`objecttracker.network.profiles`).

    Every field is checked when the settings are made (``Tracker(max_age=-5)`` raises
    :class:`TrackerSettingsError`, a ``ValueError``, naming the field and its range): the
    numbers against the :class:`Bound` in their field's metadata, ``lib`` and ``kind``
    against the visual trackers there are (or ``NONE``, the motion model alone)."""

    lib: str = "opencv"
    kind: str = "MEDIANFLOW"
    iou_threshold: float = _bounded(0.2, Bound(0, 1, open_low=True))
    low_iou_threshold: float = _bounded(0.5, Bound(0, 1, open_low=True))
    iou_buffer: float = _bounded(0.5, Bound(0, 2))
    high_score: float = _bounded(GENERIC.high_score, Bound(0, 1, open_low=True))
    min_hits: int = _bounded(2, Bound(1, 1000, integer=True))
    max_age: int = _bounded(30, Bound(0, MAX_GAP, integer=True))
    psr_threshold: float = _bounded(7.0, Bound(0, 1000, open_low=True))
    score_decay: float = _bounded(0.95, Bound(0, 1, open_low=True))
    workers: int = _bounded(1, Bound(1, MAX_THREADS, integer=True))
    appearance_weight: float = _bounded(1.0, Bound(0, 10))
    reid_similarity: float = _bounded(0.8, Bound(0, 1))

    def __post_init__(self) -> None:
        """Refuse a value out of range or an unknown tracker at once, with the field's
        name (``replace`` and ``Tracker(**changes)`` come through here too)."""
        for name in ("lib", "kind"):
            if not isinstance(getattr(self, name), str):
                raise TrackerSettingsError(f"tracker setting '{name}' must be a str, got "
                                           f"{type(getattr(self, name)).__name__}")
        if self.lib.strip().lower() not in TRACKER_TYPES:
            raise TrackerSettingsError(f"tracker setting 'lib' must be one of "
                                       f"{', '.join(TRACKER_TYPES)}, got {shown(self.lib)}")
        if self.kind.strip().upper() != MOTION_ONLY:
            try:
                validate_tracker(self.lib, self.kind)
            except UserError as exc:
                raise TrackerSettingsError(f"tracker setting 'kind': {exc} (or {MOTION_ONLY}: "
                                           "the motion model alone)") from None
        for item in fields(self):
            bound = item.metadata.get("bound")
            value = getattr(self, item.name)
            if bound is not None and not bound.holds(value):
                raise TrackerSettingsError(f"tracker setting '{item.name}' must be "
                                           f"{bound.expect}, got {shown(value)}")


def tracker_bound(name: str) -> Bound:
    """The :class:`Bound` of :class:`TrackerSettings` field ``name`` (``max_age``)."""
    return next(item.metadata["bound"] for item in fields(TrackerSettings)
                if item.name == name)


def checked_frame(frame: Any, call: str) -> np.ndarray | None:
    """``frame`` if it is an image array (or ``None``: the motion model needs no
    pixels); else a ``TypeError`` naming ``call``'s argument."""
    if frame is None or (isinstance(frame, np.ndarray) and frame.ndim in (2, 3)):
        return frame
    what = f"ndarray of {frame.ndim} dimensions" if isinstance(frame, np.ndarray) \
        else type(frame).__name__
    raise TypeError(f"{call}: frame must be an image (numpy array, H x W x 3 BGR) or None, "
                    f"got {what}")


def checked_detections(detections: Any, call: str) -> list[Detection]:
    """The library boundary of :meth:`MultiObjectTracker.update`: ``detections`` as a list
    of :class:`Detection` whose box is 4 numbers, ``score`` a number, ``class_id`` an
    integer and ``label`` a str.

    Wrong types are a ``TypeError`` naming the argument and what it must be (not an
    ``AttributeError`` from deep inside).  A box given as a list or an array of 4 numbers
    becomes a tuple of floats.  A detection with a non-finite box or score is dropped, as the
    pipeline's sanitising (:func:`objecttracker.network.base.sanitize_detections`) drops
    it: no NaN reaches a track.
    """
    if isinstance(detections, (str, bytes, Mapping, np.ndarray, Detection)) \
            or not isinstance(detections, Iterable):
        raise TypeError(f"{call}: detections must be a list of Detection, got "
                        f"{type(detections).__name__}")
    checked: list[Detection] = []
    for index, det in enumerate(detections):
        where = f"{call}: detections[{index}]"
        if not isinstance(det, Detection):
            raise TypeError(f"{where} must be a Detection(box, score, class_id, label), got "
                            f"{type(det).__name__} {shown(det)}")
        box = det.box
        if isinstance(box, (str, bytes, Mapping)) or not isinstance(box, Iterable) \
                or len(box := tuple(box)) != 4 or not all(_is_number(v) for v in box):
            raise TypeError(f"{where}.box must be (x, y, w, h), 4 numbers, got "
                            f"{type(det.box).__name__} {shown(det.box)}")
        if not _is_number(det.score):
            raise TypeError(f"{where}.score must be a number, got "
                            f"{type(det.score).__name__} {shown(det.score)}")
        if isinstance(det.class_id, bool) or not isinstance(det.class_id, numbers.Integral):
            raise TypeError(f"{where}.class_id must be an int, got "
                            f"{type(det.class_id).__name__} {shown(det.class_id)}")
        if not isinstance(det.label, str):
            raise TypeError(f"{where}.label must be a str, got "
                            f"{type(det.label).__name__} {shown(det.label)}")
        if type(det.box) is not tuple:  # a list or an array: the tuple of floats a Box is
            det = Detection(tuple(float(v) for v in box), det.score, det.class_id, det.label)
        if finite_detection(det):
            checked.append(det)
    return checked


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _kind(settings: TrackerSettings) -> str:
    """The visual-tracker kind to build, :data:`MOTION_ONLY` for any spelling of it."""
    return MOTION_ONLY if settings.kind.strip().upper() == MOTION_ONLY else settings.kind


def _visual_config(settings: TrackerSettings) -> tuple[str, str, float | None]:
    """What a visual tracker is built from, normalised (``kcf`` is ``KCF``): the
    visual trackers are rebuilt when it changes."""
    if _kind(settings) == MOTION_ONLY:
        return settings.lib.strip().lower(), MOTION_ONLY, None
    lib, kind = validate_tracker(settings.lib, settings.kind)
    return lib, kind, settings.psr_threshold if lib == "dlib" else None


def _visual_pool(workers: int) -> ThreadPoolExecutor | None:
    """The pool updating different tracks' visual trackers (none for one worker)."""
    return ThreadPoolExecutor(workers, thread_name_prefix="visual") if workers > 1 else None


def _off_screen(box: Box, frame: np.ndarray | None) -> bool:
    """Whether ``box`` has no pixel in ``frame`` (never, without a frame: motion only
    tracks boxes without pixels and knows no frame size)."""
    if frame is None:
        return False
    height, width = frame.shape[:2]
    x, y, w, h = box
    return x >= width or y >= height or x + w <= 0 or y + h <= 0


class MultiObjectTracker:
    """Keeps identities across frames; owned by the tracker thread alone."""

    def __init__(self, settings: TrackerSettings | None = None, *,
                 visual_factory: VisualFactory | None = None, **changes: Any) -> None:
        """``settings`` (default :class:`TrackerSettings`, the config's defaults) with
        ``changes`` (its field names: ``Tracker(kind="MOSSE", iou_buffer=0.5)``)."""
        settings = replace(settings or TrackerSettings(), **changes)
        self.settings = settings
        self.lib = settings.lib
        self.kind = _kind(settings)
        self._visual_factory = visual_factory or create_visual_tracker
        self._tracks: list[_Track] = []
        self._ids = itertools.count(1)
        self._first_detections = True
        self.lost_in_last_frame = 0  # shown tracks whose visual tracker failed last frame
        self.weak_in_last_frame = 0  # shown tracks followed with confidence under WEAK
        self._pool = _visual_pool(settings.workers)

    def close(self) -> None:
        """Stop the visual-tracker pool."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def reconfigure(self, settings: TrackerSettings) -> None:
        """Track with ``settings`` from the next frame on, keeping every track: its ID,
        Kalman state, appearance and lifetime counters (the GUI changes settings
        mid-run; the ID counter goes on, so new tracks get new IDs).

        Thresholds, ``max_age``, ``min_hits`` and the like apply from the next frame.  A
        new visual tracker (``lib``, ``kind``, or dlib's ``psr_threshold``) drops the
        old visual trackers: each track that had one (from ``NONE``: each track not
        lost) starts one of the new kind on the next frame without detections, at its
        box there after the Kalman prediction, so it is followed on without a detection;
        a detection frame seeds them as usual.  A new ``workers`` replaces the thread
        pool.  Call it between frames, from the thread that owns the tracker.
        """
        if not isinstance(settings, TrackerSettings):
            raise TypeError(f"Tracker.reconfigure: settings must be TrackerSettings, got "
                            f"{type(settings).__name__}")
        old = self.settings
        from_motion_only = self.kind == MOTION_ONLY
        self.settings, self.lib, self.kind = settings, settings.lib, _kind(settings)
        if settings.workers != old.workers:
            self.close()  # idle between frames: shutting down waits for nothing
            self._pool = _visual_pool(settings.workers)
        if _visual_config(settings) == _visual_config(old):
            return
        for track in self._tracks:
            had = track.visual is not None or track.reseed or (
                from_motion_only and track.state is not TrackState.LOST)
            # A pending seed starts the new kind from its detection frame by itself.
            track.visual, track.reseed = None, had and track.seed is None

    def __enter__(self) -> MultiObjectTracker:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def reset(self) -> None:
        """Forget every track, as for a new video: IDs start again at 1."""
        self._tracks = []
        self._ids = itertools.count(1)
        self._first_detections = True
        self.lost_in_last_frame = self.weak_in_last_frame = 0

    @property
    def followed_visually(self) -> int:
        """How many tracks a visual tracker is following now."""
        return sum(1 for t in self._tracks if t.visual is not None)

    @property
    def tracks(self) -> list[TrackedObject]:
        """The objects to show: confirmed tracks that are not lost."""
        return [t.as_object(self.settings.score_decay) for t in self._tracks
                if t.state is TrackState.CONFIRMED]

    @property
    def detected(self) -> list[TrackedObject]:
        """Every track a detection placed on the last frame, tentative ones included
        (what a look-ahead needs to fill in a track that is shown only later)."""
        return [t.as_object(self.settings.score_decay) for t in self._tracks
                if t.frames_since_detection == 0 and t.state is not TrackState.LOST]

    def motion(self) -> list[TrackMotion]:
        """Every track that is not lost, tentative ones included, with its velocity."""
        return [TrackMotion(*t.box, *t.kalman.velocity, *t.kalman.spread, t.acceleration,
                            t.hits, t.state is TrackState.CONFIRMED)
                for t in self._tracks if t.state is not TrackState.LOST]

    # -- detection frames ------------------------------------------------------------
    def update(self, frame: np.ndarray, detections: list[Detection], *,
               confirm_new: bool = False) -> list[TrackedObject]:
        """Fold a frame's detections into the tracks; return the frame's objects.

        ``confirm_new``: the detection was asked for (the GUI's *Run now*), so every
        track it places is shown on this frame: new tracks start confirmed and
        tentative ones it matches are confirmed (``min_hits`` does not apply).

        ``frame``: the BGR image (``None`` with ``kind="NONE"``); ``detections``: a list
        of :class:`Detection`.  Wrong types raise ``TypeError``; a detection with a
        non-finite box or score is dropped (:func:`checked_detections`).
        """
        frame = checked_frame(frame, "Tracker.update")
        detections = checked_detections(detections, "Tracker.update")
        for track in self._tracks:
            track.box = track.kalman.predict()
            track.frames_since_detection += 1
            track.frames_unseen += 1
        high = [d for d in detections if d.score >= self.settings.high_score]
        low = [d for d in detections if d.score < self.settings.high_score]
        cue = self._appearance(frame, high + low)
        looks = {id(d): cue[i] for i, d in enumerate(high + low)} if cue is not None else {}
        matched, new = self._associate(frame, high, low, looks if cue is not None else None)
        if cue is not None:
            self._learn_looks(matched, high + low, looks)
        refreshed = {id(t) for t, _ in matched}
        for track, det in matched:
            self._refresh(track, frame, det, confirm_new)
        kept: list[_Track] = []
        for track in self._tracks:
            if id(track) not in refreshed:
                if track.state is TrackState.TENTATIVE \
                        or track.frames_unseen > self.settings.max_age:
                    continue
                track.state, track.visual, track.seed = TrackState.LOST, None, None
                track.reseed = False
            kept.append(track)
        for j in new:
            kept.append(self._start(frame, high[j], confirm_new, looks.get(id(high[j]))))
        self._tracks = kept
        self._first_detections = False
        self.lost_in_last_frame = self.weak_in_last_frame = 0
        return self.tracks

    def _associate(self, frame: np.ndarray, high: list[Detection], low: list[Detection],
                   looks: dict[int, np.ndarray] | None
                   ) -> tuple[list[tuple[_Track, Detection]], list[int]]:
        """Steps 1-3 of the module docstring: the (track, detection) pairs, and the
        indices into ``high`` of the detections that start new tracks.  ``looks``: each
        detection's descriptor by ``id`` (``None``: no appearance cue)."""
        blank = np.zeros(appearance.DESCRIPTOR_SIZE, np.float32)

        def similar(tracks: list[_Track], dets: list[Detection]) -> np.ndarray | None:
            if looks is None or not tracks or not dets:
                return None
            known = np.array([t.descriptor if t.descriptor is not None else blank
                              for t in tracks])
            sim = appearance.similarity(known, np.array([looks[id(d)] for d in dets]))
            sim[[t.descriptor is None for t in tracks]] = 1.0  # nothing to compare yet
            return sim

        def assign(tracks: list[_Track], dets: list[Detection], min_iou: float,
                   buffer: float = 0.0) -> tuple[list[tuple[int, int]], list[int], list[int]]:
            return match([t.box for t in tracks], [d.box for d in dets], min_iou, buffer,
                         similar(tracks, dets), self.settings.appearance_weight)

        pairs, left, new = assign(self._tracks, high, self.settings.iou_threshold)
        matched = [(self._tracks[t], high[d]) for t, d in pairs]
        remaining = [self._tracks[i] for i in left]
        if self.settings.iou_buffer > 0 and remaining and new:
            # What plain IoU left apart, buffered IoU may still pair (C-BIoU's cascade).
            far = [high[j] for j in new]
            pairs_far, left_far, new_far = assign(remaining, far, self.settings.iou_threshold,
                                                  self.settings.iou_buffer)
            matched += [(remaining[t], far[d]) for t, d in pairs_far]
            new = [new[j] for j in new_far]
            remaining = [remaining[i] for i in left_far]
        if self.settings.reid_similarity > 0 and looks is not None and remaining and new:
            unplaced = [high[j] for j in new]
            found = reidentify(remaining, unplaced, [looks[id(d)] for d in unplaced],
                               self.settings.reid_similarity, frame.shape[1], frame.shape[0])
            matched += [(remaining[t], unplaced[d]) for t, d in found]
            taken_t, taken_d = {t for t, _ in found}, {d for _, d in found}
            remaining = [t for i, t in enumerate(remaining) if i not in taken_t]
            new = [j for k, j in enumerate(new) if k not in taken_d]
        candidates = [t for t in remaining if t.state is TrackState.CONFIRMED]
        pairs_low, _, _ = assign(candidates, low, self.settings.low_iou_threshold)
        matched += [(candidates[t], low[d]) for t, d in pairs_low]
        return matched, new

    @staticmethod
    def _learn_looks(matched: list[tuple[_Track, Detection]], detections: list[Detection],
                     looks: dict[int, np.ndarray]) -> None:
        """A matched track's appearance moves towards its detection's, from detections
        standing alone only (overlapping boxes mix two people's colours)."""
        alone = {id(d) for d, single in zip(detections, _isolated([d.box for d in detections]))
                 if single}
        for track, det in matched:
            if id(det) in alone:
                look = looks[id(det)]
                track.descriptor = look if track.descriptor is None else \
                    APPEARANCE_MEMORY * track.descriptor + (1 - APPEARANCE_MEMORY) * look

    def _start(self, frame: np.ndarray, det: Detection, confirm: bool = False,
               look: np.ndarray | None = None) -> _Track:
        track = _Track(next(self._ids), det.box, det.score, det.class_id, det.label,
                       BoxKalman(det.box), descriptor=look, observed=det.box)
        if confirm or self._first_detections or self.settings.min_hits <= 1:
            track.state = TrackState.CONFIRMED
        track.seed = (frame, det.box)
        return track

    def _refresh(self, track: _Track, frame: np.ndarray, det: Detection,
                 confirm: bool = False) -> None:
        track.kalman.correct(det.box)
        velocity = track.kalman.velocity
        if track.detected_velocity is not None:
            change = np.hypot(velocity[0] - track.detected_velocity[0],
                              velocity[1] - track.detected_velocity[1])
            track.acceleration = float(change) / max(track.frames_since_detection, 1)
        track.detected_velocity = velocity
        track.box, track.score, track.observed = det.box, det.score, det.box
        track.class_id, track.label = det.class_id, det.label
        track.frames_since_detection = track.frames_unseen = 0
        track.hits += 1
        if confirm or track.state is TrackState.LOST or track.hits >= self.settings.min_hits:
            track.state = TrackState.CONFIRMED
        track.visual, track.seed, track.reseed = None, (frame, det.box), False

    def _appearance(self, frame: np.ndarray | None,
                    detections: list[Detection]) -> np.ndarray | None:
        """The detections' colour descriptors; ``None`` where the cue is off or there
        are no pixels (the motion model alone tracks boxes without frames)."""
        cue_off = self.settings.appearance_weight <= 0 and self.settings.reid_similarity <= 0
        if cue_off or not detections or frame is None:
            return None
        return appearance.describe(frame, [d.box for d in detections])

    def _new_visual(self, frame: np.ndarray, box: Box) -> VisualTracker | None:
        if self.kind == MOTION_ONLY:
            return None
        try:
            visual = self._visual_factory(self.lib, self.kind,
                                          psr_threshold=self.settings.psr_threshold)
            visual.init(frame, box)
        except Exception:  # noqa: BLE001 - no area in the frame, or a library error:
            return None    # the motion model carries the track
        return visual

    # -- frames between detections ---------------------------------------------------
    def track(self, frame: np.ndarray) -> list[TrackedObject]:
        """Carry every track through a frame without detections.

        A track its visual tracker follows on this frame counts as seen; one that
        nothing has placed for more than ``max_age`` frames is removed.  One whose box
        ends up wholly outside the frame is lost (see the module docstring).
        """
        frame = checked_frame(frame, "Tracker.track")
        alive: list[_Track] = []
        for track in self._tracks:
            track.frames_since_detection += 1
            track.frames_unseen += 1
            if track.frames_unseen > self.settings.max_age:
                continue
            track.box = track.kalman.predict()
            alive.append(track)
        followed = self._start_visuals(frame, alive)
        if self._pool is not None and len(followed) > 1:
            updates = list(self._pool.map(lambda t: _safe_update(t.visual, frame), followed))
        else:
            updates = [_safe_update(t.visual, frame) for t in followed]
        self.lost_in_last_frame = sum(
            1 for t, r in zip(followed, updates)
            if t.state is TrackState.CONFIRMED and (r is None or not r.ok))
        self.weak_in_last_frame = sum(
            1 for t, r in zip(followed, updates) if t.state is TrackState.CONFIRMED
            and r is not None and r.ok and r.confidence < WEAK_CONFIDENCE)
        for track, result in zip(followed, updates):
            if result is not None and result.ok and not _off_screen(result.box, frame):
                track.kalman.correct(result.box, _VISUAL_NOISE)
                track.box = result.box
                track.frames_unseen = 0  # the visual tracker still holds it
            else:  # the visual tracker lost it: the motion model bridges to the next detection
                track.visual = None
        kept: list[_Track] = []
        for track in alive:
            if _off_screen(track.box, frame):  # out of the picture: not shown
                if track.state is TrackState.TENTATIVE:
                    continue  # missed, as a tentative track a key frame misses: removed
                track.state, track.visual = TrackState.LOST, None
            kept.append(track)
        self._tracks = kept
        return self.tracks

    def _start_visuals(self, frame: np.ndarray | None, tracks: list[_Track]) -> list[_Track]:
        """Start the visual trackers this frame needs; return the tracks to update.

        A seeded track starts from its detection frame and is updated on this one; a
        track reseeded by :meth:`reconfigure` starts on this frame at its predicted box,
        which is all this frame can tell it, so its first update is on the next."""
        started: set[int] = set()
        for track in tracks:
            if track.seed is not None:
                track.visual = self._new_visual(*track.seed)
            elif track.reseed:
                track.visual = self._new_visual(frame, track.box)
                started.add(id(track))
            track.seed, track.reseed = None, False
        return [t for t in tracks if t.visual is not None and id(t) not in started]


def reidentify(tracks: list[_Track], detections: list[Detection], looks: list[np.ndarray],
               min_similarity: float, width: int, height: int) -> list[tuple[int, int]]:
    """Re-identification: tracks the detector lost, given back to detections that
    nothing else took; ``(track, detection)`` index pairs.

    A track the detector lost (hidden behind others, missed) keeps predicting for up to
    ``max_age`` frames, but after a few frames its predicted box no longer overlaps
    where the person reappears.  A pair is allowed when

    * the detection's centre lies where the track can be: within :data:`REID_GATE`
      standard deviations of the Kalman filter's position, whose uncertainty grows with
      every frame it predicted, or within :data:`REID_STILL` of its height from where
      it was last detected (OC-SORT's lesson: a hidden person may have stopped);
    * its height is within a factor :data:`REID_SIZE` of the last detected one;
    * it looks the same: colour similarity at least ``min_similarity``, and at least
      :data:`REID_MARGIN` more than to any other track that could be there, so that of
      two similar people passing close neither takes the other's ID.

    A track last detected at the frame's edge (within :data:`REID_EDGE` of its side)
    has left the view rather than been hidden: whoever enters there next is someone
    else.  The allowed pairs are then assigned by similarity.
    """
    margin = REID_EDGE * max(width, height)
    candidates = [i for i, t in enumerate(tracks)
                  if t.frames_since_detection > 1 and t.descriptor is not None
                  and not _at_edge(t.observed, width, height, margin)]
    if not candidates or not detections:
        return []
    boxes = np.array([d.box for d in detections], np.float64)
    centres = boxes[:, :2] + boxes[:, 2:] / 2.0
    near = np.zeros((len(candidates), len(detections)), bool)
    for row, index in enumerate(candidates):
        track = tracks[index]
        mean, spread = track.kalman.position
        x, y, w, h = track.observed
        moved = np.linalg.norm((centres - mean) / spread, axis=1) <= REID_GATE
        still = np.hypot(*(centres - (x + w / 2.0, y + h / 2.0)).T) <= REID_STILL * h
        ratio = boxes[:, 3] / max(h, 1.0)
        near[row] = (moved | still) & (ratio >= 1.0 / REID_SIZE) & (ratio <= REID_SIZE)
    if not near.any():
        return []
    sim = appearance.similarity(np.array([tracks[i].descriptor for i in candidates]),
                                np.array(looks))
    plausible = np.where(near, sim, -1.0)
    ordered = np.sort(plausible, axis=0)
    runner_up = ordered[-2] if len(candidates) > 1 else np.full(len(detections), -1.0)
    allowed = near & (sim >= min_similarity) & (sim >= ordered[-1]) \
        & (sim - runner_up >= REID_MARGIN)
    if not allowed.any():
        return []
    from scipy.optimize import linear_sum_assignment

    rows, cols = linear_sum_assignment(np.where(allowed, sim, 0.0), maximize=True)
    return [(candidates[r], int(c)) for r, c in zip(rows, cols) if allowed[r, c]]


def _at_edge(box: Box, width: int, height: int, margin: float) -> bool:
    x, y, w, h = box
    return x <= margin or y <= margin or x + w >= width - margin or y + h >= height - margin


def _isolated(boxes: list[Box]) -> list[bool]:
    """Which boxes overlap no other (their pixels are one object's: a true look)."""
    if len(boxes) < 2:
        return [True] * len(boxes)
    overlap = iou_matrix(np.array(boxes), np.array(boxes))
    np.fill_diagonal(overlap, 0.0)
    return list(overlap.max(axis=1) < ISOLATION_IOU)


def _safe_update(visual: VisualTracker, frame: np.ndarray) -> TrackerUpdate | None:
    """One visual-tracker step; an exception counts as a lost target (``None``)."""
    try:
        return visual.update(frame)
    except Exception:  # noqa: BLE001 - that track falls back to its motion model
        return None
