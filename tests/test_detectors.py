"""The detector zoo: three real models on every backend, built YOLOv5/YOLOv8 graphs, layouts.

Real models (``../shared/models``) must reproduce the reference person boxes of
``../shared/README.md`` on ``bus.jpg`` and ``zidane.jpg`` on onnxruntime, OpenCV DNN
and OpenVINO, and the backends must agree. The YOLOv5- and YOLOv8-style decoders have no
real model here, so small ONNX graphs are built whose output is a known tensor (plus
``0 * sum(input)``, so the graph really consumes its input): the decoded boxes are
then known exactly, through the letterbox inverse.
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest

from objecttracker.network.backends import BackendSettings, open_backend
from objecttracker.core.types import Detection
from objecttracker.network.common import NetworkDetector
from objecttracker.network.fastestdet import FastestDetDetector
from objecttracker.network.layouts import LAYOUTS, LayoutMatch, cells, detect_layouts, match_layout
from objecttracker.network.nanodet import NanoDetDetector
from objecttracker.network.registry import DetectorSettings, create_detector
from objecttracker.network.yolo_generic import YoloV5Detector, YoloV8Detector
from objecttracker.network.yolox import YoloxDetector
from objecttracker.pipeline.config import load_config
from objecttracker.core.errors import UserError
from objecttracker.pipeline.runner import Pipeline
from tests.conftest import shared_path, sparse_schedulers
from tests.test_cli import assert_bad_input, run_cli

BACKENDS = ("onnxruntime", "opencv", "openvino")
C = 80  # COCO
PERSON, CAR = 0, 2

# Reference person boxes (x1, y1, x2, y2, score) from ../shared/README.md, NMS 0.45.
MODELS: dict[str, tuple[str, type, float, dict[str, list[tuple[float, ...]]]]] = {
    "yolox": ("yolox_nano.onnx", YoloxDetector, 0.3, {
        "bus.jpg": [(50, 395, 216, 898, 0.86), (220, 402, 347, 855, 0.81),
                    (685, 454, 810, 874, 0.70)],
        "zidane.jpg": [(151, 201, 680, 713, 0.88), (688, 37, 1150, 707, 0.83)],
    }),
    "nanodet": ("nanodet_m_320.onnx", NanoDetDetector, 0.35, {
        "bus.jpg": [(52, 394, 221, 886, 0.77), (217, 400, 350, 853, 0.63),
                    (679, 459, 810, 872, 0.53)],
        # The README marks the third box "below threshold", yet it scores 0.39 >= 0.35
        # there and here, so it is expected at this threshold.
        "zidane.jpg": [(731, 32, 1156, 710, 0.76), (136, 191, 714, 711, 0.71),
                       (1093, 269, 1280, 707, 0.39)],
    }),
    "fastestdet": ("fastestdet_352.onnx", FastestDetDetector, 0.5, {
        "bus.jpg": [(45, 381, 217, 900, 0.88), (215, 404, 334, 867, 0.88),
                    (-24, 572, 64, 844, 0.63)],
        "zidane.jpg": [(641, 42, 1140, 737, 0.85), (152, 214, 680, 762, 0.82)],
    }),
}


def model_path(arch: str) -> Path:
    return shared_path("models", MODELS[arch][0])


def make(arch: str, model: str | Path, **overrides: object) -> NetworkDetector:
    settings: dict = dict(confidence=0.3, nms=0.45, input_size=None, classes=[],
                          dataset="COCO")
    settings.update(overrides)
    detector = create_detector(DetectorSettings.of(model, arch, **settings))
    assert isinstance(detector, NetworkDetector)
    return detector


def image(name: str) -> np.ndarray:
    frame = cv2.imread(str(shared_path("images", name)))
    assert frame is not None, name
    return frame


def xyxy(d: Detection) -> tuple[float, float, float, float]:
    x, y, w, h = d.box
    return (x, y, x + w, y + h)


def iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """IoU of two (x1, y1, x2, y2) boxes."""
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def one_line(exc: pytest.ExceptionInfo) -> str:
    message = str(exc.value)
    assert message and "\n" not in message and "Traceback" not in message
    return message


@pytest.fixture(scope="module")
def detectors():
    """Every real model on every backend, named and with the reference threshold."""
    made: dict[tuple[str, str], NetworkDetector] = {}
    for arch, (_, _, threshold, _) in MODELS.items():
        for backend in BACKENDS:
            made[arch, backend] = make(arch, model_path(arch), confidence=threshold,
                                       classes=["person"], backend=backend)
    yield made
    for detector in made.values():
        detector.close()


# -- real models ------------------------------------------------------------------------

@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("arch", sorted(MODELS))
def test_reference_person_boxes(detectors, arch: str, backend: str) -> None:
    detector = detectors[arch, backend]
    assert type(detector) is MODELS[arch][1] and detector.backend.name == backend
    for name, reference in MODELS[arch][3].items():
        people = detector.detect(image(name))
        unmatched = list(people)
        for *ref_box, ref_score in reference:
            best = max(unmatched, key=lambda d: iou(xyxy(d), tuple(ref_box)), default=None)
            assert best is not None, f"{arch}/{backend} {name}: nothing for {ref_box}"
            assert iou(xyxy(best), tuple(ref_box)) >= 0.5, (name, ref_box, best)
            assert abs(best.score - ref_score) <= 0.05, (name, ref_box, best)
            unmatched.remove(best)
        assert not unmatched, f"{arch}/{backend} {name}: extra people {unmatched}"
        assert all(d.label == "person" and d.score >= MODELS[arch][2] for d in people)


@pytest.mark.parametrize("arch", sorted(MODELS))
@pytest.mark.parametrize("other", ["opencv", "openvino"])
def test_backends_agree(detectors, arch: str, other: str) -> None:
    """OpenCV DNN and OpenVINO (float32) give onnxruntime's detections, to 0.1 %."""
    for frame in reference_frames():
        a = detectors[arch, "onnxruntime"].detect(frame)
        b = detectors[arch, other].detect(frame)
        assert [d.class_id for d in a] == [d.class_id for d in b]
        np.testing.assert_allclose([d.box for d in a], [d.box for d in b], rtol=1e-3, atol=1e-3)
        np.testing.assert_allclose([d.score for d in a], [d.score for d in b], rtol=1e-3)


