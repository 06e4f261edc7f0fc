"""CLEAR and identity metrics through motmetrics, with IoU distances computed here.

motmetrics 1.4's ``distances.iou_matrix`` calls ``np.asfarray``, which numpy 2
removed, so the distance matrix comes from :func:`tracker.geometry.iou_matrix`
(distance = 1 - IoU, ``nan`` where IoU is below the threshold, as motmetrics expects).
"""

from __future__ import annotations

from pathlib import Path

import motmetrics as mm
import numpy as np

from tracker.geometry import iou_matrix

METRICS = ["mota", "motp", "idf1", "idp", "idr", "num_switches", "num_false_positives",
           "num_misses", "mostly_tracked", "partially_tracked", "mostly_lost",
           "num_fragmentations", "num_objects", "num_unique_objects"]


def load_mot(path: str | Path) -> dict[int, np.ndarray]:
    """MOT rows by frame: ``{frame: array of [id, x, y, w, h, score]}``."""
    data = np.loadtxt(path, delimiter=",", ndmin=2)
    if data.size == 0:
        return {}
    frames: dict[int, np.ndarray] = {}
    for frame in np.unique(data[:, 0]).astype(int):
        frames[int(frame)] = data[data[:, 0] == frame][:, 1:7]
    return frames


def accumulate(gt: dict[int, np.ndarray], hyp: dict[int, np.ndarray],
               iou_threshold: float = 0.5) -> mm.MOTAccumulator:
    """A motmetrics accumulator over every GT or hypothesis frame."""
    acc = mm.MOTAccumulator(auto_id=False)
    for frame in sorted(set(gt) | set(hyp)):
        g = gt.get(frame, np.empty((0, 6)))
        h = hyp.get(frame, np.empty((0, 6)))
        distances = 1.0 - iou_matrix(g[:, 1:5], h[:, 1:5])
        distances[distances > 1.0 - iou_threshold] = np.nan
        acc.update(g[:, 0].astype(int).tolist(), h[:, 0].astype(int).tolist(), distances,
                   frameid=frame)
    return acc


def clear_metrics(gt_path: str | Path, results_path: str | Path,
                  iou_threshold: float = 0.5) -> dict[str, float]:
    """MOTA, MOTP, IDF1, IDSW, FP, FN, MT/PT/ML… of one result file against its GT."""
    acc = accumulate(load_mot(gt_path), load_mot(results_path), iou_threshold)
    summary = mm.metrics.create().compute(acc, metrics=METRICS, name="seq")
    return {name: float(summary[name].iloc[0]) for name in METRICS}
