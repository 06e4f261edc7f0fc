"""The peer pipelines: what a user would assemble from today's libraries, measured here.

    python -m bench.peer [--peer ByteTrack] [--source PATH] [--gt GT.txt]
                         [--score 0.6 | --best] [--max-frames N] [--output RESULTS.txt]

OpenCV decode (:func:`objecttracker.camera.sources.open_source`, the same reader the pipeline uses)
→ YOLOX-nano on onnxruntime (the detector :func:`objecttracker.network.registry.create_detector`
builds for ``objecttracker.yml``, so both pipelines see the same detections) → one of
roboflow ``trackers``' SORT, OC-SORT or ByteTrack (:data:`PEERS`, on
``supervision.Detections``), every frame, in one loop, no threads.

``score`` is the peer's score threshold: the detector keeps detections scoring at
least ``score`` and the peer uses it as its track-activation and, where it has one,
high-confidence threshold.  ``--best`` (with ``--gt``) first picks it as the benchmarks
do: the best of :data:`PEER_SCORES` on this sequence (:func:`best_score`, an upper bound
for the peer), then times the run at that score.

Prints one JSON object: per-stage mean times (decode, detect, track, in ms), FPS,
per-frame latency (frame decoded → its tracks ready) p50/p95, peak RSS of this process,
and, with ``--gt``, MOTA and IDF1 (:func:`objecttracker.evaluation.metrics.clear_metrics`);
``--output`` also writes its tracks as a MOTChallenge result file (the peer's output).
``roboflow trackers`` is a benchmark-only dependency (``requirements-bench.txt``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from bench.common import DEFAULT_MODEL, DEFAULT_SOURCE

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

PEER_SCORE = 0.6
#: The peers a benchmark compares against, by name: roboflow ``trackers`` classes.
PEERS = ("SORT", "OC-SORT", "ByteTrack")
#: The score thresholds a peer is tried at; a benchmark gives it the best on each sequence.
PEER_SCORES = (0.3, 0.4, 0.5, 0.6, 0.7)


def make_peer(name: str, frame_rate: float, score: float) -> Any:
    """A fresh peer tracker at score threshold ``score`` (its activation and, where it
    has one, high-confidence threshold; the library's defaults otherwise)."""
    from trackers import ByteTrackTracker, OCSORTTracker, SORTTracker

    if name == "SORT":
        return SORTTracker(frame_rate=frame_rate, track_activation_threshold=score)
    if name == "OC-SORT":
        return OCSORTTracker(frame_rate=frame_rate, high_conf_det_threshold=score)
    if name == "ByteTrack":
        return ByteTrackTracker(frame_rate=frame_rate, track_activation_threshold=score,
                                high_conf_det_threshold=score)
    raise ValueError(f"unknown peer {name!r}: one of {', '.join(PEERS)}")


def peer_rows(tracker: Any, frame: int, boxes: Any, scores: Any) -> list[str]:
    """One frame's detections (``x, y, w, h`` boxes and scores) through a peer tracker;
    its confirmed tracks as MOTChallenge result rows."""
    import numpy as np
    import supervision as sv

    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    if len(boxes):
        xyxy = np.concatenate([boxes[:, :2], boxes[:, :2] + boxes[:, 2:]], axis=1)
        dets = sv.Detections(xyxy=xyxy, confidence=np.asarray(scores, np.float32),
                             class_id=np.zeros(len(boxes), int))
    else:
        dets = sv.Detections.empty()
    tracked = tracker.update(dets)
    rows = []
    confidences = tracked.confidence if tracked.confidence is not None else [1.0] * len(tracked)
    for box, tid, conf in zip(tracked.xyxy, tracked.tracker_id, confidences):
        if tid is None or int(tid) < 0:
            continue
        x0, y0, x1, y1 = (float(v) for v in box)
        rows.append(f"{frame},{int(tid)},{x0:.2f},{y0:.2f},{x1 - x0:.2f},"
                    f"{y1 - y0:.2f},{float(conf):.4f},-1,-1,-1\n")
    return rows


def best_score(name: str, frame_rate: float, frames: Mapping[int, Any], gt: str | Path,
               scores: Sequence[float] = PEER_SCORES) -> dict[str, float]:
    """Peer ``name`` over ``frames`` (frame number -> rows ``x, y, w, h, score``, every
    frame of the sequence, detected below every threshold of ``scores``) at each of
    ``scores``; the best by IDF1, then MOTA: ``{"score", "mota", "idf1", "idsw"}``
    (fractions, as :func:`objecttracker.evaluation.metrics.clear_metrics` gives them)."""
    import numpy as np

    from objecttracker.evaluation.metrics import clear_metrics

    best: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="objecttracker-peer-") as scratch:
        for threshold in scores:
            tracker = make_peer(name, frame_rate, threshold)
            rows: list[str] = []
            for number in sorted(frames):
                found = np.asarray(frames[number], np.float64).reshape(-1, 5)
                found = found[found[:, 4] >= threshold]
                rows += peer_rows(tracker, number, found[:, :4], found[:, 4])
            results = Path(scratch) / f"{threshold}.txt"
            results.write_text("".join(rows), encoding="utf-8")
            metrics = clear_metrics(gt, results)
            scored = {"score": threshold, "mota": metrics["mota"], "idf1": metrics["idf1"],
                      "idsw": metrics["num_switches"]}
            if not best or (scored["idf1"], scored["mota"]) > (best["idf1"], best["mota"]):
                best = scored
    return best