def reference_frames() -> list[np.ndarray]:
    return [image("bus.jpg"), image("zidane.jpg"),
            cv2.imread(str(shared_path("data", "mot15", "TUD-Campus", "img1", "000001.jpg")))]


def bf16_units() -> bool:
    import openvino as ov

    return "BF16" in ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")


@pytest.mark.parametrize("arch", ["nanodet", "yolox"])
def test_openvino_bf16_keeps_the_detections(detectors, arch: str) -> None:
    """``Network.Precision: bf16`` finds every person float32 finds clearly (at least
    0.05 over the threshold), in the same place (IoU >= 0.9; measured >= 0.95) with
    about its score (within 0.03); near the threshold a detection may come or go.
    Not FastestDet: under bf16 its 0.76 person on bus.jpg moves (IoU 0.6-0.8) or
    drops to 0.58, depending on the run (docs/detectors.md#backends)."""
    threshold = MODELS[arch][2]
    bf16 = make(arch, model_path(arch), confidence=threshold, classes=["person"],
                backend="openvino", precision="bf16")
    try:
        assert bf16.backend.describe() == \
            f"openvino (CPU, {'bf16' if bf16_units() else 'f32'})"
        for frame in reference_frames():
            found = bf16.detect(frame)
            for det in detectors[arch, "onnxruntime"].detect(frame):
                if det.score < threshold + 0.05:
                    continue
                twin = max(found, key=lambda d: iou(xyxy(d), xyxy(det)))
                assert iou(xyxy(twin), xyxy(det)) >= 0.9, (arch, det, twin)
                assert abs(twin.score - det.score) <= 0.03, (arch, det, twin)
    finally:
        bf16.close()


def test_openvino_leaves_its_threads_unpinned(detectors) -> None:
    """OpenVINO pins a compiled model's threads from the first core on by default, so
    two network workers (or one beside the tracker thread) would share a core: every
    OpenVINO detector runs unpinned (docs/detectors.md#backends says why)."""
    for arch in MODELS:
        compiled = detectors[arch, "openvino"].backend._compiled  # the plugin's own view
        assert compiled.get_property("ENABLE_CPU_PINNING") is False, arch


def test_precision_other_than_f32_needs_openvino() -> None:
    with pytest.raises(UserError) as exc:
        make("yolox", model_path("yolox"), precision="bf16")
    assert one_line(exc) == "precision bf16 needs backend openvino (onnxruntime runs f32)"
    with pytest.raises(UserError) as exc:
        make("yolox", model_path("yolox"), backend="openvino", precision="f8")
    assert one_line(exc) == "unknown precision 'f8'; valid: f32, bf16"


