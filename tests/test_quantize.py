"""int8 YOLOX-nano from network.quantize: dynamic and static (QDQ, 8 TUD-Campus frames)."""

from __future__ import annotations

import collections
from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest

from objecttracker.evaluation.ap import detector_ap, iter_frames, person_boxes
from objecttracker.network.quantize import calibration_images, main, quantize
from objecttracker.network.registry import DetectorSettings, create_detector
from tests.conftest import shared_path
from objecttracker.tracker.geometry import iou_matrix

# yolox_nano person boxes on bus.jpg (x1, y1, x2, y2, score) at score >= 0.3, NMS 0.45.
BUS = [(50, 395, 216, 898, 0.86), (220, 402, 347, 855, 0.81), (685, 454, 810, 874, 0.70)]
FLOAT_TUD_AP = 0.743  # the float model with this AP code (continuous IoU); reference 0.748


@pytest.fixture(scope="module")
def yolox() -> Path:
    return shared_path("models", "yolox_nano.onnx")


@pytest.fixture(scope="module")
def quantized(yolox: Path, tmp_path_factory) -> dict[str, tuple[Path, dict]]:
    out = tmp_path_factory.mktemp("int8")
    tud = shared_path("data", "mot15", "TUD-Campus")
    return {
        "dynamic": (out / "dyn.onnx", quantize(yolox, out / "dyn.onnx")),
        "static": (out / "static.onnx",
                   quantize(yolox, out / "static.onnx", calibration=tud, max_images=8)),
    }


def _detector(path: Path, classes=("person",)):
    return create_detector(DetectorSettings.of(path, "yolox", confidence=0.3, nms=0.45,
                                               input_size=None, classes=list(classes),
                                               dataset="COCO"))


def _ops(path: Path) -> collections.Counter:
    return collections.Counter(n.op_type for n in onnx.load(str(path)).graph.node)


@pytest.mark.parametrize("mode", ["dynamic", "static"])
def test_result_is_int8_and_smaller(quantized, yolox: Path, mode: str) -> None:
    path, info = quantized[mode]
    assert info["mode"] == mode and path.is_file()
    assert path.stat().st_size < 0.4 * yolox.stat().st_size  # 3.7 MB -> ~1.1 MB
    ops = _ops(path)
    if mode == "dynamic":
        assert ops["ConvInteger"] > 50 and ops["DynamicQuantizeLinear"] > 0
        assert info["excluded"] == 31  # 30 depthwise convolutions + the first one
    else:
        assert ops["QuantizeLinear"] > 50 and ops["DequantizeLinear"] > 100
        assert info["images"] == 8
    assert max(o.version for o in onnx.load(str(path)).opset_import if o.domain == "") >= 13


@pytest.mark.parametrize("mode", ["dynamic", "static"])
def test_int8_still_finds_the_bus_people(quantized, mode: str) -> None:
    # Measured: both variants find all three reference people (IoU 0.87-0.94; scores
    # 0.85/0.76/0.54 dynamic, 0.88/0.69/0.81 static, against 0.86/0.81/0.70 in float);
    # the assertion keeps the floor of two.
    path, _ = quantized[mode]
    detector = _detector(path)
    try:
        people = detector.detect(cv2.imread(str(shared_path("images", "bus.jpg"))))
    finally:
        detector.close()
    boxes = np.array([d.box for d in people]).reshape(-1, 4)
    ref = np.array([(x1, y1, x2 - x1, y2 - y1) for x1, y1, x2, y2, _ in BUS], dtype=float)
    overlap = iou_matrix(ref, boxes)
    matched = int((overlap.max(axis=1, initial=0.0) >= 0.5).sum())
    assert matched >= 2, (mode, overlap.round(2), [d.score for d in people])


@pytest.mark.parametrize("mode", ["dynamic", "static"])
def test_int8_person_ap_close_to_float(quantized, mode: str) -> None:
    """Person AP@0.5 on the 71 TUD-Campus frames: measured 0.742 dynamic, 0.744 static.

    (The static model is calibrated on 8 of these frames: activation ranges only, no
    labels, as a deployment would calibrate on its own camera's frames.)
    """
    path, _ = quantized[mode]
    tud = shared_path("data", "mot15", "TUD-Campus")
    detector = _detector(path)
    try:
        result = detector_ap(detector, iter_frames(tud), person_boxes(tud / "gt" / "gt.txt"))
    finally:
        detector.close()
    assert result["ap"] >= FLOAT_TUD_AP - 0.03, result["ap"]


def test_calibration_images_evenly_spaced(tmp_path: Path) -> None:
    for i in range(10):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), np.zeros((4, 4, 3), np.uint8))
    (tmp_path / "notes.txt").write_text("not an image")
    picked = calibration_images(tmp_path, 4)
    assert [p.name for p in picked] == ["000.png", "003.png", "006.png", "009.png"]
    assert len(calibration_images(tmp_path, 50)) == 10


def _fails_with(capsys, argv: list[str], text: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("objecttracker.network.quantize: error: ") and "\n" not in err, err
    assert text in err, err


def test_cli_errors(capsys, yolox: Path, tmp_path: Path) -> None:
    out = str(tmp_path / "q.onnx")
    _fails_with(capsys, [str(tmp_path / "missing.onnx"), out], "model not found")
    text = tmp_path / "model.onnx"
    text.write_text("not a model")
    _fails_with(capsys, [str(text), out], "cannot read")
    _fails_with(capsys, [str(yolox), str(yolox)], "is the input model")
    _fails_with(capsys, [str(yolox), str(tmp_path)], "is a folder")
    _fails_with(capsys, [str(yolox), out, "--calibration", str(tmp_path / "nope")],
                "calibration folder not found")
    empty = tmp_path / "empty"
    empty.mkdir()
    _fails_with(capsys, [str(yolox), out, "--calibration", str(empty)], "no images")
    _fails_with(capsys, [str(yolox), out, "--calibration",
                         str(shared_path("images")), "--arch", "resnet"],
                "unknown detector architecture 'resnet'")
    _fails_with(capsys, [str(yolox), out, "--max-images", "0", "--calibration",
                         str(shared_path("images"))], "--max-images must be at least 1")
    assert not Path(out).exists()


def test_cli_dynamic_summary_line(capsys, yolox: Path, tmp_path: Path) -> None:
    out = tmp_path / "sub" / "yolox_int8.onnx"
    assert main([str(yolox), str(out)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"wrote {out} (dynamic int8, per-channel") and out.is_file()