def peer_detector(model: str, confidence: float, threads: int = 0) -> Any:
    """The detector every peer run uses: ``model`` as ``objecttracker.yml`` builds it,
    people only, keeping detections scoring at least ``confidence``."""
    from objecttracker.network.registry import DetectorSettings, create_detector

    return create_detector(DetectorSettings.of(model, "auto", confidence=confidence, nms=0.45,
                                               input_size=None, classes=["person"], dataset="COCO",
                                               threads=threads))


def detect_every_frame(source: str, model: str, confidence: float,
                       max_frames: int | None = None) -> tuple[float, dict[int, Any]]:
    """The peer detector over ``source``: its frame rate and, per frame number, the
    detections as rows ``x, y, w, h, score`` (the input of :func:`best_score`)."""
    import numpy as np

    from objecttracker.camera.sources import open_source

    detector = peer_detector(model, confidence)
    frames = open_source(source)
    found: dict[int, Any] = {}
    try:
        while max_frames is None or len(found) < max_frames:
            frame = frames.read()
            if frame is None:
                break
            number = len(found) + 1
            found[number] = np.array([[*d.box, d.score] for d in detector.detect(frame, number)],
                                     np.float64).reshape(-1, 5)
    finally:
        frames.close()
        detector.close()
    return frames.info.fps or 30.0, found


def best_scores(names: Sequence[str], source: str, model: str, gt: str | Path,
                max_frames: int | None = None) -> dict[str, dict[str, float]]:
    """:func:`best_score` of each peer of ``names`` on ``source`` (its first
    ``max_frames``), over one detection pass."""
    fps, found = detect_every_frame(source, model, min(PEER_SCORES), max_frames)
    with tempfile.TemporaryDirectory(prefix="objecttracker-peer-") as folder:
        gt_path = truncated_gt(gt, max_frames, folder)
        return {name: best_score(name, fps, found, gt_path) for name in names}


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def percentile(values: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(values, q)) if values else float("nan")


def truncated_gt(gt_path: str | Path, max_frames: int | None, folder: str) -> Path:
    """``gt_path``, or a copy holding only frames 1..max_frames (scoring a partial run)."""
    if max_frames is None:
        return Path(gt_path)
    out = Path(folder) / "gt.txt"
    with open(gt_path, encoding="utf-8") as src, open(out, "w", encoding="utf-8") as dst:
        for line in src:
            if line.strip() and int(float(line.split(",", 1)[0])) <= max_frames:
                dst.write(line)
    return out


