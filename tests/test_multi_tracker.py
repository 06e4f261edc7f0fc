"""Tests for tracker.multi: track lifecycle, association and visual bridging.

Everything runs on synthetic but realistic scenes: textured random-noise patches
(one per object, 48x96 px, like a pedestrian) moving at constant velocity over a
static grey-noise 480x640 background.  Detections are the true boxes with +-1 px
jitter, so association is exercised as on a real detector's output.

``kind="NONE"`` (motion only) is used where only the lifecycle logic matters;
MEDIANFLOW / KCF / MOSSE where the visual tracker carries the box between detections.
MOSSE, the pipeline's bridging tracker, is also measured on the real TUD-Campus frames
(``test_mosse_bridges_real_pedestrians_between_detections``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from objecttracker.core.types import Detection
from objecttracker.tracker.geometry import iou
from objecttracker.tracker.multi import MultiObjectTracker, TrackerSettings, match
from objecttracker.tracker.single import VisualTracker, create_visual_tracker
from objecttracker.core.types import TrackedObject
from objecttracker.core.types import Box


HEIGHT, WIDTH = 480, 640
PATCH_W, PATCH_H = 48, 96


# --------------------------------------------------------------------------- scene


@dataclass
class Obj:
    """One synthetic object: starts at (x, y) on frame ``start``, moves (vx, vy) px/frame."""

    x: float
    y: float
    vx: float
    vy: float
    start: int = 0
    end: int = 10**9  # last frame it is in the scene (inclusive)
    seed: int = 0

    def box(self, frame: int) -> Box:
        k = frame - self.start
        return (float(round(self.x + self.vx * k)), float(round(self.y + self.vy * k)),
                float(PATCH_W), float(PATCH_H))

    def present(self, frame: int) -> bool:
        return self.start <= frame <= self.end


class Scene:
    """Renders frames and jittered detections for a list of objects."""

    def __init__(self, objects: list[Obj], seed: int = 0) -> None:
        self.objects = objects
        rng = np.random.default_rng(seed)
        self.background = rng.integers(100, 156, (HEIGHT, WIDTH, 3), dtype=np.uint8)
        self.patches = []
        for obj in objects:
            prng = np.random.default_rng(1000 + obj.seed + len(self.patches))
            patch = prng.integers(0, 256, (PATCH_H, PATCH_W, 3), dtype=np.uint8)
            self.patches.append(cv2.GaussianBlur(patch, (5, 5), 0))
        self._jitter = np.random.default_rng(seed + 1)

    def frame(self, f: int, flat: set[int] = frozenset()) -> np.ndarray:
        """Frame ``f``; objects whose index is in ``flat`` are drawn as flat grey."""
        img = self.background.copy()
        for i, obj in enumerate(self.objects):
            if not obj.present(f):
                continue
            x, y, w, h = (int(v) for v in obj.box(f))
            x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, WIDTH), min(y + h, HEIGHT)
            if x1 <= x0 or y1 <= y0:
                continue
            img[y0:y1, x0:x1] = 128 if i in flat else self.patches[i][y0 - y:y1 - y, x0 - x:x1 - x]
        return img

    def detections(self, f: int, hidden: set[int] = frozenset(), score: float = 0.9,
                   scores: dict[int, float] | None = None) -> list[Detection]:
        """Detections of the objects present on frame ``f`` except ``hidden`` ones."""
        dets = []
        for i, obj in enumerate(self.objects):
            if not obj.present(f) or i in hidden:
                continue
            x, y, w, h = obj.box(f)
            jx, jy, jw, jh = self._jitter.uniform(-1.0, 1.0, 4)
            s = scores.get(i, score) if scores else score
            dets.append(Detection(box=(x + jx, y + jy, w + jw, h + jh), score=s,
                                  class_id=0, label="person"))
        return dets


def det(box: Box, score: float = 0.9, class_id: int = 0, label: str = "person") -> Detection:
    return Detection(box=box, score=score, class_id=class_id, label=label)


def ids(tracks: list[TrackedObject]) -> list[int]:
    return sorted(t.id for t in tracks)


def by_id(tracks: list[TrackedObject]) -> dict[int, TrackedObject]:
    return {t.id: t for t in tracks}


def nearest(tracks: list[TrackedObject], box: Box) -> TrackedObject | None:
    """The shown track overlapping ``box`` best (IoU > 0.3), or None."""
    best = max(tracks, key=lambda t: iou(t.box, box), default=None)
    return best if best is not None and iou(best.box, box) > 0.3 else None


def motion(**kw) -> MultiObjectTracker:
    kw.setdefault("kind", "NONE")
    return MultiObjectTracker(**kw)


# --------------------------------------------------------------------------- birth


def test_objects_on_first_detection_frame_are_shown_at_once() -> None:
    scene = Scene([Obj(100, 100, 2, 1), Obj(400, 200, -2, 1)])
    mot = motion(min_hits=3)
    shown = mot.update(scene.frame(0), scene.detections(0))
    assert ids(shown) == [1, 2]


def test_birth_after_min_hits() -> None:
    late = Obj(400, 250, -3, -1, start=3)
    scene = Scene([Obj(100, 100, 3, 1), late])
    mot = motion(min_hits=3)
    for f in range(8):
        shown = mot.update(scene.frame(f), scene.detections(f))
        late_track = nearest(shown, late.box(f)) if late.present(f) else None
        if f < 5:  # frames 3, 4: its 1st and 2nd matched detections
            assert late_track is None, f"frame {f}: shown before its 3rd detection"
        else:
            assert late_track is not None and late_track.id == 2, f"frame {f}"
        assert 1 in ids(shown)


def test_birth_counts_detection_frames_not_frames_between() -> None:
    late = Obj(400, 250, -3, -1, start=4)
    scene = Scene([Obj(100, 100, 3, 1), late])
    mot = motion(min_hits=3)
    first_shown = None
    for f in range(20):
        if f % 4 == 0:
            shown = mot.update(scene.frame(f), scene.detections(f))
        else:
            shown = mot.track(scene.frame(f))
        if late.present(f) and nearest(shown, late.box(f)) is not None and first_shown is None:
            first_shown = f
    assert first_shown == 12  # detection frames 4, 8, 12


# --------------------------------------------------------------------------- occlusion


@pytest.mark.parametrize("missing", [3, 8])
def test_short_occlusion_keeps_id(missing: int) -> None:
    walker = Obj(80, 120, 4, 1.5)
    scene = Scene([walker, Obj(500, 300, -1, -1)])
    mot = motion(max_age=10)
    for f in range(10):
        shown = mot.update(scene.frame(f), scene.detections(f))
    wid = nearest(shown, walker.box(9)).id
    for f in range(10, 10 + missing):
        shown = mot.update(scene.frame(f), scene.detections(f, hidden={0}))
        assert wid not in ids(shown), f"frame {f}: a lost track is shown"
        assert ids(shown) == [2]  # the other object is unaffected
    for f in range(10 + missing, 14 + missing):
        shown = mot.update(scene.frame(f), scene.detections(f))
        t = nearest(shown, walker.box(f))
        assert t is not None and t.id == wid
    assert ids(shown) == [1, 2]


def test_occlusion_up_to_max_age_frames_recovers_beyond_removes() -> None:
    max_age = 6
    for missing, same in ((max_age, True), (max_age + 1, False)):
        walker = Obj(80, 120, 3, 1)
        scene = Scene([walker])
        mot = motion(max_age=max_age)
        for f in range(10):
            mot.update(scene.frame(f), scene.detections(f))
        for f in range(10, 10 + missing):  # alternately no detector run, empty detections
            if f % 2:
                mot.track(scene.frame(f))
            else:
                mot.update(scene.frame(f), [])
        f = 10 + missing
        mot.update(scene.frame(f), scene.detections(f))
        shown = mot.update(scene.frame(f + 1), scene.detections(f + 1))  # a new one needs 2 hits
        assert len(shown) == 1
        assert (shown[0].id == 1) is same, f"missing {missing} frames, max_age {max_age}"


def test_removal_after_max_age_gives_new_id() -> None:
    walker = Obj(80, 120, 2, 1)
    scene = Scene([walker, Obj(500, 100, -1, 2)])
    mot = motion(max_age=5, min_hits=2)
    for f in range(8):
        mot.update(scene.frame(f), scene.detections(f))
    for f in range(8, 20):  # 12 frames > max_age
        shown = mot.update(scene.frame(f), scene.detections(f, hidden={0}))
        assert ids(shown) == [2]
    new_ids = []
    for f in range(20, 24):
        shown = mot.update(scene.frame(f), scene.detections(f))
        t = nearest(shown, walker.box(f))
        new_ids.append(None if t is None else t.id)
    assert new_ids == [None, 3, 3, 3]  # tentative once (min_hits=2), then a NEW id


# --------------------------------------------------------------------------- lifetime
# A track ends once neither the detector nor its visual tracker has placed it for more
# than max_age frames (issue 14): frames_since_detection alone no longer removes it.


class StubVisual(VisualTracker):
    """A visual tracker that keeps its seed box for ``holds`` updates, then reports
    the target lost (``holds=None``: never)."""

    lib, kind = "opencv", "STUB"

    def __init__(self, holds: int | None) -> None:
        super().__init__()
        self.holds, self.steps = holds, 0

    def _start(self, frame: np.ndarray, box: Box) -> None:
        self.box = box

    def _step(self, frame: np.ndarray) -> tuple[bool, Box | None, float]:
        self.steps += 1
        found = self.holds is None or self.steps <= self.holds
        return found, self.box, 1.0 if found else 0.0


def stub_tracker(holds: list[int | None], **kw) -> MultiObjectTracker:
    """A tracker whose n-th visual tracker built (n from 0) is ``StubVisual(holds[n])``
    (later ones hold forever)."""
    built = iter(holds)
    return MultiObjectTracker(
        kind="MEDIANFLOW", visual_factory=lambda *a, **k: StubVisual(next(built, None)),
        **kw)


def test_track_its_visual_tracker_holds_outlives_max_age_without_detections() -> None:
    """Detection off: a track the visual tracker follows lives on far past max_age;
    one whose visual tracker fails on frame 3 is shown (on its motion model) up to
    frame 3 + max_age - 1 and removed on frame 3 + max_age."""
    max_age, fails_on = 5, 3
    a, b = (100.0, 100.0, 48.0, 96.0), (400.0, 200.0, 48.0, 96.0)
    frame = Scene([]).frame(0)
    mot = stub_tracker([None, fails_on - 1], max_age=max_age)  # track 1 held, 2 lost
    assert ids(mot.update(frame, [det(a), det(b)])) == [1, 2]
    for f in range(1, 8 * max_age):
        shown = mot.track(frame)
        assert mot.lost_in_last_frame == (f == fails_on), f"frame {f}"
        expected = [1, 2] if f < fails_on + max_age else [1]
        assert ids(shown) == expected, f"frame {f}"
        assert by_id(shown)[1].box == a
    assert mot.followed_visually == 1


def test_max_age_counts_frames_unseen_not_frames_since_the_last_detection() -> None:
    """The detector misses a track its visual tracker followed: it is lost from that
    key frame and can be recovered, with its ID, until nothing has placed it for
    max_age frames, however long ago its last detection was."""
    max_age = 4
    box = (200.0, 150.0, 48.0, 96.0)
    frame = Scene([]).frame(0)
    for missed, same in ((max_age, True), (max_age + 1, False)):
        mot = stub_tracker([None], max_age=max_age)
        mot.update(frame, [det(box)])
        for _ in range(3 * max_age):  # followed visually well past max_age
            assert ids(mot.track(frame)) == [1]
        for _ in range(missed):  # key frames without it: lost (hidden), visual dropped
            assert mot.update(frame, []) == []
        assert mot.followed_visually == 0
        mot.update(frame, [det(box)])
        shown = mot.update(frame, [det(box)])  # a new track needs its second hit
        assert ids(shown) == ([1] if same else [2]), f"missed {missed} key frames"


def test_medianflow_keeps_walkers_without_detections_and_drops_the_one_it_loses() -> None:
    """A real visual tracker: two walkers followed for 10 x max_age frames after one
    detection keep their IDs and boxes; once one is drawn flat (MEDIANFLOW loses it)
    its track ends max_age frames after the failure."""
    max_age = 5
    walkers = [Obj(60, 80, 3, 2), Obj(520, 300, -2, -1)]
    scene = Scene(walkers)
    mot = MultiObjectTracker(kind="MEDIANFLOW", max_age=max_age)
    assert ids(mot.update(scene.frame(0), scene.detections(0))) == [1, 2]
    last = 10 * max_age
    for f in range(1, last + 1):
        shown = mot.track(scene.frame(f))
        assert ids(shown) == [1, 2], f"frame {f}"
        assert mot.lost_in_last_frame == 0, f"frame {f}"
    for t in shown:
        assert iou(t.box, walkers[t.id - 1].box(last)) >= 0.5
    failed = None
    for f in range(last + 1, last + 3 * max_age):
        shown = mot.track(scene.frame(f, flat={0}))
        if mot.lost_in_last_frame:
            assert failed is None, "one failure, then the motion model carries it"
            failed = f
        gone = failed is not None and f >= failed + max_age
        assert ids(shown) == ([2] if gone else [1, 2]), f"frame {f} (lost on {failed})"
    assert failed is not None


# --------------------------------------------------------------------------- Run now


def test_requested_detection_shows_new_tracks_on_its_frame() -> None:
    """After the first detection frame new tracks wait for min_hits; on a detection
    the user asked for (confirm_new) they are shown on that very frame, then stay."""
    scene = Scene([Obj(100, 100, 2, 1), Obj(400, 200, -2, 1)])
    mot = motion(min_hits=3, max_age=3)
    assert ids(mot.update(scene.frame(0), scene.detections(0))) == [1, 2]
    for f in range(1, 5):  # nothing placed them for more than max_age frames
        shown = mot.track(scene.frame(f))
    assert shown == [] and mot.detected == []
    assert mot.update(scene.frame(5), scene.detections(5)) == []  # tentative (3, 4)
    other = motion(min_hits=3, max_age=3)
    other.update(scene.frame(0), scene.detections(0))
    for f in range(1, 5):
        other.track(scene.frame(f))
    shown = other.update(scene.frame(5), scene.detections(5), confirm_new=True)
    assert ids(shown) == [3, 4]
    assert ids(other.detected) == [3, 4]
    for f in range(6, 8):  # confirmed: carried and matched like any shown track
        assert ids(other.track(scene.frame(f))) == [3, 4]
    assert ids(other.update(scene.frame(8), scene.detections(8))) == [3, 4]


def test_requested_detection_confirms_tentative_tracks_it_matches() -> None:
    scene = Scene([Obj(100, 100, 2, 1), Obj(400, 200, -2, 1, start=2)])
    mot = motion(min_hits=3)
    assert ids(mot.update(scene.frame(0), scene.detections(0))) == [1]
    assert ids(mot.update(scene.frame(2), scene.detections(2))) == [1]  # 2: tentative
    shown = mot.update(scene.frame(3), scene.detections(3), confirm_new=True)
    assert ids(shown) == [1, 2]  # hit 2 of 3, shown because it was asked for


# --------------------------------------------------------------------------- IDs


def test_ids_unique_increasing_and_per_instance() -> None:
    objects = [Obj(40 + 110 * i, 60 + 40 * (i % 3), 2 - i % 3, 1 + i % 2,
                   start=5 * i, end=5 * i + 12 + 3 * (i % 2)) for i in range(5)]
    # the first object comes back far later: removed by then, so it must get a new ID
    objects.append(Obj(40, 300, 2, -1, start=40, end=55, seed=7))
    scene = Scene(objects)
    mot = motion(max_age=4, min_hits=2)
    first_seen: dict[int, int] = {}
    for f in range(60):
        shown = mot.update(scene.frame(f), scene.detections(f)) if f % 2 == 0 \
            else mot.track(scene.frame(f))
        assert len(set(ids(shown))) == len(shown)
        for t in shown:
            first_seen.setdefault(t.id, f)
    issued = sorted(first_seen)
    assert issued == list(range(1, len(objects) + 1)), "one ID per object, from 1, no gaps"
    assert sorted(issued, key=first_seen.get) == issued, "IDs increase with first appearance"

    other = motion()
    shown = other.update(scene.frame(0), scene.detections(0))
    assert ids(shown) == [1]


# --------------------------------------------------------------------------- association


def test_match_empty_sides() -> None:
    assert match([], [], 0.3) == ([], [], [])
    assert match([], [(0, 0, 10, 10), (50, 50, 10, 10)], 0.3) == ([], [], [0, 1])
    assert match([(0, 0, 10, 10)], [], 0.3) == ([], [0], [])


def test_match_one_detection_two_tracks_takes_better_iou() -> None:
    tracks = [(5, 0, 10, 10), (0, 0, 10, 10)]  # the second overlaps the detection best
    pairs, left, new = match(tracks, [(1, 0, 10, 10)], 0.3)
    assert pairs == [(1, 0)] and left == [0] and new == []


def test_match_gates_and_is_optimal() -> None:
    # below the gate: refused on both sides
    assert match([(0, 0, 10, 10)], [(8, 0, 10, 10)], 0.3) == ([], [0], [0])
    # greedy would give det 0 to track 0 (IoU .82) and leave track 1 with IoU .43 -> refused;
    # the optimal assignment keeps both above the gate
    tracks = [(0, 0, 10, 10), (4, 0, 10, 10)]
    dets = [(1, 0, 10, 10), (-3, 0, 10, 10)]
    pairs, left, new = match(tracks, dets, 0.3)
    assert sorted(pairs) == [(0, 1), (1, 0)] and left == [] and new == []


def test_match_does_not_trade_a_good_pair_for_two_poor_ones() -> None:
    # Track 0 sits on detection 0 (IoU .82) and touches detection 1 (IoU .25); track 1
    # touches detection 0 (IoU .43) and not detection 1. Both crossed pairs pass the 0.2
    # gate: forcing the most pairs would swap them (.25 + .43), where detection 0 is
    # track 0 and detection 1 someone new.
    tracks = [(0, 0, 10, 10), (5, 0, 10, 10)]
    dets = [(1, 0, 10, 10), (-6, 0, 10, 10)]
    assert iou(tracks[0], dets[1]) > 0.2 and iou(tracks[1], dets[0]) > 0.2
    assert iou(tracks[1], dets[1]) == 0
    pairs, left, new = match(tracks, dets, 0.2)
    assert pairs == [(0, 0)] and left == [1] and new == [1]


def test_match_with_buffer_pairs_boxes_apart() -> None:
    # 2 px apart: no plain overlap. Grown by half their size on each side they span
    # x -5..15 and 7..27 (and the same rows): IoU 8*20 / (2*400 - 160) = 0.25.
    assert match([(0, 0, 10, 10)], [(12, 0, 10, 10)], 0.2) == ([], [0], [0])
    assert match([(0, 0, 10, 10)], [(12, 0, 10, 10)], 0.2, buffer=0.5)[0] == [(0, 0)]
    assert match([(0, 0, 10, 10)], [(12, 0, 10, 10)], 0.3, buffer=0.5)[0] == []


@pytest.mark.parametrize("iou_buffer, expected_ids", [(0.0, [2]), (0.5, [1])])
def test_buffered_second_pass_keeps_id_of_an_object_that_jumped(iou_buffer, expected_ids) -> None:
    # 60 px between two detection frames, more than the 48 px box is wide: plain IoU 0.
    scene = Scene([Obj(100, 100, 60, 0)])
    mot = motion(min_hits=1, iou_threshold=0.2, iou_buffer=iou_buffer)
    assert ids(mot.update(scene.frame(0), scene.detections(0))) == [1]
    assert ids(mot.update(scene.frame(1), scene.detections(1))) == expected_ids


def test_update_without_detections_loses_tracks_and_recovers() -> None:
    scene = Scene([Obj(100, 100, 2, 1), Obj(400, 200, -2, 1)])
    mot = motion(max_age=10)
    mot.update(scene.frame(0), scene.detections(0))
    mot.update(scene.frame(1), scene.detections(1))
    assert mot.update(scene.frame(2), []) == []
    assert mot.track(scene.frame(3)) == []
    assert mot.update(scene.frame(4), []) == []
    assert ids(mot.update(scene.frame(5), scene.detections(5))) == [1, 2]


def test_update_with_no_tracks_starts_tentative_tracks() -> None:
    scene = Scene([Obj(100, 100, 2, 1), Obj(300, 200, -2, 1), Obj(500, 50, 0, 3)])
    mot = motion(min_hits=2)
    assert mot.update(scene.frame(0), []) == []  # the run's first detection frame: empty
    lows = {2: 0.3}  # object 2 is only ever detected at a low score
    assert mot.update(scene.frame(1), scene.detections(1, scores=lows)) == []  # tentative
    assert mot.track(scene.frame(2)) == []
    shown = mot.update(scene.frame(3), scene.detections(3, scores=lows))
    assert ids(shown) == [1, 2]
    for f in range(4, 10):
        shown = mot.update(scene.frame(f), scene.detections(f, scores=lows))
    assert ids(shown) == [1, 2]  # the low-score object never started a track


def test_low_score_detections_never_start_a_track() -> None:
    scene = Scene([Obj(100, 100, 2, 1)])
    mot = motion(min_hits=1, high_score=0.6)
    for f in range(6):
        assert mot.update(scene.frame(f), scene.detections(f, score=0.59)) == []


def test_low_score_detection_continues_confirmed_track() -> None:
    walker = Obj(100, 100, 3, 1)
    scene = Scene([walker])
    mot = motion(high_score=0.6, max_age=3)
    for f in range(3):
        mot.update(scene.frame(f), scene.detections(f))
    for f in range(3, 12):  # longer than max_age: only the second pass keeps it
        shown = mot.update(scene.frame(f), scene.detections(f, score=0.3))
        assert ids(shown) == [1], f"frame {f}"
        assert shown[0].score == pytest.approx(0.3)
        assert iou(shown[0].box, walker.box(f)) > 0.8


def test_one_detection_overlapping_two_tracks_matches_one() -> None:
    a, b = (100.0, 100.0, 48.0, 96.0), (120.0, 100.0, 48.0, 96.0)
    mot = motion(max_age=5)
    frame = Scene([]).frame(0)
    for _ in range(3):  # two confirmed, still tracks side by side
        mot.update(frame, [det(a), det(b)])
    ta = nearest(mot.tracks, a).id
    tb = nearest(mot.tracks, b).id
    between = (106.0, 100.0, 48.0, 96.0)  # IoU .78 with a, .55 with b: both pass the gate
    assert iou(between, a) > iou(between, b) > mot.settings.iou_threshold
    shown = mot.update(frame, [det(between)])
    assert ids(shown) == [ta]  # b is unmatched: lost, not shown
    shown = mot.update(frame, [det(a), det(b)])
    assert ids(shown) == sorted([ta, tb])  # and b comes back with its ID


# --------------------------------------------------------------------------- scores


@pytest.mark.parametrize("kind", ["NONE", "MEDIANFLOW"])
def test_bridged_score_decays_and_class_kept(kind: str) -> None:
    walker = Obj(200, 150, 2, 1)
    scene = Scene([walker])
    mot = MultiObjectTracker(kind=kind, score_decay=0.9)
    box = walker.box(0)
    shown = mot.update(scene.frame(0), [det(box, 0.8, class_id=2, label="car")])
    assert shown[0].score == pytest.approx(0.8)
    for k in range(1, 4):
        (t,) = mot.track(scene.frame(k))
        assert t.score == pytest.approx(0.8 * 0.9 ** k, rel=1e-6)
        assert (t.id, t.class_id, t.label) == (1, 2, "car")
    (t,) = mot.update(scene.frame(4), [det(walker.box(4), 0.7, class_id=2, label="car")])
    assert t.score == pytest.approx(0.7)


# --------------------------------------------------------------------------- bridging


@pytest.mark.parametrize("kind", ["MEDIANFLOW", "KCF"])
def test_visual_tracker_bridges_between_detections(kind: str) -> None:
    objects = [Obj(60, 80, 3, 2), Obj(520, 300, -4, -1), Obj(300, 40, 1, 4)]
    scene = Scene(objects)
    mot = MultiObjectTracker(kind=kind)
    worst = 1.0
    try:
        for f in range(33):
            frame = scene.frame(f)
            shown = mot.update(frame, scene.detections(f)) if f % 4 == 0 else mot.track(frame)
            assert ids(shown) == [1, 2, 3]
            if f % 4:
                for t in shown:
                    worst = min(worst, iou(t.box, objects[t.id - 1].box(f)))
    finally:
        mot.close()
    assert worst >= 0.5, f"{kind}: worst IoU between detections {worst:.2f}"


def bridge_real_sequence(folder: Path, kind: str, interval: int) -> dict[str, float]:
    """TUD-Campus, all 71 frames: the ground-truth boxes are the detections on every
    ``interval``-th frame (1, 1 + interval, ...), ``kind`` bridges the frames between.
    Returns, over the bridged frames, the share of GT boxes matched one-to-one by a
    shown track at IoU >= 0.5 (``recall``), the mean of each GT box's best IoU with a
    shown box (``mean_iou``), and over all frames the ``switches``: times a GT
    pedestrian's matched track ID changes."""
    gt: dict[int, dict[int, Box]] = {}
    for line in (folder / "gt" / "gt.txt").read_text().splitlines():
        f, oid, x, y, w, h = (float(v) for v in line.split(",")[:6])
        gt.setdefault(int(f), {})[int(oid)] = (x, y, w, h)
    mot = MultiObjectTracker(kind=kind)
    owner: dict[int, int] = {}
    switches = present = matched = 0
    best: list[float] = []
    try:
        for f in sorted(gt):
            frame = cv2.imread(str(folder / "img1" / f"{f:06d}.jpg"))
            assert frame is not None, f
            key = (f - 1) % interval == 0
            shown = mot.update(frame, [det(box) for box in gt[f].values()]) if key \
                else mot.track(frame)
            gids = list(gt[f])
            pairs, _, _ = match([t.box for t in shown], [gt[f][g] for g in gids], 0.5)
            for ti, gi in pairs:
                gid, tid = gids[gi], shown[ti].id
                switches += gid in owner and owner[gid] != tid
                owner[gid] = tid
            if not key:
                present += len(gids)
                matched += len(pairs)
                best += [max((iou(t.box, gt[f][g]) for t in shown), default=0.0)
                         for g in gids]
    finally:
        mot.close()
    assert present > 250  # 61 bridged frames of 4 to 6 pedestrians
    return {"recall": matched / present, "mean_iou": float(np.mean(best)),
            "switches": switches}


