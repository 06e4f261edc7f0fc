"""Detection average precision: PASCAL VOC all-points AP at one IoU threshold, one class.

The thesis evaluated its detectors with Padilla's Object-Detection-Metrics (the VOC
precision/recall curve and AP); this is the same computation:

1. every detection of every frame, sorted by descending score (ties keep input order);
2. each is matched to the ground-truth box of its frame it overlaps most; it is a true
   positive when that IoU is at least ``iou`` and that box is not matched yet, else a
   false positive (a box is matched at most once, by the best-scoring detection);
3. precision and recall after each detection give the curve; AP is the area under its
   monotone envelope, interpolated at every recall point (VOC 2010+ "all points").

Boxes are ``x, y, w, h`` in pixels (IoU from :func:`objecttracker.tracker.geometry.iou_matrix`).
Frames are any hashable keys; a frame in only one of the two mappings is a frame with
no detections (its GT are misses) or no ground truth (its detections are false
positives).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from objecttracker.core.paths import native_path
from objecttracker.tracker.geometry import iou_matrix


def _detection_rows(detections: Any) -> np.ndarray:
    """One frame's detections as ``(N, 5)`` ``[x, y, w, h, score]``.

    Accepts an array of such rows, or an iterable of :class:`objecttracker.network.base.Detection`
    (anything with ``.box`` and ``.score``) or of ``(x, y, w, h, score)`` tuples.
    """
    if isinstance(detections, np.ndarray):
        rows = detections.astype(np.float64)
    else:
        rows = np.array([[*d.box, d.score] if hasattr(d, "box") else list(d)
                         for d in detections], dtype=np.float64)
    if rows.size == 0:
        return np.zeros((0, 5))
    rows = rows.reshape(-1, rows.shape[-1])
    if rows.shape[1] != 5:
        raise ValueError(f"detections need 5 values (x, y, w, h, score), got {rows.shape[1]}")
    return rows


def _gt_boxes(boxes: Any) -> np.ndarray:
    """One frame's ground truth as ``(M, 4)`` ``[x, y, w, h]``."""
    arr = np.asarray(boxes if isinstance(boxes, np.ndarray) else list(boxes), dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 4))
    arr = arr.reshape(-1, arr.shape[-1])
    if arr.shape[1] != 4:
        raise ValueError(f"ground-truth boxes need 4 values (x, y, w, h), got {arr.shape[1]}")
    return arr


def voc_ap(recall: np.ndarray, precision: np.ndarray) -> float:
    """Area under the precision envelope at every recall point (VOC all points)."""
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[0.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]  # precision = max precision to the right
    steps = np.flatnonzero(mrec[1:] != mrec[:-1])
    return float(np.sum((mrec[steps + 1] - mrec[steps]) * mpre[steps + 1]))


def _true_positives(per_frame: Mapping[Any, np.ndarray], gts: Mapping[Any, np.ndarray],
                    iou: float, inclusive: bool) -> np.ndarray:
    """Every detection, best score first (ties in frame order), and whether it is a true
    positive: the first detection to reach ``iou`` with a GT box not matched yet."""
    records: list[tuple[float, int, Any, int]] = []  # (score, order, frame, row)
    for frame, rows in per_frame.items():
        for i, score in enumerate(rows[:, 4]):
            records.append((float(score), len(records), frame, i))
    records.sort(key=lambda r: (-r[0], r[1]))
    # IoU of each detection with its frame's GT, computed once per frame.
    pad = np.array([0.0, 0.0, 1.0, 1.0]) if inclusive else np.zeros(4)
    overlaps = {f: iou_matrix(per_frame[f][:, :4] + pad, gts[f] + pad) for f in per_frame}
    matched = {f: np.zeros(len(gts[f]), dtype=bool) for f in per_frame}
    is_tp = np.zeros(len(records), dtype=bool)
    for k, (_, _, frame, i) in enumerate(records):
        if not len(gts[frame]):
            continue  # no GT in this frame: a false positive
        row = overlaps[frame][i]
        best = int(np.argmax(row))
        if row[best] >= iou and not matched[frame][best]:
            matched[frame][best] = True
            is_tp[k] = True
    return is_tp


def average_precision(detections_by_frame: Mapping[Any, Any],
                      gt_by_frame: Mapping[Any, Any], iou: float = 0.5, *,
                      inclusive: bool = False) -> dict[str, Any]:
    """VOC all-points AP of one class's detections against its ground truth.

    ``detections_by_frame`` maps a frame to its detections (see :func:`_detection_rows`:
    ``(N, 5)`` rows ``x, y, w, h, score``, or ``Detection`` objects); ``gt_by_frame``
    maps a frame to its ``(M, 4)`` GT boxes. ``inclusive`` counts pixels as the VOC
    devkit and Padilla's tool do (a box spans ``w + 1`` by ``h + 1`` pixels), which
    raises IoU slightly for small boxes; the default is the continuous IoU used
    everywhere else in objecttracker. Returns a dict with

    - ``ap``: the average precision (``nan`` when there is no GT at all);
    - ``precision``, ``recall``: at the end of the list, i.e. at the lowest score given
      (``nan`` where undefined: no detections, resp. no GT);
    - ``tp``, ``fp``: true and false positives; ``gt``: number of GT boxes;
    - ``recall_curve``, ``precision_curve``: the curve, one point per detection.
    """
    frames = list(dict.fromkeys([*gt_by_frame.keys(), *detections_by_frame.keys()]))
    gts = {f: _gt_boxes(gt_by_frame.get(f, ())) for f in frames}
    n_gt = int(sum(len(g) for g in gts.values()))
    per_frame = {f: _detection_rows(detections_by_frame.get(f, ())) for f in frames}
    is_tp = _true_positives(per_frame, gts, iou, inclusive)
    records = len(is_tp)
    tp_cum, fp_cum = np.cumsum(is_tp), np.cumsum(~is_tp)
    tp, fp = int(is_tp.sum()), int((~is_tp).sum())
    recall_curve = tp_cum / n_gt if n_gt else np.full(records, np.nan)
    precision_curve = tp_cum / (tp_cum + fp_cum)  # each point has >= 1 detection
    if n_gt == 0:
        ap = float("nan")
    elif not records:
        ap = 0.0
    else:
        ap = voc_ap(recall_curve, precision_curve)
    return {
        "ap": ap,
        "precision": tp / (tp + fp) if records else float("nan"),
        "recall": tp / n_gt if n_gt else float("nan"),
        "tp": tp,
        "fp": fp,
        "gt": n_gt,
        "recall_curve": recall_curve,
        "precision_curve": precision_curve,
    }