def run_peer(source: str, model: str = str(DEFAULT_MODEL), *, peer: str = "ByteTrack",
             gt: str | None = None, score: float = PEER_SCORE, max_frames: int | None = None,
             threads: int = 0, output: str | Path | None = None) -> dict[str, Any]:
    """One timed run of the peer pipeline ``peer`` over ``source``; see the module
    docstring."""
    from objecttracker.camera.sources import open_source

    detector = peer_detector(model, score, threads)
    frames = open_source(source)
    fps_in = frames.info.fps or 30.0
    tracker = make_peer(peer, fps_in, score)
    decode = detect = track = 0.0
    latencies: list[float] = []
    rows: list[str] = []
    count = 0
    started = time.perf_counter()
    try:
        while max_frames is None or count < max_frames:
            t0 = time.perf_counter()
            frame = frames.read()
            t1 = time.perf_counter()
            if frame is None:
                break
            count += 1
            found = detector.detect(frame, count)
            t2 = time.perf_counter()
            rows += peer_rows(tracker, count, [d.box for d in found],
                              [d.score for d in found])
            t3 = time.perf_counter()
            decode += t1 - t0
            detect += t2 - t1
            track += t3 - t2
            latencies.append((t3 - t1) * 1000.0)
    finally:
        wall = time.perf_counter() - started
        frames.close()
        detector.close()
    out: dict[str, Any] = {
        "frames": count, "wall_s": round(wall, 3),
        "fps": round(count / wall, 2) if wall else 0.0,
        "decode_ms": 1000 * decode / max(count, 1), "detect_ms": 1000 * detect / max(count, 1),
        "track_ms": 1000 * track / max(count, 1), "detections_run": count,
        "latency_p50_ms": percentile(latencies, 50), "latency_p95_ms": percentile(latencies, 95),
        "delay_max_frames": 0, "delay_p95_frames": 0, "dropped": 0,
        "peer": peer, "score": score,
    }
    if output is not None:
        Path(output).write_text("".join(rows), encoding="utf-8")
    if gt:
        from objecttracker.evaluation.metrics import clear_metrics

        with tempfile.TemporaryDirectory(prefix="objecttracker-peer-") as folder:
            results = Path(folder) / "results.txt"
            results.write_text("".join(rows), encoding="utf-8")
            metrics = clear_metrics(truncated_gt(gt, max_frames, folder), results)
        out["mota"], out["idf1"] = metrics["mota"], metrics["idf1"]
    out["peak_rss_mb"] = round(peak_rss_mib(), 1)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.peer",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--peer", choices=PEERS, default="ByteTrack")
    parser.add_argument("--source", default=str(DEFAULT_SOURCE))
    parser.add_argument("--model", default=str(DEFAULT_MODEL))
    parser.add_argument("--gt", default=None, help="MOTChallenge gt.txt to score against")
    parser.add_argument("--score", type=float, default=PEER_SCORE)
    parser.add_argument("--best", action="store_true",
                        help="with --gt: the best score of " + ", ".join(map(str, PEER_SCORES))
                        + " on this sequence instead of --score")
    parser.add_argument("--max-frames", type=int, default=None)
    parser.add_argument("--threads", type=int, default=0,
                        help="onnxruntime intra-op threads (0: its default)")
    parser.add_argument("--output", default=None, metavar="RESULTS.txt",
                        help="write the tracks as a MOTChallenge result file")
    args = parser.parse_args(argv)
    if args.best and not args.gt:
        parser.error("--best needs --gt (the score is picked by its IDF1 on this sequence)")
    try:
        score = args.score
        if args.best:
            best = best_scores([args.peer], args.source, args.model, args.gt, args.max_frames)
            score = best[args.peer]["score"]
        result = run_peer(args.source, args.model, peer=args.peer, gt=args.gt, score=score,
                          max_frames=args.max_frames, threads=args.threads,
                          output=args.output)
    except ImportError as exc:
        print(f"bench.peer: error: {exc} (pip install --no-deps -r requirements-bench.txt)",
              file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