def test_mosse_bridges_real_pedestrians_between_detections(tud_campus: Path) -> None:
    """MOSSE carries real pedestrians through 7 frames without detections (a detection
    every 8th frame).  Measured: 76.7 % of the GT boxes on bridged frames matched at
    IoU >= 0.5, mean best IoU 0.68, 3 ID switches; the motion model alone gets 38 %,
    0.37 and 9 switches, KCF and MEDIANFLOW 9 and 10 switches.  Bounds: 65 %, 0.58,
    at most 6 switches.  Catches MOSSE not bridging (falling back to the motion
    model), losing the box, or swapping identities."""
    got = bridge_real_sequence(tud_campus, "MOSSE", interval=8)
    assert got["recall"] >= 0.65, got
    assert got["mean_iou"] >= 0.58, got
    assert got["switches"] <= 6, got


def test_failed_visual_tracker_falls_back_to_kalman() -> None:
    """On frames between detections the object is flat grey (MEDIANFLOW loses it at
    once); the track then follows its Kalman prediction, exactly as a motion-only
    tracker given the same detections, and keeps its ID to the next detection."""
    walker = Obj(60, 80, 3, 2)
    scene = Scene([walker])
    visual = MultiObjectTracker(kind="MEDIANFLOW")
    blind = motion()
    for f in range(26):
        if f % 4 == 0:
            dets = scene.detections(f)
            shown = visual.update(scene.frame(f), dets)
            ref = blind.update(scene.frame(f), dets)
        else:
            shown = visual.track(scene.frame(f, flat={0}))
            ref = blind.track(scene.frame(f))
        assert ids(shown) == [1], f"frame {f}"
        np.testing.assert_allclose(shown[0].box, ref[0].box, atol=1e-3)
        if f >= 8:  # the Kalman filter has its velocity by now
            assert iou(shown[0].box, walker.box(f)) >= 0.5, f"frame {f}"