def person_boxes(path: str | Path, frames: Iterable[int] | None = None,
                 min_visibility: float | None = None) -> dict[int, np.ndarray]:
    """The scored pedestrian boxes of a MOTChallenge ``gt.txt`` by frame: ``{frame: (M, 4)}``.

    Read by :func:`objecttracker.evaluation.datasets.load_gt` and kept as tracking
    scores them (:func:`~objecttracker.evaluation.datasets.scored_rows`: a 9-column
    MOT16+ file keeps ``conf`` != 0 and class 1); ``min_visibility`` may also drop
    occluded ones. ``frames`` restricts the result to those frames (each present,
    possibly with no boxes), e.g. every 5th frame of a long sequence.
    """
    from objecttracker.evaluation.datasets import guess_benchmark, load_gt, scored_rows

    benchmark = guess_benchmark("", Path(path))
    gt = load_gt(path, benchmark)
    wanted = sorted(set(frames)) if frames is not None else sorted(gt)
    by_frame = {}
    for frame in wanted:
        rows = gt.get(frame, np.zeros((0, 8)))
        keep = scored_rows(rows, benchmark)
        if min_visibility is not None:
            keep &= rows[:, 7] >= min_visibility
        by_frame[int(frame)] = rows[keep][:, 1:5].astype(np.float64)
    return by_frame


def iter_frames(source: str | Path, step: int = 1,
                max_frames: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """``(frame_index, BGR image)`` of a MOT sequence folder (``img1/``) or a video file.

    Indices are 1-based as in MOTChallenge; ``step`` keeps frames 1, 1+step, 1+2*step…
    (``step=5``: every 5th frame). A video is decoded sequentially, so seeking never
    shifts the frame numbering.
    """
    import cv2

    source = Path(source)
    if source.is_dir():
        folder = source / "img1" if (source / "img1").is_dir() else source
        paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".jpg", ".png"))
        for index, path in enumerate(paths, start=1):
            if max_frames is not None and index > max_frames:
                return
            if (index - 1) % step == 0:
                with native_path(path) as readable:  # cv2 crashes on a non-UTF-8 str
                    image = cv2.imread(readable)
                if image is None:
                    raise ValueError(f"cannot read image {path}")
                yield index, image
        return
    with native_path(source) as readable:
        capture = cv2.VideoCapture(readable)  # opened while the descriptor is
    if not capture.isOpened():
        raise ValueError(f"cannot open video {source}")
    try:
        index = 0
        while max_frames is None or index < max_frames:
            ok, image = capture.read()
            if not ok:
                return
            index += 1
            if (index - 1) % step == 0:
                yield index, image
    finally:
        capture.release()


#: Lowest score kept when a detector is scored over its whole precision/recall curve:
#: the usual evaluation floor (Detectron's and torchvision's default). The shared
#: models' reference APs (../shared/README.md) are reproduced this way to 0.002;
#: scoring only above a deployment threshold ends the curve early and lowers AP.
WHOLE_CURVE_FLOOR = 0.05


def collect_detections(detector: Any, frames: Iterable[tuple[int, np.ndarray]],
                       label: str | None = "person") -> dict[int, np.ndarray]:
    """Run ``detector`` (a :class:`objecttracker.network.base.Detector`) over ``frames``.

    Returns ``{frame: (N, 5) [x, y, w, h, score]}`` of the detections labelled
    ``label`` (case-insensitive; ``None``: all), every given frame present.
    """
    wanted = None if label is None else label.lower()
    return {
        index: _detection_rows([d for d in detector.detect(image, index)
                                if wanted is None or d.label.lower() == wanted])
        for index, image in frames
    }


def above(detections: Mapping[Any, np.ndarray], threshold: float) -> dict[Any, np.ndarray]:
    """The rows scoring at least ``threshold``: what the detector returns at that
    threshold, since NMS never lets a lower score suppress a higher one."""
    return {f: rows[rows[:, 4] >= threshold] for f, rows in detections.items()}


def detector_ap(detector: Any, frames: Iterable[tuple[int, np.ndarray]],
                gt_by_frame: Mapping[int, Any], label: str | None = "person",
                iou: float = 0.5, inclusive: bool = False) -> dict[str, Any]:
    """Run ``detector`` over ``frames`` and score it (:func:`average_precision`'s dict).

    Only detections labelled ``label`` count (see :func:`collect_detections`); only
    the frames given are scored, so ``gt_by_frame`` may hold more.
    """
    detections = collect_detections(detector, frames, label)
    gt = {f: gt_by_frame.get(f, np.zeros((0, 4))) for f in detections}
    return average_precision(detections, gt, iou, inclusive=inclusive)
