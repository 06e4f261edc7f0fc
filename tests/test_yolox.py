"""YOLOX on real images, the detector registry's user errors, labels and class filtering."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from objecttracker.core.types import Detection
from objecttracker.network.common import letterbox, nms
from objecttracker.network.labels import load_labels, resolve_class_filter
from objecttracker.network.registry import DetectorSettings, available, create_detector
from objecttracker.core.errors import UserError
from tests.conftest import shared_path

# Person boxes (x1, y1, x2, y2, score) from yolox_nano at score >= 0.3, NMS 0.45.
REFERENCE = {
    "bus.jpg": [
        (50, 395, 216, 898, 0.86),
        (220, 402, 347, 855, 0.81),
        (685, 454, 810, 874, 0.70),
    ],
    "zidane.jpg": [
        (151, 201, 680, 713, 0.88),
        (688, 37, 1150, 707, 0.83),
    ],
}


def _create(model: str | Path, **overrides: object):
    settings: dict = dict(
        confidence=0.3, nms=0.45, input_size=None, classes=[], dataset="COCO"
    )
    settings.update(overrides)
    return create_detector(DetectorSettings.of(model, "yolox", **settings))


@pytest.fixture(scope="module")
def detector():
    det = _create(shared_path("models", "yolox_nano.onnx"))
    yield det
    det.close()


def _image(name: str) -> np.ndarray:
    frame = cv2.imread(str(shared_path("images", name)))
    assert frame is not None, name
    return frame


def _iou(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    """IoU of two (x1, y1, x2, y2) boxes."""
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _xyxy(d: Detection) -> tuple[float, float, float, float]:
    x, y, w, h = d.box
    return (x, y, x + w, y + h)


@pytest.mark.parametrize("image", sorted(REFERENCE))
def test_reference_person_boxes(detector, image: str) -> None:
    people = [d for d in detector.detect(_image(image)) if d.label == "person"]
    unmatched = list(people)
    for *ref_box, ref_score in REFERENCE[image]:
        best = max(unmatched, key=lambda d: _iou(_xyxy(d), tuple(ref_box)), default=None)
        assert best is not None, f"{image}: no detection for {ref_box}"
        assert _iou(_xyxy(best), tuple(ref_box)) >= 0.5, (image, ref_box, best)
        assert abs(best.score - ref_score) <= 0.05, (image, ref_box, best)
        unmatched.remove(best)
    assert not unmatched, f"{image}: extra person detections {unmatched}"


def test_detections_sorted_and_plain_floats(detector) -> None:
    dets = detector.detect(_image("bus.jpg"))
    assert dets, "expected detections on bus.jpg"
    scores = [d.score for d in dets]
    assert scores == sorted(scores, reverse=True)
    assert all(s >= 0.3 for s in scores)
    for d in dets:
        assert all(type(v) is float for v in d.box) and type(d.score) is float
        assert type(d.class_id) is int and d.label == load_labels("coco")[d.class_id]


def test_class_filter_person_only() -> None:
    det = _create(shared_path("models", "yolox_nano.onnx"), classes=["person"])
    dets = det.detect(_image("bus.jpg"))  # also has a bus at 0.9
    assert len(dets) == 3 and {d.label for d in dets} == {"person"}


def test_unknown_class_is_user_error(yolox_model: Path) -> None:
    with pytest.raises(UserError, match=r"unknown class 'notaclass' for COCO; valid: person, "):
        _create(yolox_model, classes=["notaclass"])


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert msg and "\n" not in msg
    return msg


def test_unknown_architecture(tmp_path: Path) -> None:
    assert "yolox" in available()
    with pytest.raises(UserError) as exc:
        create_detector(DetectorSettings.of(tmp_path / "any.onnx", "yolo9000", confidence=0.3,
                                            nms=0.45, input_size=None, classes=[], dataset="COCO"))
    msg = _one_line(exc)
    assert "yolo9000" in msg and "yolox" in msg


def test_missing_model(tmp_path: Path) -> None:
    missing = tmp_path / "nope.onnx"
    with pytest.raises(UserError) as exc:
        _create(missing)
    assert _one_line(exc) == f"model not found: {missing}"


def test_non_onnx_file(tmp_path: Path) -> None:
    bogus = tmp_path / "notes.onnx"
    bogus.write_text("this is not a model\n")
    with pytest.raises(UserError) as exc:
        _create(bogus)
    msg = _one_line(exc)
    assert msg.startswith(f"cannot load model {bogus}: ") and "Traceback" not in msg


def test_unknown_dataset(yolox_model: Path) -> None:
    with pytest.raises(UserError) as exc:
        _create(yolox_model, dataset="imagenet")
    assert "coco" in _one_line(exc)


def test_labels() -> None:
    labels = load_labels("COCO")
    assert len(labels) == 80 and len(set(labels)) == 80
    assert labels[:3] == ["person", "bicycle", "car"] and labels[-1] == "toothbrush"
    assert resolve_class_filter(labels, []) is None
    assert resolve_class_filter(labels, ["car", "Person"]) == {0, 2}


def test_letterbox_top_left_pad() -> None:
    frame = np.full((100, 200, 3), 7, dtype=np.uint8)
    canvas, r, pad = letterbox(frame, 416, pad_value=114)
    assert canvas.shape == (416, 416, 3) and r == pytest.approx(416 / 200) and pad == (0, 0)
    assert (canvas[:208] == 7).all() and (canvas[208:] == 114).all()


def test_nms_is_class_aware() -> None:
    boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [0, 0, 10, 10]], dtype=np.float32)
    keep = nms(boxes, np.array([0.8, 0.9, 0.7]), np.array([0, 0, 1]), 0.45)
    assert keep.tolist() == [1, 2]