# --------------------------------------------------------------------------- workers


@pytest.mark.parametrize("kind", ["KCF", "MOSSE"])
def test_two_workers_same_boxes_as_one(kind: str) -> None:
    objects = [Obj(40 + 120 * i, 60 + 60 * (i % 3), 3 - i, 2 - i % 3, seed=i) for i in range(5)]
    runs = []
    for workers in (1, 2):
        scene = Scene(objects)  # same seed: same frames and jitter
        mot = MultiObjectTracker(kind=kind, workers=workers)
        out = []
        try:
            for f in range(20):
                frame = scene.frame(f)
                shown = mot.update(frame, scene.detections(f)) if f % 4 == 0 \
                    else mot.track(frame)
                out.append(sorted((t.id, t.box, t.score) for t in shown))
        finally:
            mot.close()
        runs.append(out)
    assert len(runs[0][-1]) == 5
    assert runs[0] == runs[1]


class FadingVisual(StubVisual):
    """Follows its seed box with a confidence falling 0.9, 0.7, 0.55, then loses it."""

    CONFIDENCES = (0.9, 0.7, 0.55)

    def _step(self, frame: np.ndarray) -> tuple[bool, Box | None, float]:
        self.steps += 1
        if self.steps > len(self.CONFIDENCES):
            return False, None, 0.0
        return True, self.box, self.CONFIDENCES[self.steps - 1]


