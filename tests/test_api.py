"""The public API of ``objecttracker`` (docs/library.md): every name resolves, importing
it stays light, and the Tracker keeps identities on real frames with real boxes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

import objecttracker
from objecttracker import Detection, Tracker
from objecttracker.evaluation.datasets import load_gt
from tests.conftest import REPO_ROOT, demo_video, shared_path

LIBRARY_DOC = REPO_ROOT / "docs" / "library.md"


def library_example() -> str:
    """The first Python block of docs/library.md: the example users copy."""
    text = LIBRARY_DOC.read_text(encoding="utf-8")
    return re.search(r"```python\n(.*?)```", text, re.S).group(1)


def tud_frames_and_boxes(count: int) -> tuple[list, list[list[Detection]], set[int]]:
    """The first ``count`` TUD-Campus frames, their ground-truth boxes as detections, and
    the ground-truth IDs of the people in them."""
    folder = shared_path("data", "mot15", "TUD-Campus")
    gt = load_gt(folder / "gt" / "gt.txt")
    frames = [cv2.imread(str(folder / "img1" / f"{i:06d}.jpg")) for i in range(1, count + 1)]
    boxes = [[Detection(tuple(float(v) for v in row[1:5]), 0.9, 0, "person")
              for row in gt.get(i, [])] for i in range(1, count + 1)]
    people = {int(row[0]) for i in range(1, count + 1) for row in gt.get(i, [])}
    return frames, boxes, people


def test_every_public_name_resolves_and_is_listed() -> None:
    for name in objecttracker.__all__:
        assert getattr(objecttracker, name) is not None, name
    assert set(objecttracker.__all__) <= set(dir(objecttracker))
    assert objecttracker.Tracker.__name__ == "MultiObjectTracker"
    with pytest.raises(AttributeError, match="no attribute 'Trakcer'"):
        objecttracker.Trakcer  # noqa: B018 - a typo must not pass silently


def test_importing_the_package_loads_neither_opencv_nor_qt() -> None:
    """``import objecttracker`` (a command's first step) imports names only on use."""
    code = ("import sys, objecttracker; print(sorted(m for m in ('cv2', 'PyQt5', 'numpy', "
            "'onnxruntime') if m in sys.modules)); objecttracker.Detection; "
            "print('numpy' in sys.modules, 'PyQt5' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO_ROOT, timeout=120, check=True).stdout.split("\n")
    assert out[0] == "[]", out
    assert out[1] == "False False", out  # Detection is a dataclass: nothing heavy either


def test_tracker_keeps_identities_between_sparse_detections() -> None:
    """Ground-truth boxes on every 4th of 24 real frames, MOSSE between them: the people
    seen on frame 1 keep their IDs to the end, and the bridged boxes stay on them."""
    frames, boxes, people = tud_frames_and_boxes(24)
    with Tracker(kind="MOSSE", min_hits=1, iou_buffer=0.5) as tracker:
        first = {o.id for o in tracker.update(frames[0], boxes[0])}
        seen_ids: set[int] = set(first)
        for index in range(1, 24):
            objects = (tracker.update(frames[index], boxes[index]) if index % 4 == 0
                       else tracker.track(frames[index]))
            seen_ids |= {o.id for o in objects}
        last = {o.id for o in objects}
    assert len(first) == len(boxes[0]) >= 5
    # Most of frame 1's people are still there under their own IDs 23 frames later,
    # and no person got a second ID on the way (new IDs are only for new people).
    assert len(first & last) >= len(first) - 2, (first, last)
    assert len(seen_ids) <= len(people) + 1, (seen_ids, people)


def test_reset_forgets_every_track_and_restarts_ids() -> None:
    frames, boxes, _ = tud_frames_and_boxes(2)
    tracker = Tracker(kind="NONE", min_hits=1)
    ids = [o.id for o in tracker.update(frames[0], boxes[0])]
    assert ids == list(range(1, len(boxes[0]) + 1))
    tracker.reset()
    assert tracker.tracks == [] and tracker.track(frames[1]) == []
    assert [o.id for o in tracker.update(frames[1], boxes[1])] == \
        list(range(1, len(boxes[1]) + 1))


def test_motion_model_alone_needs_no_frames() -> None:
    """``kind="NONE"``: boxes in, IDs out, ``None`` for every frame (docs/library.md)."""
    _, boxes, _ = tud_frames_and_boxes(8)
    tracker = Tracker(kind="NONE", min_hits=1)
    first = {o.id for o in tracker.update(None, boxes[0])}
    for index in range(1, 8):
        objects = tracker.track(None) if index % 4 else tracker.update(None, boxes[index])
    assert first and len(first & {o.id for o in objects}) >= len(first) - 1


def test_library_example_runs_from_the_clone() -> None:
    """docs/library.md's example, as written, over the demo video in the asset cache."""
    demo_video()
    proc = subprocess.run([sys.executable, "-c", library_example()], capture_output=True,
                          text=True, timeout=300, cwd=REPO_ROOT,
                          env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    assert proc.returncode == 0, proc.stderr
    count = int(re.match(r"(\d+) identities; last frame: \[", proc.stdout).group(1))
    assert 4 <= count <= 20, proc.stdout  # PETS09-S2L1's first 60 frames: about 6 people


def test_run_writes_the_output_and_returns_the_summary(tmp_path: Path) -> None:
    folder = shared_path("data", "mot15", "TUD-Campus")
    model = shared_path("models", "yolox_nano.onnx")
    config = objecttracker.load_config(None).with_overrides({
        "Source.Path": str(folder), "Source.MaxFrames": 12, "Network.Model": str(model),
        "Logger.Path": str(tmp_path / "out"), "Tracker.Type": "MOSSE"})
    summary = objecttracker.run(config)
    assert summary["frames_out"] == 12 and summary["end_reason"] == "end_of_stream"
    assert len(list((tmp_path / "out" / "frames").glob("*.yml"))) == 12
    with pytest.raises(objecttracker.UserError, match="does not exist"):
        objecttracker.run(config.with_overrides({"Source.Path": str(tmp_path / "nothing.avi")}))
