"""Scores of tracker output: CLEAR and identity metrics through motmetrics, HOTA through
TrackEval, detection AP (VOC all points), and the run's speed.

motmetrics 1.4's ``distances.iou_matrix`` calls ``np.asfarray``, which numpy 2
removed, so the distance matrix comes from :func:`objecttracker.tracker.geometry.iou_matrix`
(distance = 1 - IoU, ``nan`` where IoU is below the threshold, as motmetrics expects).

Flat metric names (tables, CSV, JSON, ``evaluation.sweep --metric``):

* CLEAR/identity: ``mota``, ``motp`` (MOTChallenge convention: mean IoU of the matches,
  the devkit's MOTP / 100), ``motp_dist`` (py-motmetrics' ``motp``: mean 1 - IoU,
  ``motp = 1 - motp_dist``), ``idf1``, ``idp``, ``idr``, ``mt``, ``pt``, ``ml``, ``fp``,
  ``fn``, ``ids``, ``fm``, ``recall``, ``precision``, ``gt_ids`` (unique GT objects),
  ``gt_boxes``;
* HOTA: ``hota``, ``deta``, ``assa``, ``detre``, ``detpr``, ``assre``, ``asspr``, ``loca``;
* detection (thesis Table 2, over every output box with its score): ``ap``,
  ``det_precision``, ``det_recall``, ``det_tp``, ``det_fp``, ``det_gt``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping

if TYPE_CHECKING:
    import motmetrics as mm

import numpy as np

from objecttracker.core.extras import require
from objecttracker.core.types import RunSummary
from objecttracker.tracker.geometry import iou_matrix

METRICS = ["mota", "motp", "idf1", "idp", "idr", "num_switches", "num_false_positives",
           "num_misses", "mostly_tracked", "partially_tracked", "mostly_lost",
           "num_fragmentations", "num_objects", "num_unique_objects"]

#: flat name -> motmetrics name
CLEAR_NAMES = {
    "mota": "mota", "motp_dist": "motp", "idf1": "idf1", "idp": "idp", "idr": "idr",
    "mt": "mostly_tracked", "pt": "partially_tracked", "ml": "mostly_lost",
    "fp": "num_false_positives", "fn": "num_misses", "ids": "num_switches",
    "fm": "num_fragmentations", "recall": "recall", "precision": "precision",
    "gt_ids": "num_unique_objects", "gt_boxes": "num_objects",
}
#: every flat metric name a score or a run's speed has (for ``sweep --metric``)
METRIC_NAMES = (set(CLEAR_NAMES) | {"motp", "hota", "deta", "assa", "detre", "detpr", "assre",
                                    "asspr", "loca", "ap", "det_precision", "det_recall",
                                    "det_tp", "det_fp", "det_gt", "fps_network", "fps_tracker",
                                    "fps_pipeline", "frames_dropped", "latency_ms_mean",
                                    "latency_ms_p95"})
#: metrics where lower is better (for rankings)
LOWER_IS_BETTER = {"motp_dist", "ml", "fp", "fn", "ids", "fm", "det_fp",
                   "latency_ms_mean", "latency_ms_p95", "frames_dropped"}


def _motmetrics() -> Any:
    """motmetrics (the ``eval`` extra), imported when a metric is first computed."""
    return require("motmetrics", "CLEAR/ID metrics")


def accumulate(gt: dict[int, np.ndarray], hyp: dict[int, np.ndarray],
               iou_threshold: float = 0.5) -> mm.MOTAccumulator:
    """A motmetrics accumulator over every GT or hypothesis frame."""
    acc = _motmetrics().MOTAccumulator(auto_id=False)
    for frame in sorted(set(gt) | set(hyp)):
        g = gt.get(frame, np.empty((0, 6)))
        h = hyp.get(frame, np.empty((0, 6)))
        distances = 1.0 - iou_matrix(g[:, 1:5], h[:, 1:5])
        distances[distances > 1.0 - iou_threshold] = np.nan
        acc.update(g[:, 0].astype(int).tolist(), h[:, 0].astype(int).tolist(), distances,
                   frameid=frame)
    return acc


def clear_metrics(gt_path: str | Path, results_path: str | Path,
                  iou_threshold: float = 0.5, benchmark: str | None = None) -> dict[str, float]:
    """MOTA, MOTP, IDF1, IDSW, FP, FN, MT/PT/ML… of one result file against its GT.

    The GT is filtered as the MOTChallenge devkit does (:func:`objecttracker.evaluation.datasets.prepare`);
    ``benchmark`` (``MOT15``, ``MOT17``…) defaults to what the GT file looks like (9
    columns: MOT16+). Keys are motmetrics' names (``motp`` is its mean 1 - IoU).
    """
    from objecttracker.evaluation.datasets import guess_benchmark, load_gt, load_results, prepare

    bench = benchmark or guess_benchmark("", Path(gt_path))
    gt, hyp = prepare(load_gt(gt_path, bench), load_results(results_path), bench)
    acc = accumulate(gt, hyp, iou_threshold)
    summary = _motmetrics().metrics.create().compute(acc, metrics=METRICS, name="seq")
    return {name: float(summary[name].iloc[0]) for name in METRICS}


# --------------------------------------------------------------------------- full scores

def _clear_flat(row: Mapping[str, Any]) -> dict[str, float]:
    out = {flat: float(row[name]) for flat, name in CLEAR_NAMES.items()}
    out["motp"] = 1.0 - out["motp_dist"] if np.isfinite(out["motp_dist"]) else float("nan")
    return out


def _clear_many(accs: list[mm.MOTAccumulator], names: list[str]) -> dict[str, dict[str, float]]:
    frame = _motmetrics().metrics.create().compute_many(
        accs, names=names, metrics=list(dict.fromkeys(CLEAR_NAMES.values())),
        generate_overall=len(accs) > 1)
    rows = {str(index): _clear_flat(frame.loc[index]) for index in frame.index}
    if len(accs) == 1:
        rows["OVERALL"] = rows[names[0]]
    return rows


@dataclass
class SequenceScore:
    """Everything known about one sequence's output: its metrics, and what combining
    sequences needs (the motmetrics accumulator, TrackEval's raw HOTA, the AP inputs).
    Picklable, so pool and Ray workers can return it."""

    name: str
    metrics: dict[str, float]
    acc: mm.MOTAccumulator = field(repr=False)
    hota_raw: dict[str, Any] = field(repr=False)
    det_rows: dict[int, np.ndarray] = field(repr=False)
    gt_boxes: dict[int, np.ndarray] = field(repr=False)


def _detection(det_rows: Mapping[Any, np.ndarray],
               gt_boxes: Mapping[Any, np.ndarray]) -> dict[str, float]:
    from objecttracker.evaluation.ap import average_precision

    result = average_precision(det_rows, gt_boxes, iou=0.5)
    return {"ap": float(result["ap"]), "det_precision": float(result["precision"]),
            "det_recall": float(result["recall"]), "det_tp": float(result["tp"]),
            "det_fp": float(result["fp"]), "det_gt": float(result["gt"])}


def score_sequence(name: str, gt: dict[int, np.ndarray], hyp: dict[int, np.ndarray],
                   iou_threshold: float = 0.5) -> SequenceScore:
    """Score prepared frames (:func:`objecttracker.evaluation.datasets.prepare`) of one sequence."""
    from objecttracker.evaluation import hota

    acc = accumulate(gt, hyp, iou_threshold)
    metrics = _clear_many([acc], [name])[name]
    raw = hota.hota_sequence(gt, hyp)
    metrics.update({k.lower(): v for k, v in hota.summary(raw).items()})
    frames = sorted(set(gt) | set(hyp))
    det_rows = {f: hyp.get(f, np.zeros((0, 6)))[:, 1:6] for f in frames}
    gt_boxes = {f: gt.get(f, np.zeros((0, 6)))[:, 1:5] for f in frames}
    metrics.update(_detection(det_rows, gt_boxes))
    return SequenceScore(name, metrics, acc, raw, det_rows, gt_boxes)


def combine(scores: Iterable[SequenceScore]) -> dict[str, float]:
    """The metrics of several sequences together (motmetrics OVERALL, TrackEval
    COMBINED_SEQ, AP over the pooled boxes)."""
    from objecttracker.evaluation import hota

    scores = list(scores)
    if not scores:
        return {}
    if len(scores) == 1:
        return dict(scores[0].metrics)
    metrics = _clear_many([s.acc for s in scores], [f"{i}:{s.name}" for i, s in
                                                    enumerate(scores)])["OVERALL"]
    metrics.update({k.lower(): v for k, v in
                    hota.summary(hota.combine([s.hota_raw for s in scores])).items()})
    det = {(i, f): rows for i, s in enumerate(scores) for f, rows in s.det_rows.items()}
    gtb = {(i, f): rows for i, s in enumerate(scores) for f, rows in s.gt_boxes.items()}
    metrics.update(_detection(det, gtb))
    return metrics


# --------------------------------------------------------------------------- speed

def speed(summary: RunSummary, latencies_ms: list[float] | None = None) -> dict[str, float]:
    """The speed columns of one run from its pipeline summary (and frame latencies)."""
    out = {key: float(summary.get(key, float("nan")) or 0.0)
           for key in ("fps_network", "fps_tracker", "fps_pipeline")}
    out["frames_out"] = float(summary.get("frames_out", 0))
    out["frames_dropped"] = float(summary.get("frames_dropped", 0))
    out["detections_run"] = float(summary.get("detections_run", 0))
    out["wall_seconds"] = float(summary.get("wall_seconds", 0.0))
    if latencies_ms:
        out["latency_ms_mean"] = float(np.mean(latencies_ms))
        out["latency_ms_p95"] = float(np.percentile(latencies_ms, 95))
    return out


def combine_speed(speeds: list[Mapping[str, float]],
                  latencies_ms: list[float] | None = None) -> dict[str, float]:
    """Rates of several runs together: total frames over total busy seconds (the
    latencies, when given, are every frame's of every run)."""
    speeds = [s for s in speeds if s]
    if not speeds:
        return {}

    def pooled(rate: str, count: Any) -> float:
        busy = frames = 0.0
        for s in speeds:
            n = count(s)
            if s.get(rate) and n:
                busy += n / s[rate]
                frames += n
        return frames / busy if busy else float("nan")

    out = {key: float(sum(s.get(key, 0.0) for s in speeds))
           for key in ("frames_out", "frames_dropped", "detections_run", "wall_seconds")}
    out["fps_network"] = pooled("fps_network", lambda s: s["detections_run"])
    out["fps_tracker"] = pooled("fps_tracker", lambda s: s["frames_out"] - s["frames_dropped"])
    out["fps_pipeline"] = out["frames_out"] / out["wall_seconds"] if out["wall_seconds"] \
        else float("nan")
    if latencies_ms:
        out["latency_ms_mean"] = float(np.mean(latencies_ms))
        out["latency_ms_p95"] = float(np.percentile(latencies_ms, 95))
    return out