def test_a_visual_tracker_losing_confidence_is_reported_weak_before_lost() -> None:
    mot = MultiObjectTracker(kind="MEDIANFLOW",
                             visual_factory=lambda *a, **k: FadingVisual(None))
    frame = Scene([]).frame(0)
    mot.update(frame, [det((100.0, 100.0, 48.0, 96.0))])
    reports = []
    for _ in range(4):
        mot.track(frame)
        reports.append((mot.weak_in_last_frame, mot.lost_in_last_frame))
    assert reports == [(0, 0), (0, 0), (1, 0), (0, 1)]  # weak under 0.6, then lost
    mot.update(frame, [det((100.0, 100.0, 48.0, 96.0))])
    assert (mot.weak_in_last_frame, mot.lost_in_last_frame) == (0, 0)


# --------------------------------------------------------------------------- real frames


def read_gt(folder: Path) -> dict[int, dict[int, Box]]:
    """A MOTChallenge ``gt/gt.txt`` as {frame: {pedestrian id: box}}."""
    gt: dict[int, dict[int, Box]] = {}
    for line in (folder / "gt" / "gt.txt").read_text().splitlines():
        f, oid, x, y, w, h = (float(v) for v in line.split(",")[:6])
        gt.setdefault(int(f), {})[int(oid)] = (x, y, w, h)
    return gt