@pytest.mark.parametrize("arch", sorted(MODELS))
def test_auto_picks_the_real_layouts(arch: str) -> None:
    detector = make("auto", model_path(arch))
    assert type(detector) is MODELS[arch][1]
    assert detector.match.layout == arch
    if arch == "nanodet":  # outputs paired by shape, whatever their (scrambled) names say
        shapes = [detector.backend.output_shapes[i] for i in detector.match.outputs]
        assert shapes == [(1600, 80), (1600, 32), (400, 80), (400, 32), (100, 80), (100, 32)]
        assert detector.match.bins == 8
    detector.close()


def test_mismatched_architecture_is_one_line() -> None:
    with pytest.raises(UserError) as exc:
        make("fastestdet", model_path("yolox"))
    message = one_line(exc)
    assert "does not match architecture 'fastestdet'" in message
    assert "outputs [1, 3549, 85]" in message and "expected [1, 85, 26, 26]" in message
    with pytest.raises(UserError) as exc:
        make("yolox", model_path("nanodet"), backend="opencv")
    assert "[1600, 80]" in one_line(exc) and "expected [1, 2100, 85]" in one_line(exc)


def test_wrong_dataset_shows_up_as_layout_mismatch() -> None:
    with pytest.raises(UserError) as exc:
        make("auto", model_path("yolox"), dataset="VOC")
    message = one_line(exc)
    assert "matches no known layout with 20 classes (VOC)" in message
    assert "[1, 3549, 85]" in message and "yolox [1, 3549, 25]" in message


def test_cli_mismatched_layout_exits_2(tmp_path: Path) -> None:
    tud = shared_path("data", "mot15", "TUD-Campus")
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud), "--output", str(out),
                   "--set", "Network.Architecture=nanodet",
                   "--set", f"Network.Model={model_path('yolox')}")
    assert_bad_input(proc, out, "does not match architecture 'nanodet'", "[1, 3549, 85]")


@pytest.mark.parametrize("backend", BACKENDS)
def test_input_size_on_a_static_model(backend: str) -> None:
    """The 416 YOLOX file runs at 320 and 640 (symbolic dims on onnxruntime)."""
    for side, rows in ((320, 2100), (640, 8400)):
        detector = make("auto", model_path("yolox"), input_size=side, classes=["person"],
                        backend=backend)
        assert detector.input_hw == (side, side)
        assert detector.backend.output_shapes == [(1, rows, 85)]
        people = detector.detect(image("bus.jpg"))
        for *ref_box, _ in MODELS["yolox"][3]["bus.jpg"]:
            assert max(iou(xyxy(d), tuple(ref_box)) for d in people) >= 0.5, (side, ref_box)
        detector.close()


@pytest.mark.parametrize("backend", BACKENDS)
def test_input_size_a_graph_cannot_take(backend: str) -> None:
    with pytest.raises(UserError) as exc:
        make("auto", model_path("nanodet"), input_size=416, backend=backend)
    assert "cannot run at input 416x416" in one_line(exc)


def test_unavailable_provider_falls_back_with_one_warning(caplog) -> None:
    with caplog.at_level(logging.WARNING, logger="objecttracker.network.backends"):
        detector = make("yolox", model_path("yolox"),
                        providers=["CUDAExecutionProvider", "tensorrt"])
    warnings = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1 and "\n" not in warnings[0].getMessage()
    assert "CUDAExecutionProvider" in warnings[0].getMessage()
    assert detector.backend.describe() == "onnxruntime (CPUExecutionProvider)"
    assert len(detector.detect(image("zidane.jpg"))) >= 2
    detector.close()
    with pytest.raises(UserError) as exc:
        make("yolox", model_path("yolox"), providers=["CUDAA"])
    assert "unknown onnxruntime execution provider 'CUDAA'" in one_line(exc)


def test_unavailable_opencv_target_falls_back_with_one_warning(caplog) -> None:
    with caplog.at_level(logging.WARNING, logger="objecttracker.network.backends"):
        backend = open_backend(model_path("fastestdet"), BackendSettings(
            "opencv", opencv_backend="cuda", opencv_target="cuda_fp16"))
    assert len([r for r in caplog.records if r.levelno >= logging.WARNING]) == 1
    assert backend.describe() == "opencv (default/cpu)"
    with pytest.raises(UserError) as exc:
        open_backend(model_path("fastestdet"), BackendSettings("opencv", opencv_target="gpu"))
    assert "Network.OpencvTarget 'gpu'" in one_line(exc)


