"""Tests for tracker.single: all 8 single-object trackers on real TUD-Campus frames,
name validation, the dlib confidence mapping, and the failure conventions.

The real-data test seeds each tracker with the ground-truth box of a pedestrian and
measures IoU with the ground truth over the next 10 frames.  The objects are fixed
by one rule, the same for every tracker: every pedestrian present and at least 90 %
inside the image in all 11 frames of the windows starting at frames 1, 30 and 50
(14 objects).  A tracker *keeps* an object when IoU stays >= 0.5 on all 10 frames.
KCF, CSRT, MEDIANFLOW and CORRELATION must keep the majority; MOSSE, the bridging
tracker of the pipeline, keeps 7 of 14 here and must keep more than a third, and the
updates it reports ``ok`` must all be on target (IoU >= 0.5; measured: 77 of 140
updates ok, the lowest at IoU 0.565); the other three are exercised and recorded.
Pedestrians cross and occlude each other here, so no tracker keeps all of them.  Run with ``-s`` for the table; it is also in ``RESULTS``
and in each test's ``record_property`` entries (junit XML).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import pytest

from objecttracker.core.errors import UserError
from objecttracker.tracker.geometry import iou
from objecttracker.tracker.single import (
    TRACKER_TYPES,
    DlibCorrelationTracker,
    OpenCVTracker,
    TrackerUpdate,
    box_usable,
    clip_box,
    create_visual_tracker,
    psr_to_confidence,
    validate_tracker,
)
from objecttracker.core.types import Box


WINDOW_STARTS = (1, 30, 50)  # each window: init on its first frame, then 10 updates
UPDATES = 10
MIN_INSIDE = 0.9  # "visible": this fraction of the GT box lies inside the image
IOU_KEEP = 0.5
SHORT_HORIZON = 1  # updates checked on every object: catches box-convention bugs
FIRST_FRAME = WINDOW_STARTS[0]

ALL_KINDS = [(lib, kind) for lib, kinds in TRACKER_TYPES.items() for kind in kinds]
#: kind -> the fraction of objects it must keep (more than this); measured on these
#: frames: KCF 10/14, CSRT 8/14, MEDIANFLOW 9/14, CORRELATION 9/14, MOSSE 7/14 (so
#: MOSSE's bound, 1/3, is 5 objects: a margin of two).
ASSERTED = {"KCF": 0.5, "CSRT": 0.5, "MEDIANFLOW": 0.5, "CORRELATION": 0.5, "MOSSE": 1 / 3}

#: kind -> {"kept": [objects], "min_iou": {object: float}}; filled as tests run.
RESULTS: dict[str, dict] = {}

ObjectKey = tuple[int, int]  # (window start frame, GT id)


# --------------------------------------------------------------------------- helpers


def _inside_fraction(box: Box, width: int, height: int) -> float:
    x, y, w, h = box
    iw = max(0.0, min(x + w, width) - max(x, 0.0))
    ih = max(0.0, min(y + h, height) - max(y, 0.0))
    return iw * ih / (w * h) if w > 0 and h > 0 else 0.0


@lru_cache(maxsize=1)
def _sequence(seq_dir: str) -> tuple[dict[int, np.ndarray], dict[int, dict[int, Box]],
                                     list[ObjectKey]]:
    """The frames used, GT boxes {id: {frame: box}}, and the chosen (window, id) objects."""
    root = Path(seq_dir)
    used = sorted({s + k for s in WINDOW_STARTS for k in range(UPDATES + 1)})
    frames = {f: cv2.imread(str(root / "img1" / f"{f:06d}.jpg")) for f in used}
    assert all(img is not None for img in frames.values()), "missing TUD-Campus frames"
    height, width = frames[FIRST_FRAME].shape[:2]
    gt: dict[int, dict[int, Box]] = {}
    for line in (root / "gt" / "gt.txt").read_text().splitlines():
        f, oid, x, y, w, h = (float(v) for v in line.split(",")[:6])
        gt.setdefault(int(oid), {})[int(f)] = (x, y, w, h)
    objects = [
        (start, oid)
        for start in WINDOW_STARTS
        for oid, boxes in sorted(gt.items())
        if all(start + k in boxes and _inside_fraction(boxes[start + k], width, height)
               >= MIN_INSIDE for k in range(UPDATES + 1))
    ]
    return frames, gt, objects


@lru_cache(maxsize=None)
def _track(lib: str, kind: str, seq_dir: str) -> dict[ObjectKey, list[tuple[TrackerUpdate, float]]]:
    """Run one tracker per object; {object: [(update, IoU with GT), ...]} over 10 frames."""
    frames, gt, objects = _sequence(seq_dir)
    out: dict[ObjectKey, list[tuple[TrackerUpdate, float]]] = {}
    for start, oid in objects:
        tracker = create_visual_tracker(lib, kind)
        tracker.init(frames[start], gt[oid][start])
        steps = []
        for f in range(start + 1, start + UPDATES + 1):
            update = tracker.update(frames[f])
            steps.append((update, iou(update.box, gt[oid][f])))
        out[(start, oid)] = steps
    return out


@pytest.fixture(scope="module", autouse=True)
def _print_table():
    """After the module, print the per-tracker results (visible with ``-s``)."""
    yield
    if not RESULTS:
        return
    print(f"\n\nTUD-Campus, 10 updates from a GT box; kept = IoU >= {IOU_KEEP} on all 10")
    for kind, row in RESULTS.items():
        print(f"{kind:12s} kept {len(row['kept']):2d}/{len(row['min_iou'])}  "
              f"median of min IoU {np.median(list(row['min_iou'].values())):.2f}")


# --------------------------------------------------------------------------- real data


@pytest.mark.parametrize(("lib", "kind"), ALL_KINDS, ids=[k for _, k in ALL_KINDS])
def test_tracks_real_pedestrians(lib: str, kind: str, tud_campus: Path, record_property) -> None:
    """Every tracker runs 10 updates per object and returns sane TrackerUpdates.

    For the asserted trackers: IoU >= 0.5 on the first few updates of every object
    (a cheap gate against box-convention bugs), and the majority of objects kept
    over all 10 frames.
    """
    _, _, objects = _sequence(str(tud_campus))
    assert len(objects) >= 10
    runs = _track(lib, kind, str(tud_campus))
    for steps in runs.values():
        assert len(steps) == UPDATES
        for update, _ in steps:
            assert isinstance(update, TrackerUpdate)
            assert len(update.box) == 4 and all(math.isfinite(v) for v in update.box)
            assert 0.0 <= update.confidence <= 1.0
            assert isinstance(update.ok, bool)

    min_iou = {obj: min(v for _, v in steps) for obj, steps in runs.items()}
    kept = [obj for obj, m in min_iou.items() if m >= IOU_KEEP]
    RESULTS[kind] = {"kept": kept, "min_iou": min_iou}
    record_property("tracker", f"{lib}/{kind}")
    record_property("kept_iou_0.5_all_10_frames", f"{len(kept)}/{len(min_iou)}")
    record_property("min_iou", {f"{s}:{o}": round(m, 3) for (s, o), m in min_iou.items()})

    if kind in ASSERTED:
        for obj, steps in runs.items():
            early = [round(v, 2) for _, v in steps[:SHORT_HORIZON]]
            assert min(early) >= IOU_KEEP, f"{kind} {obj}: IoU {early} in the first updates"
        assert len(kept) > len(min_iou) * ASSERTED[kind], \
            f"{kind} kept IoU >= {IOU_KEEP} on only {len(kept)} of {len(min_iou)} objects"


def test_mosse_ok_means_on_target(tud_campus: Path) -> None:
    """MOSSE's ``ok`` (its PSR test) is what lets the pipeline bridge on its box or fall
    back to the motion model, so it must be trustworthy: every update it reports ok
    overlaps the ground truth with IoU >= 0.5 (measured: the lowest is 0.565), and it
    does report ok on a good share of the 140 updates (measured 77; bound 50), so
    the first check cannot pass by MOSSE never claiming success."""
    runs = _track("opencv", "MOSSE", str(tud_campus))
    steps = [(update.ok, value, obj) for obj, run in runs.items() for update, value in run]
    assert len(steps) == len(runs) * UPDATES >= 140
    claimed = [(round(value, 3), obj) for ok, value, obj in steps if ok]
    assert len(claimed) >= 50, f"MOSSE reported ok on only {len(claimed)} of {len(steps)}"
    off_target = [c for c in claimed if c[0] < IOU_KEEP]
    assert not off_target, f"MOSSE reported ok off target: {off_target}"


def test_instances_are_independent_across_threads(tud_campus: Path) -> None:
    """Updating several trackers from a thread pool gives the same boxes as serially."""
    frames, gt, objects = _sequence(str(tud_campus))
    ids = [oid for start, oid in objects if start == FIRST_FRAME][:3]

    def run(spec: tuple[str, str, int]) -> list[Box]:
        lib, kind, oid = spec
        tracker = create_visual_tracker(lib, kind)
        tracker.init(frames[FIRST_FRAME], gt[oid][FIRST_FRAME])
        return [tracker.update(frames[f]).box for f in range(FIRST_FRAME + 1, FIRST_FRAME + 6)]

    specs = [(lib, kind, oid) for lib, kind in (("opencv", "KCF"), ("dlib", "CORRELATION")) for oid in ids]
    serial = [run(s) for s in specs]
    with ThreadPoolExecutor(max_workers=len(specs)) as pool:
        threaded = list(pool.map(run, specs))
    assert threaded == serial


# --------------------------------------------------------------------------- names


@pytest.mark.parametrize(
    ("lib", "kind", "expected"),
    [
        ("opencv", "kcf", ("opencv", "KCF")),
        ("OpenCV", "MedianFlow", ("opencv", "MEDIANFLOW")),
        (" DLIB ", "correlation", ("dlib", "CORRELATION")),
    ],
)
def test_validate_tracker_normalises(lib: str, kind: str, expected: tuple[str, str]) -> None:
    assert validate_tracker(lib, kind) == expected


@pytest.mark.parametrize(
    ("lib", "kind", "needle"),
    [
        ("opencv", "foo", "unknown tracker type 'FOO' for opencv; valid: KCF, CSRT, MOSSE, MEDIANFLOW"),
        ("opencv", "correlation", "that is a dlib tracker"),
        ("dlib", "KCF", "valid: CORRELATION"),
        ("torch", "KCF", "unknown tracker library 'torch'; valid: opencv, dlib"),
    ],
)
def test_unknown_names_raise_user_error(lib: str, kind: str, needle: str) -> None:
    for call in (validate_tracker, create_visual_tracker):
        with pytest.raises(UserError) as info:
            call(lib, kind)
        message = str(info.value)
        assert needle in message and "\n" not in message


def test_every_listed_type_can_be_created() -> None:
    for lib, kind in ALL_KINDS:
        tracker = create_visual_tracker(lib, kind)
        expected_cls = DlibCorrelationTracker if lib == "dlib" else OpenCVTracker
        assert isinstance(tracker, expected_cls)
        assert (tracker.lib, tracker.kind) == (lib, kind)


@pytest.mark.parametrize("bad", [0, -1, float("nan"), "high"])
def test_bad_psr_threshold_is_user_error(bad) -> None:
    with pytest.raises(UserError, match="psr_threshold"):
        create_visual_tracker("dlib", "CORRELATION", psr_threshold=bad)


# --------------------------------------------------------------------------- confidence


def test_psr_confidence_mapping() -> None:
    assert psr_to_confidence(7.0, 7.0) == pytest.approx(0.5)
    assert psr_to_confidence(12.0, 12.0) == pytest.approx(0.5)
    assert psr_to_confidence(21.0, 7.0) == pytest.approx(0.75)
    values = [psr_to_confidence(p, 7.0) for p in (0.5, 3, 7, 20, 1000)]
    assert values == sorted(values) and 0 < values[0] and values[-1] < 1
    for degenerate in (0.0, -3.0, float("nan"), float("inf")):
        assert psr_to_confidence(degenerate, 7.0) == 0.0


# --------------------------------------------------------------------------- failure conventions

_RNG = np.random.default_rng(0)
_PATCH = _RNG.integers(0, 256, (40, 40, 3), dtype=np.uint8)


def _patch_frame(x: int, size: tuple[int, int] = (120, 160)) -> np.ndarray:
    """Grey frame with a random-texture 40x40 patch at column ``x`` (may be cut by the border)."""
    frame = np.full((*size, 3), 128, np.uint8)
    x0, x1 = max(x, 0), min(x + 40, size[1])
    if x1 > x0:
        frame[40:80, x0:x1] = _PATCH[:, x0 - x : x1 - x]
    return frame


@pytest.mark.parametrize(
    "box",
    [(10, 10, 0, 20), (10, 10, 20, -5), (200, 10, 30, 30), (-50, 10, 40, 30), (10, 10, float("nan"), 5)],
)
def test_init_rejects_boxes_without_area(box: Box) -> None:
    for lib, kind in (("opencv", "KCF"), ("opencv", "MOSSE"), ("dlib", "CORRELATION")):
        with pytest.raises(ValueError):
            create_visual_tracker(lib, kind).init(_patch_frame(60), box)


def test_init_clips_box_to_frame() -> None:
    assert clip_box((-10, 100, 50, 50), (120, 160, 3)) == (0.0, 100.0, 40.0, 20.0)
    tracker = create_visual_tracker("opencv", "KCF")
    tracker.init(_patch_frame(0), (-20, 40, 60, 40))  # half outside: fine after clipping
    assert tracker.update(_patch_frame(2)).ok


def test_update_before_init_and_bad_frames() -> None:
    tracker = create_visual_tracker("opencv", "KCF")
    with pytest.raises(RuntimeError):
        tracker.update(_patch_frame(60))
    with pytest.raises(ValueError):
        tracker.init(_patch_frame(60).astype(np.float32), (60, 40, 40, 40))


@pytest.mark.parametrize(("lib", "kind"), [("opencv", "KCF"), ("opencv", "CSRT"),
                                           ("opencv", "MEDIANFLOW"), ("dlib", "CORRELATION")])
def test_object_leaving_frame_reports_not_ok(lib: str, kind: str) -> None:
    """A textured patch slides right out of a 160 px frame: once it is gone, ok is False."""
    tracker = create_visual_tracker(lib, kind)
    tracker.init(_patch_frame(60), (60, 40, 40, 40))
    updates = {x: tracker.update(_patch_frame(x)) for x in range(68, 220, 8)}
    assert updates[68].ok and updates[100].ok  # it did track while visible
    for x in range(164, 220, 8):  # patch fully outside (x >= 160)
        update = updates[x]
        assert not update.ok and all(math.isfinite(v) for v in update.box)
        assert update.confidence < 0.5


def test_blank_frame_after_init_reports_not_ok() -> None:
    for lib, kind in (("dlib", "CORRELATION"), ("opencv", "MEDIANFLOW")):
        tracker = create_visual_tracker(lib, kind)
        tracker.init(_patch_frame(60), (60, 40, 40, 40))
        update = tracker.update(np.zeros((120, 160, 3), np.uint8))
        assert not update.ok and update.confidence < 0.5
        assert all(math.isfinite(v) for v in update.box)


class _StubCV:
    """Stands in for a cv2 tracker that 'succeeds' with a given box."""

    def __init__(self, rect: tuple[float, float, float, float]) -> None:
        self.rect = rect

    def init(self, frame, rect):  # noqa: ANN001 - mirrors cv2
        return None

    def update(self, frame):  # noqa: ANN001
        return True, self.rect


@pytest.mark.parametrize(
    "rect",
    [(170, 40, 40, 40), (-45, 40, 40, 40), (60, 40, 1, 40), (60, 40, 40, 0.5), (float("nan"), 40, 40, 40)],
)
def test_box_off_frame_or_degenerate_is_failure(rect: Box) -> None:
    """Even when the library claims success, an unusable box gives ok=False, confidence 0."""
    tracker = create_visual_tracker("opencv", "KCF")
    tracker.init(_patch_frame(60), (60, 40, 40, 40))
    tracker._tracker = _StubCV(rect)  # white-box: drive the box check directly
    update = tracker.update(_patch_frame(60))
    assert (update.ok, update.confidence) == (False, 0.0)
    assert update.box == (60.0, 40.0, 40.0, 40.0)  # last good box
    assert not box_usable(rect, (120, 160, 3))
    assert box_usable((150, 40, 40, 40), (120, 160, 3))  # partly cut by the border is fine