def read_frame(folder: Path, index: int) -> np.ndarray:
    frame = cv2.imread(str(folder / "img1" / f"{index:06d}.jpg"))
    assert frame is not None, index
    return frame


@pytest.mark.parametrize("kind", ["NONE", "MEDIANFLOW"])
def test_a_track_carried_out_of_the_frame_is_not_shown_and_ends(tud_campus: Path,
                                                               kind: str) -> None:
    """TUD-Campus: pedestrian 1 walks out on the right (frames 14-24); detected on
    frames 14-22, then detection off.  The motion model carries the track out: shown
    while its box is partly inside (as MOT ground truth is), never with a box wholly
    outside (x >= width), not shown, followed or planned for from the frame it leaves,
    and removed max_age frames later.  Before the fix the box went on to x = 645 ...
    and the track was shown for max_age frames."""
    gt, max_age = read_gt(tud_campus), 10
    mot = MultiObjectTracker(kind=kind, max_age=max_age)
    for f in range(14, 23):
        frame = read_frame(tud_campus, f)
        assert ids(mot.update(frame, [det(gt[f][1])])) == [1]
    width = frame.shape[1]
    partly_out = left = None
    try:
        for f in range(23, 23 + 3 * max_age):
            shown = mot.track(read_frame(tud_campus, f))
            assert all(t.box[0] < width and t.box[0] + t.box[2] > 0 for t in shown), (f, shown)
            if shown and shown[0].box[0] + shown[0].box[2] > width:
                partly_out = f
            if not shown and left is None:
                left = f
            if left is not None:
                assert shown == [] and mot.motion() == [] and mot.followed_visually == 0, f
            if left is not None and f > left + max_age:
                assert mot._tracks == [], f"frame {f}: removed max_age frames after leaving"
    finally:
        mot.close()
    assert partly_out is not None and left is not None and partly_out < left < 40


