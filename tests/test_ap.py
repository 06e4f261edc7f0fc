"""VOC all-points AP@0.5: hand-computed cases, edge cases, and the real detectors on TUD-Campus."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

from evaluation.ap import average_precision, detector_ap, iter_frames, load_gt, voc_ap
from network.base import Detection
from network.registry import available, create_detector
from tests.conftest import shared_path

# --------------------------------------------------------------------------- hand-computed
# Ground truth: frame 1 has A=(0,0,10,10) and B=(20,0,10,10); frame 2 has C=(0,0,10,10);
# frame 3 has none. Detections (x, y, w, h, score):
#   d1 f1 (0,0,10,10)   0.9 -> IoU 1 with A              -> TP (A matched)
#   d2 f1 (1,0,10,10)   0.8 -> best is A, IoU 90/110=0.82, A already matched -> FP
#   d3 f2 (50,50,10,10) 0.7 -> no overlap with C          -> FP
#   d4 f1 (20,0,10,10)  0.6 -> IoU 1 with B              -> TP
#   d5 f3 (0,0,10,10)   0.5 -> frame without GT           -> FP
# In score order: TP FP FP TP FP; 3 GT boxes (C is never found).
#   recall    = 1/3, 1/3, 1/3, 2/3, 2/3
#   precision = 1/1, 1/2, 1/3, 2/4, 2/5
# Envelope (max precision at any recall to the right): 1, .5, .5, .5, .4.
# All-points AP = sum over recall steps of (step width) x (envelope after the step):
#   (1/3 - 0) * 1  +  (2/3 - 1/3) * 0.5  +  (1 - 2/3) * 0  =  1/3 + 1/6  =  0.5
HAND_GT = {1: [(0, 0, 10, 10), (20, 0, 10, 10)], 2: [(0, 0, 10, 10)], 3: []}
HAND_DETS = {
    1: [(0, 0, 10, 10, 0.9), (1, 0, 10, 10, 0.8), (20, 0, 10, 10, 0.6)],
    2: [(50, 50, 10, 10, 0.7)],
    3: [(0, 0, 10, 10, 0.5)],
}


def test_hand_computed_case() -> None:
    result = average_precision(HAND_DETS, HAND_GT)
    assert result["ap"] == pytest.approx(0.5)
    assert (result["tp"], result["fp"], result["gt"]) == (2, 3, 3)
    assert result["precision"] == pytest.approx(2 / 5)
    assert result["recall"] == pytest.approx(2 / 3)
    assert np.allclose(result["recall_curve"], [1 / 3, 1 / 3, 1 / 3, 2 / 3, 2 / 3])
    assert np.allclose(result["precision_curve"], [1, 1 / 2, 1 / 3, 2 / 4, 2 / 5])


def test_input_forms_agree() -> None:
    as_arrays = {f: np.array(rows, dtype=float).reshape(-1, 5) for f, rows in HAND_DETS.items()}
    as_detections = {f: [Detection(box=r[:4], score=r[4], class_id=0, label="person")
                         for r in rows] for f, rows in HAND_DETS.items()}
    gt_arrays = {f: np.array(b, dtype=float).reshape(-1, 4) for f, b in HAND_GT.items()}
    for dets in (as_arrays, as_detections):
        assert average_precision(dets, gt_arrays)["ap"] == pytest.approx(0.5)


def test_frame_order_does_not_matter() -> None:
    reversed_dets = dict(reversed(list(HAND_DETS.items())))
    assert average_precision(reversed_dets, HAND_GT)["ap"] == pytest.approx(0.5)


def test_best_score_takes_the_box_even_with_lower_iou() -> None:
    # One GT; the 0.9 detection overlaps it at 0.6, the 0.8 one at 1.0: the 0.9 one is
    # the TP (greedy by score), the better-placed one a duplicate FP.
    # -> TP, FP; recall 1, 1; precision 1, 1/2; AP = 1.
    gt = {1: [(0, 0, 10, 10)]}
    dets = {1: [(0, 0, 10, 6, 0.9), (0, 0, 10, 10, 0.8)]}
    result = average_precision(dets, gt)
    assert (result["tp"], result["fp"]) == (1, 1)
    assert result["ap"] == pytest.approx(1.0)


def test_false_positive_ranked_first_halves_ap() -> None:
    # FP (0.9) then TP (0.8): precision 0, 1/2 at recall 0, 1 -> envelope 1/2 -> AP 0.5.
    result = average_precision({1: [(50, 50, 5, 5, 0.9), (0, 0, 10, 10, 0.8)]},
                               {1: [(0, 0, 10, 10)]})
    assert result["ap"] == pytest.approx(0.5)


def test_iou_threshold_is_inclusive() -> None:
    # (0,0,10,10) against (0,0,10,20): IoU = 100 / 200 = 0.5 exactly -> a match at 0.5.
    assert average_precision({1: [(0, 0, 10, 10, 1.0)]}, {1: [(0, 0, 10, 20)]})["tp"] == 1
    assert average_precision({1: [(0, 0, 10, 10, 1.0)]}, {1: [(0, 0, 10, 20)]},
                             iou=0.51)["tp"] == 0


def test_inclusive_pixels() -> None:
    # (0,0,4,4) vs (2,0,4,4): continuous IoU 8/24 = 0.33; counting pixels inclusively
    # (5x5 boxes, 3x5 overlap) 15/35 = 0.43. At a 0.4 threshold only the latter matches.
    dets, gt = {1: [(0, 0, 4, 4, 1.0)]}, {1: [(2, 0, 4, 4)]}
    assert average_precision(dets, gt, 0.4)["tp"] == 0
    assert average_precision(dets, gt, 0.4, inclusive=True)["tp"] == 1


def test_perfect_detector() -> None:
    gt = {1: [(0, 0, 10, 10), (30, 0, 10, 10)], 2: [(5, 5, 20, 20)]}
    dets = {f: [(*b, 0.5 + 0.1 * i) for i, b in enumerate(boxes)] for f, boxes in gt.items()}
    result = average_precision(dets, gt)
    assert result["ap"] == pytest.approx(1.0)
    assert result["precision"] == result["recall"] == 1.0


def test_no_detections() -> None:
    result = average_precision({1: [], 2: np.zeros((0, 5))}, HAND_GT)
    assert result["ap"] == 0.0 and result["recall"] == 0.0
    assert (result["tp"], result["fp"], result["gt"]) == (0, 0, 3)
    assert math.isnan(result["precision"])  # 0 / 0
    assert len(result["precision_curve"]) == 0
    assert average_precision({}, HAND_GT)["ap"] == 0.0


def test_no_ground_truth() -> None:
    result = average_precision(HAND_DETS, {1: [], 2: np.zeros((0, 4))})
    assert math.isnan(result["ap"]) and math.isnan(result["recall"])
    assert (result["tp"], result["fp"], result["gt"]) == (0, 5, 0)
    assert result["precision"] == 0.0


def test_nothing_at_all() -> None:
    result = average_precision({}, {})
    assert math.isnan(result["ap"]) and math.isnan(result["precision"])
    assert (result["tp"], result["fp"], result["gt"]) == (0, 0, 0)


def test_bad_shapes() -> None:
    with pytest.raises(ValueError, match="5 values"):
        average_precision({1: [(0, 0, 1, 1)]}, {1: [(0, 0, 1, 1)]})
    with pytest.raises(ValueError, match="4 values"):
        average_precision({1: [(0, 0, 1, 1, 1)]}, {1: [(0, 0, 1, 1, 1)]})


def test_voc_ap_envelope() -> None:
    # precision rises after a dip: the envelope lifts the dip to 2/3.
    recall = np.array([0.25, 0.25, 0.5, 0.5])
    precision = np.array([1.0, 0.5, 2 / 3, 0.5])
    # widths 0.25 (env 1) + 0.25 (env 2/3) + 0.5 (env 0) = 0.25 + 1/6
    assert voc_ap(recall, precision) == pytest.approx(0.25 + 1 / 6)


def test_load_gt_frames(tmp_path) -> None:
    path = tmp_path / "gt.txt"
    path.write_text("1,1,10,20,30,40,1,-1,-1,-1\n1,2,0,0,5,5,1,-1,-1,-1\n3,1,1,2,3,4,1,-1,-1,-1\n")
    gt = load_gt(path)
    assert sorted(gt) == [1, 3] and gt[1].shape == (2, 4)
    assert np.allclose(gt[3], [[1, 2, 3, 4]])
    assert sorted(load_gt(path, frames=[2, 3])) == [2, 3]
    assert load_gt(path, frames=[2, 3])[2].shape == (0, 4)
    mot16 = tmp_path / "gt16.txt"  # frame,id,x,y,w,h,conf,class,visibility
    mot16.write_text("1,1,0,0,5,5,1,1,0.9\n1,2,0,0,5,5,0,1,1.0\n1,3,0,0,5,5,1,3,1.0\n"
                     "1,4,9,9,5,5,1,1,0.1\n")
    assert len(load_gt(mot16)[1]) == 2
    assert len(load_gt(mot16, min_visibility=0.5)[1]) == 1


# --------------------------------------------------------------------------- real detectors
TUD_FRAMES = 71
# architecture -> (model file, score threshold, reference person AP@0.5 from ../shared/README.md)
REFERENCE = {
    "yolox": ("yolox_nano.onnx", 0.3, 0.748),
    "nanodet": ("nanodet_m_320.onnx", 0.35, 0.785),
    "fastestdet": ("fastestdet_352.onnx", 0.5, 0.777),
}


def _tud_ap(architecture: str, **kwargs) -> dict:
    model, threshold, _ = REFERENCE[architecture]
    sequence = shared_path("data", "mot15", "TUD-Campus")
    detector = create_detector(architecture, shared_path("models", model),
                               confidence=threshold, nms=0.45, input_size=None,
                               classes=["person"], dataset="COCO")
    try:
        frames = list(iter_frames(sequence))
        assert [f for f, _ in frames] == list(range(1, TUD_FRAMES + 1))
        gt = load_gt(sequence / "gt" / "gt.txt", frames=range(1, TUD_FRAMES + 1))
        return detector_ap(detector, frames, gt, **kwargs)
    finally:
        detector.close()


def _require(architecture: str) -> None:
    """Skip unless ``network.<architecture>`` exists and registers ``architecture``."""
    module = f"network.{architecture}"
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name == module:
            pytest.skip(f"{module} not written yet")
        raise
    if architecture not in available():
        pytest.skip(f"architecture '{architecture}' is not registered")


@pytest.fixture(scope="module")
def yolox_tud() -> tuple[dict, dict]:
    return _tud_ap("yolox"), _tud_ap("yolox", inclusive=True)


def test_yolox_nano_person_ap_on_tud_campus(yolox_tud) -> None:
    result, _ = yolox_tud
    # Measured 0.743 (continuous IoU); reference 0.748.
    assert result["gt"] == 359
    assert abs(result["ap"] - REFERENCE["yolox"][2]) <= 0.02, result["ap"]


def test_yolox_nano_ap_with_voc_pixel_convention(yolox_tud) -> None:
    _, result = yolox_tud
    # Counting pixels inclusively, as the VOC devkit and Padilla's tool do, gives 0.747:
    # the reference was computed that way.
    assert abs(result["ap"] - REFERENCE["yolox"][2]) <= 0.01, result["ap"]


# Open in the detector-zoo issue: both models reproduce their reference boxes on
# bus.jpg/zidane.jpg to the pixel, but on TUD-Campus their final recall (0.752, 0.769)
# is already below the reference AP (0.785, 0.777), so the detections differ from the
# ones the reference was made with. strict: a fix shows up as XPASS.
_AP_GAP = "TUD-Campus AP below the shared reference (measured 0.731 / 0.754); see issue 4"


@pytest.mark.parametrize("architecture", [
    pytest.param("nanodet", marks=pytest.mark.xfail(strict=True, reason=_AP_GAP)),
    pytest.param("fastestdet", marks=pytest.mark.xfail(strict=True, reason=_AP_GAP)),
])
def test_other_detectors_person_ap_on_tud_campus(architecture: str) -> None:
    _require(architecture)
    result = _tud_ap(architecture)
    reference = REFERENCE[architecture][2]
    # AP <= final recall, so a recall below the reference AP means other detections.
    assert abs(result["ap"] - reference) <= 0.02, (
        f"{architecture}: AP {result['ap']:.3f}, reference {reference}; final recall "
        f"{result['recall']:.3f} ({result['tp']} TP, {result['fp']} FP of {result['gt']} GT)")


def test_public_detections_ap() -> None:
    """SORT's Faster R-CNN public detections scored the same way (a sanity anchor)."""
    import network.detections_file  # noqa: F401 - registers "detections-file"

    sequence = shared_path("data", "mot15", "TUD-Campus")
    detector = create_detector("detections-file", sequence / "det" / "det.txt",
                               confidence=0.0, nms=1.0, input_size=None, classes=[],
                               dataset="COCO")
    gt = load_gt(sequence / "gt" / "gt.txt")
    result = detector_ap(detector, ((f, None) for f in range(1, TUD_FRAMES + 1)), gt)
    assert result["tp"] + result["fp"] == 321
    assert 0.5 < result["ap"] <= 1.0
