"""The detections-file detector on MOTChallenge public detections (SORT's Faster R-CNN det.txt)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from objecttracker.core.types import Detection
# Importing the module registers "detections-file" (it is also in the registry's builtins).
from objecttracker.network.detections_file import DetectionsFileDetector, read_mot_detections
from objecttracker.network.labels import load_labels
from objecttracker.network.registry import DetectorSettings, available, create_detector
from objecttracker.pipeline.config import load_config
from objecttracker.core.errors import UserError
from objecttracker.pipeline.runner import Pipeline
from tests.conftest import shared_path
from objecttracker.tracker.geometry import iou_matrix

SEQUENCES = ("TUD-Campus", "PETS09-S2L1")
# Counted independently with awk over the files: rows, rows with score >= 0.9, frames.
ROWS = {"TUD-Campus": (321, 255, 71), "PETS09-S2L1": (4359, 3929, 795)}


def det_path(sequence: str) -> Path:
    return shared_path("data", "mot15", sequence, "det", "det.txt")


def file_rows(sequence: str) -> np.ndarray:
    return np.loadtxt(det_path(sequence), delimiter=",", ndmin=2)


def make(path: str | Path, **overrides) -> DetectionsFileDetector:
    settings: dict = dict(confidence=0.0, nms=1.0, input_size=None, classes=["person"],
                          dataset="COCO")
    settings.update(overrides)
    detector = create_detector(DetectorSettings.of(path, "detections-file", **settings))
    assert isinstance(detector, DetectionsFileDetector)
    return detector


def test_registered() -> None:
    assert "detections-file" in available()


@pytest.mark.parametrize("sequence", SEQUENCES)
def test_every_row_per_frame_without_threshold(sequence: str) -> None:
    rows = file_rows(sequence)
    detector = make(det_path(sequence))
    total, _, frames = ROWS[sequence]
    assert len(rows) == total and detector.rows_kept == total
    assert detector.frames == list(range(1, frames + 1)) and detector.last_frame == frames
    for frame in range(1, frames + 1):
        expected = rows[rows[:, 0] == frame]
        got = detector.detect(None, frame)
        assert len(got) == len(expected), frame
        # Same boxes and scores as the file, best score first.
        order = np.argsort(-expected[:, 6], kind="stable")
        assert np.allclose([d.box for d in got], expected[order, 2:6])
        assert np.allclose([d.score for d in got], expected[order, 6])
        assert all(d.label == "person" and d.class_id == 0 for d in got)


@pytest.mark.parametrize("sequence", SEQUENCES)
def test_confidence_threshold(sequence: str) -> None:
    rows = file_rows(sequence)
    detector = make(det_path(sequence), confidence=0.9)
    _, above, frames = ROWS[sequence]
    assert detector.rows_kept == above
    counts = [len(detector.detect(None, f)) for f in range(1, frames + 1)]
    expected = [int(((rows[:, 0] == f) & (rows[:, 6] >= 0.9)).sum()) for f in range(1, frames + 1)]
    assert counts == expected and sum(counts) == above
    assert all(d.score >= 0.9 for f in range(1, frames + 1) for d in detector.detect(None, f))


def test_tud_frame_one() -> None:
    detector = make(det_path("TUD-Campus"), confidence=0.9)
    got = detector.detect(np.zeros((480, 640, 3), np.uint8), 1)
    assert len(got) == 5  # six rows in frame 1, one below 0.9
    assert got[0] == Detection(box=(281.931, 187.466, 79.93, 209.537), score=0.997784,
                               class_id=0, label="person")


@pytest.mark.parametrize("sequence", SEQUENCES)
def test_nms_below_one_suppresses_overlaps(sequence: str) -> None:
    plain = make(det_path(sequence))
    suppressed = make(det_path(sequence), nms=0.3)
    assert suppressed.rows_kept <= plain.rows_kept
    for frame in suppressed.frames:
        boxes = np.array([d.box for d in suppressed.detect(None, frame)])
        overlap = iou_matrix(boxes, boxes)
        np.fill_diagonal(overlap, 0.0)
        assert overlap.max(initial=0.0) <= 0.3 + 1e-9, frame
        scores = [d.score for d in suppressed.detect(None, frame)]
        assert scores == sorted(scores, reverse=True)


def test_frames_outside_the_file_are_empty() -> None:
    detector = make(det_path("TUD-Campus"))
    assert detector.detect(None, 72) == [] and detector.detect(None, 10_000) == []


def test_frame_index_required() -> None:
    detector = make(det_path("TUD-Campus"))
    with pytest.raises(UserError, match="frame_index") as info:
        detector.detect(np.zeros((4, 4, 3), np.uint8))
    assert "\n" not in str(info.value)


def test_person_index_follows_the_label_set() -> None:
    detector = make(det_path("TUD-Campus"), dataset="VOC", classes=[])
    got = detector.detect(None, 1)
    assert {d.class_id for d in got} == {load_labels("VOC").index("person")}
    assert {d.label for d in got} == {"person"}


def test_class_filter_without_person_is_an_error() -> None:
    with pytest.raises(UserError, match="only 'person'") as info:
        make(det_path("TUD-Campus"), classes=["car"])
    assert "\n" not in str(info.value)


def test_result_lists_are_copies() -> None:
    detector = make(det_path("TUD-Campus"))
    detector.detect(None, 1).clear()
    assert len(detector.detect(None, 1)) == 6


def _one_line_error(path: Path, match: str) -> str:
    with pytest.raises(UserError, match=match) as info:
        DetectionsFileDetector(path, labels=["person"], confidence=0.0, nms=1.0)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_missing_file(tmp_path: Path) -> None:
    message = _one_line_error(tmp_path / "nope" / "det.txt", "not found")
    assert "nope" in message
    with pytest.raises(UserError, match="model not found"):  # the registry's own check
        make(tmp_path / "nope.txt")


@pytest.mark.parametrize("content,match", [
    ("1,-1,10,20,30,40\n", r"det.txt:1: 6 columns"),
    ("1,-1,10,20,30,40,0.9\nframe,id,x,y,w,h,score\n", r"det.txt:2: not a MOT row"),
    ("0,-1,10,20,30,40,0.9\n", r"frame number must be an integer >= 1"),
    ("1.5,-1,10,20,30,40,0.9\n", r"frame number must be an integer >= 1"),
    ("1,-1,10,20,-30,40,0.9\n", r"negative box size"),
    ("1,-1,10,nan,30,40,0.9\n", r"non-finite"),
])
def test_malformed_rows(tmp_path: Path, content: str, match: str) -> None:
    path = tmp_path / "det.txt"
    path.write_text(content)
    _one_line_error(path, match)


def test_binary_file(tmp_path: Path) -> None:
    path = tmp_path / "det.txt"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    _one_line_error(path, "not a text file")


def test_empty_file_and_other_separators(tmp_path: Path) -> None:
    empty = tmp_path / "empty.txt"
    empty.write_text("\n# no detections\n")
    assert DetectionsFileDetector(empty, labels=["person"]).frames == []
    spaced = tmp_path / "spaced.txt"
    spaced.write_text("2 -1 1 2 3 4 0.5\n2 -1 5 6 7 8 0.7 -1 -1 -1\n")
    rows = read_mot_detections(spaced)
    assert rows.shape == (2, 7)
    got = DetectionsFileDetector(spaced, labels=["person"]).detect(None, 2)
    assert [d.box for d in got] == [(5, 6, 7, 8), (1, 2, 3, 4)]


def test_pipeline_end_to_end_on_public_detections() -> None:
    """The detector is chosen by configuration only: Network.Architecture=detections-file."""
    sequence = shared_path("data", "mot15", "TUD-Campus")
    config = load_config(None).with_overrides({
        "Source.Path": str(sequence),
        "Network.Architecture": "detections-file",
        "Network.Model": str(det_path("TUD-Campus")),
        "Network.Confidence": 0.5,
        "Network.Nms": 1.0,
        "Tracker.Scheduler": "every_frame",
        "Tracker.RecoveryFrames": 0,  # every shown box is then a detection's
        "Logger.Status": False,
        "GUI.Enabled": False,
    })
    pipeline = Pipeline(config)
    assert isinstance(pipeline.detector, DetectionsFileDetector)
    results: list = []
    summary = pipeline.run([results.append])
    assert summary["frames_out"] == 71 and summary["detections_run"] == 71
    assert summary["detection_errors"] == 0
    assert [r.index for r in results] == list(range(1, 72))
    rows = file_rows("TUD-Campus")
    # Frame 1 shows its public detections at once (the first frame's tracks are shown).
    first = np.array([o.box for o in results[0].objects])
    expected = rows[rows[:, 0] == 1][:, 2:6]
    assert len(first) == len(expected)
    assert (iou_matrix(first, expected).max(axis=1) > 0.99).all()
    # Later frames: every shown object comes from that frame's rows (every_frame).
    for result in results[1:]:
        assert result.source == "network"
        frame_rows = rows[rows[:, 0] == result.index][:, 2:6]
        for obj in result.objects:
            assert iou_matrix(np.array([obj.box]), frame_rows).max(initial=0) >= 0.3, \
                (result.index, obj)
    assert sum(len(r.objects) for r in results) >= 0.8 * len(rows)