class RecordingFactory:
    """The real visual trackers, noting each ``init``: (kind, frame, box)."""

    def __init__(self) -> None:
        self.inits: list[tuple[str, np.ndarray, Box]] = []

    def __call__(self, lib: str, kind: str, **options) -> VisualTracker:
        visual = create_visual_tracker(lib, kind, **options)
        start = visual.init

        def init(frame: np.ndarray, box: Box) -> None:
            self.inits.append((visual.kind, frame, box))
            start(frame, box)

        visual.init = init
        return visual


def tud_run(folder: Path, last: int, switches: dict[int, dict[str, object]],
            factory: RecordingFactory | None = None, **settings
            ) -> tuple[MultiObjectTracker, dict[int, list[TrackedObject]]]:
    """TUD-Campus: the ground truth of frame 1 as its detections, then ``track()``
    alone to frame ``last``; before frame f, ``reconfigure`` with ``switches[f]``."""
    gt = read_gt(folder)
    mot = MultiObjectTracker(visual_factory=factory, **settings)
    shown = {1: mot.update(read_frame(folder, 1), [det(b) for b in gt[1].values()])}
    for f in range(2, last + 1):
        if f in switches:
            mot.reconfigure(replace(mot.settings, **switches[f]))
        shown[f] = mot.track(read_frame(folder, f))
    return mot, shown


