"""HOTA, DetA, AssA (Luiten et al., IJCV 2021) through TrackEval, from data in memory.

TrackEval's own entry point reads a fixed folder layout (``gt/mot_challenge/...``,
``trackers/mot_challenge/...``, seqmaps) and prints as it goes; here only its metric
class is used: :func:`sequence_data` builds the per-frame input that
``trackeval.metrics.HOTA.eval_sequence`` expects (contiguous 0-based IDs, an IoU
similarity matrix per frame from :func:`objecttracker.tracker.geometry.iou_matrix`) from frames that
:func:`objecttracker.evaluation.datasets.prepare` has already filtered as the devkit does. TrackEval
1.3.0 runs on numpy 2 this way (nothing of its file readers or plotting is touched).

Reported values are TrackEval's: each metric averaged over the 19 localisation
thresholds alpha = 0.05 … 0.95; sequences combine with ``combine_sequences`` (HOTA_TP
weighted association, summed counts), as TrackEval's "COMBINED_SEQ" row.

``trackeval`` from PyPI declares ``opencv-python`` as a dependency, which would replace
the ``cv2`` of ``opencv-contrib-python-headless`` (and lose the contrib trackers): it
is installed with ``pip install --no-deps trackeval`` (it needs only numpy and scipy
for this; see docs/evaluation.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from objecttracker.core.errors import UserError
from objecttracker.core.extras import require
from objecttracker.tracker.geometry import iou_matrix

#: The summary fields reported (means over the alpha thresholds).
FIELDS = ("HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA")


def _metric() -> Any:
    return require("trackeval.metrics", "HOTA").HOTA()


def sequence_data(gt: dict[int, np.ndarray], hyp: dict[int, np.ndarray]) -> dict[str, Any]:
    """TrackEval's per-sequence input from frames of ``[id, x, y, w, h, ...]`` rows."""
    frames = sorted(set(gt) | set(hyp))
    empty = np.zeros((0, 6))
    gt_ids = sorted({int(i) for f in frames for i in gt.get(f, empty)[:, 0]})
    hyp_ids = sorted({int(i) for f in frames for i in hyp.get(f, empty)[:, 0]})
    gt_map = {v: k for k, v in enumerate(gt_ids)}
    hyp_map = {v: k for k, v in enumerate(hyp_ids)}
    data: dict[str, Any] = {"gt_ids": [], "tracker_ids": [], "similarity_scores": []}
    for frame in frames:
        g, h = gt.get(frame, empty), hyp.get(frame, empty)
        data["gt_ids"].append(np.array([gt_map[int(i)] for i in g[:, 0]], dtype=int))
        data["tracker_ids"].append(np.array([hyp_map[int(i)] for i in h[:, 0]], dtype=int))
        data["similarity_scores"].append(iou_matrix(g[:, 1:5], h[:, 1:5]))
    for key in ("gt_ids", "tracker_ids"):
        for ids in data[key]:
            if len(ids) != len(set(ids.tolist())):
                raise UserError(f"HOTA: an ID occurs twice in one frame ({key})")
    data.update(
        num_timesteps=len(frames), num_gt_ids=len(gt_ids), num_tracker_ids=len(hyp_ids),
        num_gt_dets=int(sum(len(x) for x in data["gt_ids"])),
        num_tracker_dets=int(sum(len(x) for x in data["tracker_ids"])), seq="seq")
    return data


def hota_sequence(gt: dict[int, np.ndarray], hyp: dict[int, np.ndarray]) -> dict[str, Any]:
    """TrackEval's raw HOTA result of one sequence (arrays over alpha; for combining)."""
    return _metric().eval_sequence(sequence_data(gt, hyp))


def combine(results: list[dict[str, Any]]) -> dict[str, Any]:
    """TrackEval's combination of several sequences' raw results (its COMBINED_SEQ)."""
    if len(results) == 1:
        return results[0]
    return _metric().combine_sequences({str(i): r for i, r in enumerate(results)})


def summary(result: dict[str, Any]) -> dict[str, float]:
    """The reported numbers: each field's mean over the alpha thresholds."""
    return {name: float(np.mean(result[name])) for name in FIELDS}