@pytest.mark.parametrize("backend", BACKENDS)
def test_unreadable_model_is_one_line(tmp_path: Path, backend: str) -> None:
    bogus = tmp_path / "notes.onnx"
    bogus.write_text("this is not a model\n")
    with pytest.raises(UserError) as exc:
        make("auto", bogus, backend=backend)
    assert one_line(exc).startswith(f"cannot load model {bogus}: ")


def test_backend_output_order_and_shapes_agree() -> None:
    a = open_backend(model_path("nanodet"), BackendSettings("onnxruntime"))
    b = open_backend(model_path("nanodet"), BackendSettings("opencv"))
    assert a.output_names == b.output_names and a.output_shapes == b.output_shapes
    assert a.input_shape == b.input_shape == (1, 3, 320, 320)
    blob = np.random.default_rng(0).normal(size=a.input_shape).astype(np.float32)
    for x, y in zip(a.run(blob), b.run(blob)):
        np.testing.assert_allclose(x, y, rtol=1e-3, atol=1e-4)


# -- built YOLOv5 / YOLOv8 graphs -------------------------------------------------------

def build_model(path: Path, outputs: list[np.ndarray], hw: tuple[int, int] = (64, 64)) -> Path:
    """An ONNX model with input ``1x3xHxW`` whose outputs are ``value + 0 * sum(input)``."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    nodes = [helper.make_node("ReduceSum", ["images"], ["total"], keepdims=0),
             helper.make_node("Mul", ["total", "zero"], ["nothing"])]
    inits = [numpy_helper.from_array(np.zeros((), np.float32), "zero")]
    infos = []
    for i, value in enumerate(outputs):
        inits.append(numpy_helper.from_array(value.astype(np.float32), f"value{i}"))
        nodes.append(helper.make_node("Add", [f"value{i}", "nothing"], [f"out{i}"]))
        infos.append(helper.make_tensor_value_info(f"out{i}", TensorProto.FLOAT,
                                                   list(value.shape)))
    graph = helper.make_graph(
        nodes, "known_outputs",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, *hw])],
        infos, initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def rows(n: int, width: int, entries: list[tuple[int, list[float], int, float, float | None]]
         ) -> np.ndarray:
    """``[n, width]`` zeros with ``(row, cx cy w h, class, class score, obj)`` filled in."""
    out = np.zeros((n, width), np.float32)
    has_obj = width == 5 + C
    for row, box, class_id, score, obj in entries:
        out[row, 0:4] = box
        if has_obj:
            out[row, 4] = obj
        out[row, (5 if has_obj else 4) + class_id] = score
    return out


# Input-pixel centre boxes and the frame box (x, y, w, h) they map to through the
# centred letterbox of a 128x64 (w x h) frame on a 64x64 canvas: r = 0.5, pad_y = 16,
# so frame = ((x - 0) / 0.5, (y - 16) / 0.5).
FRAME = np.zeros((64, 128, 3), np.uint8)
BOX_A = [32, 32, 16, 8]     # corners (24, 28)-(40, 36) -> frame (48, 24, 32, 16)
BOX_A2 = [33, 32, 16, 8]    # overlaps A (IoU 0.88): suppressed when the same class
BOX_B = [10, 20, 8, 12]     # corners (6, 14)-(14, 26) -> frame (12, -4, 16, 24)
FRAME_A, FRAME_B = (48.0, 24.0, 32.0, 16.0), (12.0, -4.0, 16.0, 24.0)


@pytest.fixture(scope="module")
def yolov5_model(tmp_path_factory) -> Path:
    n = 3 * sum(cells((64, 64), (8, 16, 32)))  # 252
    out = rows(n, 5 + C, [
        (0, BOX_A, PERSON, 0.8, 0.9),      # 0.72
        (7, BOX_A2, PERSON, 0.5, 0.9),     # 0.45, suppressed by row 0
        (100, BOX_A, CAR, 0.85, 0.8),      # 0.68, another class: kept
        (251, BOX_B, PERSON, 0.7, 0.5),    # 0.35
        (30, BOX_B, CAR, 0.2, 0.5),        # 0.10, below the threshold
    ])
    return build_model(tmp_path_factory.mktemp("v5") / "yolov5.onnx", [out[None]])


@pytest.fixture(scope="module")
def yolov8_model(tmp_path_factory) -> Path:
    hw = (64, 96)  # rectangular: 8x12 + 4x6 + 2x3 = 126 cells
    n = sum(cells(hw, (8, 16, 32)))
    # The same scene on a 96x64 (w x h) canvas: the 128x64 frame is scaled by
    # min(64/64, 96/128) = 0.75 to 96x48 and centred (pad_x = 0, pad_y = 8), so the
    # frame boxes FRAME_A, FRAME_B sit at input centres (48, 32) and (15, 14).
    out = rows(n, 4 + C, [
        (0, [48, 32, 24, 12], PERSON, 0.72, None),
        (5, [49, 32, 24, 12], PERSON, 0.45, None),   # suppressed by row 0
        (125, [48, 32, 24, 12], CAR, 0.68, None),
        (60, [15, 14, 12, 18], PERSON, 0.35, None),
        (61, [15, 14, 12, 18], CAR, 0.1, None),      # below the threshold
    ])
    return build_model(tmp_path_factory.mktemp("v8") / "yolov8.onnx", [out.T[None]], hw)


def summary(dets: list[Detection]) -> list[tuple]:
    return [(d.label, round(d.score, 4), tuple(round(v, 3) for v in d.box)) for d in dets]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("arch", ["yolov5", "auto"])
def test_yolov5_decoding(yolov5_model: Path, arch: str, backend: str) -> None:
    detector = make(arch, yolov5_model, backend=backend)
    assert type(detector) is YoloV5Detector and detector.backend.output_shapes == [(1, 252, 85)]
    assert summary(detector.detect(FRAME)) == [
        ("person", 0.72, FRAME_A), ("car", 0.68, FRAME_A), ("person", 0.35, FRAME_B)]
    person_only = make(arch, yolov5_model, backend=backend, classes=["person"], confidence=0.5)
    assert summary(person_only.detect(FRAME)) == [("person", 0.72, FRAME_A)]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("arch", ["yolov8", "auto"])
def test_yolov8_decoding(yolov8_model: Path, arch: str, backend: str) -> None:
    detector = make(arch, yolov8_model, backend=backend)
    assert type(detector) is YoloV8Detector and detector.input_hw == (64, 96)
    assert detector.backend.output_shapes == [(1, 84, 126)]
    assert summary(detector.detect(FRAME)) == [
        ("person", 0.72, FRAME_A), ("car", 0.68, FRAME_A), ("person", 0.35, FRAME_B)]


def test_ultralytics_preprocessing(yolov5_model: Path) -> None:
    """Centred letterbox padded 114, BGR -> RGB, / 255."""
    detector = make("yolov5", yolov5_model)
    frame = np.zeros((64, 128, 3), np.uint8)
    frame[..., 0], frame[..., 2] = 255, 51  # blue, red
    blob, transform = detector.preprocess(frame)
    assert blob.shape == (1, 3, 64, 64) and blob.dtype == np.float32
    assert (transform.scale_x, transform.pad_x, transform.pad_y) == (0.5, 0, 16)
    np.testing.assert_allclose(blob[0, :, 16:48, :].reshape(3, -1).mean(axis=1),
                               [0.2, 0.0, 1.0], atol=1e-6)  # R, G, B
    np.testing.assert_allclose(blob[0, :, :16, :], 114 / 255, atol=1e-6)


def test_named_generic_layout_mismatch(yolov5_model: Path, yolov8_model: Path) -> None:
    with pytest.raises(UserError) as exc:
        make("yolov8", yolov5_model)
    message = one_line(exc)
    assert "outputs [1, 252, 85]" in message and "expected [1, 84, 84]" in message
    with pytest.raises(UserError) as exc:
        make("yolov5", yolov8_model)
    assert "expected [1, 378, 85]" in one_line(exc)
    with pytest.raises(UserError) as exc:  # yolov5's 3 anchors/cell is not YOLOX's 1
        make("yolox", yolov5_model)
    assert "expected [1, 84, 85]" in one_line(exc)


@pytest.mark.parametrize("backend", BACKENDS)
def test_layoutless_model_is_one_line(tmp_path: Path, backend: str) -> None:
    model = build_model(tmp_path / "odd.onnx", [np.zeros((1, 10), np.float32),
                                                np.zeros((1, 7, 7), np.float32)])
    with pytest.raises(UserError) as exc:
        make("auto", model, backend=backend)
    message = one_line(exc)
    assert "matches no known layout" in message and "outputs [1, 10] [1, 7, 7]" in message
    for name in LAYOUTS:
        assert f"{name} [" in message


# -- layouts on shapes alone ------------------------------------------------------------

@pytest.mark.parametrize("hw", [(416, 416), (320, 320), (384, 640)])
def test_layouts_are_exclusive_and_recognised(hw: tuple[int, int]) -> None:
    h, w = hw
    n3 = sum(cells(hw, (8, 16, 32)))
    cases = {
        "yolox": [(1, n3, 85)],
        "yolov5": [(1, 3 * n3, 85)],
        "yolov8": [(1, 84, n3)],
        "fastestdet": [(1, 85, h // 16, w // 16)],
        "nanodet": [(n, 80) for n in cells(hw, (8, 16, 32))][::-1]
        + [(n, 32) for n in cells(hw, (8, 16, 32))],
    }
    for name, shapes in cases.items():
        found = detect_layouts(shapes, C, hw)
        assert [m.layout for m in found] == [name], (name, shapes, found)
        for other in LAYOUTS:
            assert (match_layout(other, shapes, C, hw) is not None) == (other == name)
    nano = match_layout("nanodet", cases["nanodet"], C, hw)
    assert nano == LayoutMatch("nanodet", (2, 3, 1, 4, 0, 5), (8, 16, 32), 8)
    assert detect_layouts([(1, 84, 85)], C, hw) == []  # no layout at this size
    assert detect_layouts(cases["yolox"], 20, hw) == []  # wrong class count


# -- the pipeline, architecture chosen by config keys only ----------------------------------

PIPELINE_CASES = [(arch, backend) for arch in sorted(MODELS) for backend in BACKENDS] + [
    ("yolov5", "onnxruntime"), ("yolov8", "opencv")]


@pytest.mark.parametrize("arch,backend", PIPELINE_CASES)
def test_pipeline_runs_each_architecture(arch: str, backend: str, yolov5_model: Path,
                                         yolov8_model: Path) -> None:
    model = {"yolov5": yolov5_model, "yolov8": yolov8_model}.get(arch) or model_path(arch)
    threshold = MODELS[arch][2] if arch in MODELS else 0.3
    tud = shared_path("data", "mot15", "TUD-Campus")
    config = load_config(None).with_overrides({
        "Source.Path": str(tud), "Source.MaxFrames": 8, "Logger.Status": False,
        "Network.Architecture": arch, "Network.Model": str(model),
        "Network.Backend": backend, "Network.Confidence": threshold,
        "Tracker.Scheduler": "every_frame"})
    pipeline = Pipeline(config)
    assert type(pipeline.detector).__name__ == {
        "yolox": "YoloxDetector", "nanodet": "NanoDetDetector",
        "fastestdet": "FastestDetDetector", "yolov5": "YoloV5Detector",
        "yolov8": "YoloV8Detector"}[arch]
    results: list = []
    summary_ = pipeline.run([results.append])
    assert [r.index for r in results] == list(range(1, 9))
    assert summary_["detections_run"] == 8 and summary_["detection_errors"] == 0
    if arch in MODELS:  # TUD-Campus has people in every frame
        assert sum(bool(r.objects) for r in results) >= 6


@pytest.mark.parametrize("scheduler, setting, expected", [
    ("every_frame", "auto", True), ("interval", "auto", False), ("adaptive", "auto", False),
    ("interval", True, True), ("every_frame", False, False)])
def test_spin_wait_reaches_the_onnxruntime_session(yolox_model: Path, scheduler: str,
                                                   setting, expected: bool) -> None:
    from objecttracker.pipeline.runner import build_detector, spin_wait

    config = load_config(None).with_overrides({
        "Network.Model": str(yolox_model), "Tracker.Scheduler": scheduler,
        "Network.SpinWait": setting})
    assert spin_wait(config) is expected
    detector = build_detector(config)
    try:
        entry = detector.backend._options.get_session_config_entry(
            "session.intra_op.allow_spinning")
        assert entry == ("1" if expected else "0")
        assert detector.detect(cv2.imread(str(shared_path("images", "bus.jpg"))))  # still runs
    finally:
        detector.close()


def test_auto_inference_threads_leave_a_core_unless_detecting_every_frame() -> None:
    from objecttracker.pipeline.runner import inference_threads, usable_cores

    base = load_config(None)
    every = base.with_overrides({"Tracker.Scheduler": "every_frame"})
    assert inference_threads(every) == 0  # the backend's default: every core
    for scheduler in sparse_schedulers():
        config = base.with_overrides({"Tracker.Scheduler": scheduler})
        assert inference_threads(config) == max(1, usable_cores() - 1)
    assert inference_threads(base.with_overrides({"Network.Threads": 3})) == 3