def close_to(got: list[TrackedObject], ref: list[TrackedObject]) -> float:
    """Share of ``ref``'s tracks that ``got`` has, with the same ID, at IoU > 0.5."""
    boxes = by_id(got)
    return sum(t.id in boxes and iou(boxes[t.id].box, t.box) > 0.5 for t in ref) / len(ref)


@pytest.mark.parametrize("new", ["MOSSE", "CSRT"])
def test_reconfigure_to_another_visual_tracker_keeps_the_tracks(tud_campus: Path,
                                                                new: str) -> None:
    """KCF from frame 1, switched to ``new`` before frame 8 (as the GUI does): every
    track that KCF followed gets a ``new`` tracker on frame 8, started on that frame
    at the box shown there, the IDs go on, the boxes stay near a KCF-only run's, and
    the next new track takes the next ID."""
    try:
        create_visual_tracker("opencv", new)
    except Exception as exc:  # noqa: BLE001 - an OpenCV build without it
        pytest.skip(f"{new} unavailable: {exc}")
    switch, factory = 8, RecordingFactory()
    ref, expected = tud_run(tud_campus, 11, {}, kind="KCF")
    mot, shown = tud_run(tud_campus, switch - 1, {}, factory, kind="KCF")
    try:
        followed = mot.followed_visually
        assert followed >= 4 and all(kind == "KCF" for kind, _, _ in factory.inits)
        before = len(factory.inits)
        mot.reconfigure(replace(mot.settings, kind=new))
        assert mot.kind == new and mot.followed_visually == 0  # the KCF trackers dropped
        frame = read_frame(tud_campus, switch)
        shown[switch] = mot.track(frame)
        started = factory.inits[before:]
        assert len(started) == followed and all(kind == new for kind, _, _ in started)
        assert all(seen is frame for _, seen, _ in started)
        assert sorted(box for _, _, box in started) == sorted(t.box for t in shown[switch])
        assert ids(shown[switch]) == ids(expected[switch]) == [1, 2, 3, 4, 5, 6]
        for f in range(switch + 1, 12):
            shown[f] = mot.track(read_frame(tud_campus, f))
            assert close_to(shown[f], expected[f]) >= 0.8, f
        assert {type(t.visual).__name__ for t in mot._tracks if t.visual} == {"OpenCVTracker"}
        assert {t.visual.kind for t in mot._tracks if t.visual} == {new}
        assert mot.followed_visually > 0
        mot.update(frame, [det((560.0, 20.0, 40.0, 90.0))])  # somewhere no one is
        assert 7 in ids(mot.detected)  # the ID counter goes on (not 1 again)
    finally:
        mot.close()
        ref.close()


