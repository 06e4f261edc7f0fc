"""VOC all-points AP@0.5: hand-computed cases, edge cases, and the real detectors on TUD-Campus."""

from __future__ import annotations

import math

import numpy as np
import pytest

from objecttracker.evaluation.ap import (WHOLE_CURVE_FLOOR, above, average_precision, collect_detections,
                           detector_ap, iter_frames, person_boxes, voc_ap)
from objecttracker.evaluation.datasets import load_gt, prepare
from objecttracker.core.types import Detection
from objecttracker.network.registry import DetectorSettings, create_detector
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


def test_person_boxes_are_the_rows_tracking_scores(tmp_path) -> None:
    """AP and MOTA read one GT the same way: the boxes AP scores are ``prepare``'s."""
    path = tmp_path / "gt.txt"
    path.write_text("1,1,10,20,30,40,1,-1,-1,-1\n1,2,0,0,5,5,1,-1,-1,-1\n3,1,1,2,3,4,1,-1,-1,-1\n")
    gt = person_boxes(path)
    assert sorted(gt) == [1, 3] and gt[1].shape == (2, 4)
    assert np.allclose(gt[3], [[1, 2, 3, 4]])
    assert sorted(person_boxes(path, frames=[2, 3])) == [2, 3]
    assert person_boxes(path, frames=[2, 3])[2].shape == (0, 4)
    mot16 = tmp_path / "gt16.txt"  # frame,id,x,y,w,h,conf,class,visibility
    mot16.write_text("1,1,0,0,5,5,1,1,0.9\n1,2,0,0,5,5,0,1,1.0\n1,3,0,0,5,5,1,3,1.0\n"
                     "1,4,9,9,5,5,1,1,0.1\n")
    assert len(person_boxes(mot16)[1]) == 2
    assert len(person_boxes(mot16, min_visibility=0.5)[1]) == 1
    scored, _ = prepare(load_gt(mot16, "MOT17"), {}, "MOT17")
    assert np.array_equal(person_boxes(mot16)[1], scored[1][:, 1:5])


# --------------------------------------------------------------------------- real detectors
TUD_FRAMES = 71
# architecture -> (model file, stated score threshold, reference person AP@0.5), all
# from ../shared/README.md.
REFERENCE = {
    "yolox": ("yolox_nano.onnx", 0.3, 0.748),
    "nanodet": ("nanodet_m_320.onnx", 0.35, 0.785),
    "fastestdet": ("fastestdet_352.onnx", 0.5, 0.777),
}
# The reference APs are areas under the whole precision/recall curve (every detection
# scoring >= WHOLE_CURVE_FLOOR counts). Measured that way, with continuous IoU, all
# three models on both backends land within 0.002 of their reference (0.7476, 0.7833,
# 0.7770); at the thresholds the README states beside them (those of its reference
# *boxes*) the curve ends at a recall of 0.780 / 0.752 / 0.769, which caps NanoDet and
# FastestDet below their reference.
BACKENDS = ("onnxruntime", "opencv")


def _tud_detections(architecture: str, backend: str, confidence: float) -> dict[int, np.ndarray]:
    """Person detections ``{frame: (N, 5)}`` of a shared model over the 71 TUD-Campus frames."""
    model, _, _ = REFERENCE[architecture]
    detector = create_detector(DetectorSettings.of(shared_path("models", model), architecture,
                                                   confidence=confidence, nms=0.45,
                                                   input_size=None, classes=["person"],
                                                   dataset="COCO", backend=backend))
    try:
        frames = list(iter_frames(shared_path("data", "mot15", "TUD-Campus")))
        assert [f for f, _ in frames] == list(range(1, TUD_FRAMES + 1))
        return collect_detections(detector, frames)
    finally:
        detector.close()


@pytest.fixture(scope="module")
def tud_gt() -> dict[int, np.ndarray]:
    path = shared_path("data", "mot15", "TUD-Campus", "gt", "gt.txt")
    return person_boxes(path, frames=range(1, TUD_FRAMES + 1))


@pytest.fixture(scope="module", params=[(a, b) for a in REFERENCE for b in BACKENDS],
                ids=lambda p: f"{p[0]}-{p[1]}")
def whole_curve(request) -> tuple[str, str, dict[int, np.ndarray]]:
    architecture, backend = request.param
    return architecture, backend, _tud_detections(architecture, backend, WHOLE_CURVE_FLOOR)


def test_person_ap_reproduces_reference_over_the_whole_curve(whole_curve, tud_gt) -> None:
    architecture, backend, detections = whole_curve
    result = average_precision(detections, tud_gt)
    assert result["gt"] == 359
    reference = REFERENCE[architecture][2]
    assert abs(result["ap"] - reference) <= 0.005, (
        f"{architecture} on {backend}: AP {result['ap']:.4f}, reference {reference}")


def test_stated_threshold_only_cuts_the_curve(whole_curve, tud_gt) -> None:
    """At the README's stated threshold the detector returns exactly the whole-curve
    detections scoring at least that much (NMS never lets a lower score suppress a
    higher one), so its AP is the same curve ended earlier: never above the whole
    curve's, and at most its final recall."""
    architecture, backend, detections = whole_curve
    threshold = REFERENCE[architecture][1]
    stated = _tud_detections(architecture, backend, threshold)
    kept = above(detections, threshold)
    for frame, rows in stated.items():
        assert np.allclose(rows, kept[frame]), f"{architecture} frame {frame}"
    cut, whole = average_precision(stated, tud_gt), average_precision(detections, tud_gt)
    assert cut["ap"] <= whole["ap"] + 1e-12
    assert cut["ap"] <= cut["recall"] < whole["recall"]


def test_yolox_nano_meets_reference_at_its_stated_threshold(tud_gt) -> None:
    # YOLOX's curve is nearly flat past 0.3, so the stated threshold costs it little:
    # 0.743 against 0.748.
    result = average_precision(_tud_detections("yolox", "onnxruntime", 0.3), tud_gt)
    assert abs(result["ap"] - REFERENCE["yolox"][2]) <= 0.02, result["ap"]


def test_public_detections_ap() -> None:
    """SORT's Faster R-CNN public detections scored the same way (a sanity anchor)."""
    import objecttracker.network.detections_file  # noqa: F401 - registers "detections-file"

    sequence = shared_path("data", "mot15", "TUD-Campus")
    detector = create_detector(DetectorSettings.of(sequence / "det" / "det.txt", "detections-file",
                                                   confidence=0.0, nms=1.0, input_size=None,
                                                   classes=[], dataset="COCO"))
    gt = person_boxes(sequence / "gt" / "gt.txt")
    result = detector_ap(detector, ((f, None) for f in range(1, TUD_FRAMES + 1)), gt)
    assert result["tp"] + result["fp"] == 321
    assert 0.5 < result["ap"] <= 1.0