def test_reconfigure_to_motion_only_and_back(tud_campus: Path) -> None:
    """KCF, then NONE before frame 5 (the motion model alone: no visual tracker left,
    the IDs go on), then KCF again before frame 9: every track not lost starts a KCF
    tracker on frame 9 at its box there, and from frame 10 KCF carries them (their
    boxes leave those of a run that stayed on the motion model)."""
    factory = RecordingFactory()
    blind, predicted = tud_run(tud_campus, 14, {5: {"kind": "NONE"}}, kind="KCF")
    mot, shown = tud_run(tud_campus, 8, {5: {"kind": "NONE"}}, factory, kind="KCF")
    try:
        assert mot.kind == "NONE" and mot.followed_visually == 0
        assert all(ids(shown[f]) == [1, 2, 3, 4, 5, 6] for f in range(5, 9))
        before = len(factory.inits)
        mot.reconfigure(replace(mot.settings, kind="KCF"))
        frame = read_frame(tud_campus, 9)
        shown[9] = mot.track(frame)
        assert shown[9] == predicted[9]  # started on frame 9, first updated on frame 10
        started = factory.inits[before:]
        assert [kind for kind, _, _ in started] == ["KCF"] * 6
        assert all(seen is frame for _, seen, _ in started)
        assert sorted(box for _, _, box in started) == sorted(t.box for t in shown[9])
        for f in range(10, 15):
            shown[f] = mot.track(read_frame(tud_campus, f))
            assert ids(shown[f]) == [1, 2, 3, 4, 5, 6] and mot.followed_visually >= 4, f
            moved = sum(by_id(shown[f])[t.id].box != t.box for t in predicted[f])
            assert moved >= 4, f
    finally:
        mot.close()
        blind.close()


def test_reconfigure_without_a_new_visual_tracker_keeps_the_visual_trackers(
        tud_campus: Path) -> None:
    """Only ``workers`` changes (a thread pool now): the KCF trackers are kept, so the
    boxes are exactly a run's without the change."""
    ref, expected = tud_run(tud_campus, 12, {}, kind="KCF")
    mot, shown = tud_run(tud_campus, 12, {6: {"workers": 2, "iou_threshold": 0.3}},
                         kind="KCF")
    try:
        assert mot.settings.workers == 2 and mot.settings.iou_threshold == 0.3
        for f in range(2, 13):
            assert [(t.id, t.box) for t in shown[f]] == [(t.id, t.box) for t in expected[f]], f
    finally:
        mot.close()
        ref.close()


def test_reconfigured_max_age_applies_from_the_next_frame(tud_campus: Path) -> None:
    """The motion model alone, max_age 30: six frames unseen; max_age 3 from frame 8
    removes every track on frame 8, with nothing left to recover."""
    mot, shown = tud_run(tud_campus, 8, {8: {"max_age": 3}}, kind="NONE")
    assert ids(shown[7]) == [1, 2, 3, 4, 5, 6] and shown[8] == [] and mot.motion() == []
    with pytest.raises(TypeError, match="TrackerSettings"):
        mot.reconfigure({"max_age": 3})
    mot.reconfigure(TrackerSettings(kind="NONE"))
    frame = read_frame(tud_campus, 9)
    assert ids(mot.update(frame, [det((300.0, 200.0, 60.0, 150.0))])) == []
    assert ids(mot.detected) == [7]  # tentative, with the next ID
