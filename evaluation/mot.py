"""Evaluate objecttracker on a MOTChallenge dataset: the thesis' detection table and the
CLEAR / identity / HOTA tracking table, offline and as a live camera would see it.

    python -m objecttracker.evaluation.mot --data DATASET_DIR [--seqs A B ...] [CONFIG]
        [--set K=V ...] [--output DIR] [--results DIR] [--realtime [--realtime-fps X]]
        [--video-dir DIR] [--source SEQ=PATH ...] [--benchmark MOT17] [--plots]

For each sequence (``seqinfo.ini`` + ``img1/``, or a video: see
:mod:`objecttracker.evaluation.datasets`) the real pipeline runs headless over it (``CONFIG``,
default ``objecttracker.yml``, plus ``--set``), its MOTChallenge output goes to
``OUTPUT/results/SEQ.txt`` (with ``SEQ.summary.yml``) and is scored against
``gt/gt.txt``, filtered as the devkit does. ``--results DIR`` scores existing result
files ``DIR/SEQ.txt`` (or ``DIR/data/SEQ.txt``) instead of running anything.

``--realtime`` also replays each sequence at its ``seqinfo.ini`` frame rate (or
``--realtime-fps``) as a live camera with the ``buffer`` scheduler — what a live run on
this machine really outputs, dropped frames counting as misses — into
``OUTPUT/results-realtime/``, and prints offline and real-time scores side by side with
the drops and the latency.

Prints Markdown tables; writes ``detection.csv``, ``tracking.csv`` (and
``realtime.csv``) and ``metrics.json`` into ``OUTPUT``; ``--plots`` adds
``OUTPUT/plots/sequences.png`` (per-sequence MOTA / IDF1 / HOTA bars).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from objecttracker.core.errors import UserError
from objecttracker.core.types import FrameResult, RunSummary
from objecttracker.core.yamlcheck import read_own_yaml
from objecttracker.evaluation.datasets import (Frames, Sequence, find_sequences, load_gt,
                                               load_results, prepare, sequence_frames)
from objecttracker.evaluation.metrics import (SequenceScore, combine, combine_speed, score_sequence,
                                              speed)
from objecttracker.logger.folder import write_yaml
from objecttracker.logger.writers import mot_rows, write_atomic
from objecttracker.pipeline.config import DEFAULT_CONFIG, Config, load_config, parse_override

REPO = Path(__file__).resolve().parents[1]
TOTAL = "COMBINED"


# --------------------------------------------------------------------------- running

@dataclass
class RunOutput:
    """One pipeline run over one sequence: its output frames, summary and speed."""

    results: Frames
    summary: RunSummary
    frames: int  # frames read from the source (the ones to score)
    speed: dict[str, float]
    latencies_ms: list[float] = field(default_factory=list, repr=False)


def sequence_config(seq: Sequence, config: Config, *, realtime: bool = False,
                    realtime_fps: float | None = None) -> Config:
    """``config`` set up to run over ``seq`` headless (its frames, rate and length)."""
    values: dict[str, Any] = {
        "Source.Path": str(seq.require_source()),
        "Source.Fps": float(realtime_fps) if realtime_fps else float(seq.fps),
        "Logger.FrameFiles": False, "GUI.Enabled": False,
    }
    if seq.length:
        limit = config.settings.source.max_frames
        values["Source.MaxFrames"] = min(seq.length, limit) if limit else seq.length
    if realtime:
        values["Tracker.Scheduler"] = "buffer"
    return config.with_overrides(values, origin=f"sequence {seq.name}")


def run_sequence(seq: Sequence, config: Config, *, realtime: bool = False,
                 realtime_fps: float | None = None, results_path: Path | None = None,
                 progress: bool = True, label: str = "") -> RunOutput:
    """Run the pipeline over ``seq``; write ``results_path`` (+ ``.summary.yml``) if given."""
    from objecttracker.logger.progress import ProgressBar
    from objecttracker.pipeline.runner import Pipeline

    cfg = sequence_config(seq, config, realtime=realtime, realtime_fps=realtime_fps)
    pipeline = Pipeline(cfg, realtime=realtime)
    results: Frames = {}
    latencies: list[float] = []
    rows: list[str] = []

    def collect(result: FrameResult) -> None:
        results[result.index] = np.array(
            [[o.id, *o.box, o.score] for o in result.objects], dtype=float).reshape(-1, 6)
        if result.source != "dropped":
            latencies.append(float(result.latency_ms))
        if results_path is not None:
            rows.append(mot_rows(result))

    bar = ProgressBar(pipeline.total_frames, enabled=progress,
                      desc=f"{seq.name}{label}")
    try:
        summary = pipeline.run([collect, bar.update])
    finally:
        bar.close()
    summary = {k: v for k, v in summary.items() if k != "config"} | {
        "sequence": seq.name, "realtime": realtime, "config": cfg.as_dict()}
    if results_path is not None:
        results_path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(results_path, "".join(rows))
        write_yaml(results_path.with_suffix(".summary.yml"), summary)
    return RunOutput(results, summary, int(summary["frames_in"]), speed(summary, latencies),
                     latencies)


def evaluate_sequence(seq: Sequence, hyp: Frames, last_frame: int | None = None, *,
                      gt: Frames | None = None) -> SequenceScore:
    """Score one sequence's output against its GT (devkit filtering), on frames
    1..seqLength, or 1..``last_frame`` (a run limited by ``Source.MaxFrames``).
    ``gt``: the sequence's :func:`load_gt` frames when already read (else read here)."""
    if gt is None:
        gt = load_gt(seq.require_gt(), seq.benchmark)
    frames = sequence_frames(seq, gt, hyp)
    if last_frame is not None:
        frames = [f for f in frames if f <= last_frame]
    gt_frames, hyp_frames = prepare(gt, hyp, seq.benchmark, frames)
    return score_sequence(seq.name, gt_frames, hyp_frames)


def find_results(results_dir: Path, seq: Sequence) -> Path:
    for candidate in (results_dir / f"{seq.name}.txt", results_dir / "data" / f"{seq.name}.txt",
                      results_dir / seq.name / "results.txt"):
        if candidate.is_file():
            return candidate
    raise UserError(f"--results {results_dir}: no {seq.name}.txt (nor data/{seq.name}.txt)")


def _read_summary(results_file: Path) -> dict[str, Any]:
    for candidate in (results_file.with_suffix(".summary.yml"),
                      results_file.parent / "summary.yml"):
        if candidate.is_file():
            try:  # optional metadata (speed, MaxFrames): an unusable summary is none
                summary = read_own_yaml(candidate)
            except UserError:
                return {}
            return summary if isinstance(summary, dict) else {}
    return {}


# --------------------------------------------------------------------------- tables

def _pct(value: Any) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{100 * value:.1f}"


def _num(value: Any, digits: int = 0) -> str:
    if value is None or not math.isfinite(value):
        return "—"
    return f"{value:.{digits}f}"


def _frac(value: Any) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.3f}"


def markdown(header: list[str], rows: list[list[str]], align: str | None = None) -> str:
    align = align or "l" + "r" * (len(header) - 1)
    rule = ["---" if a == "l" else "---:" for a in align]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(rule) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


DETECTION_COLUMNS = [  # (header, key, formatter)
    ("AP@0.5 (%)", "ap", _pct), ("Precision", "det_precision", _frac),
    ("Recall", "det_recall", _frac), ("TP", "det_tp", _num), ("FP", "det_fp", _num),
    ("GT", "det_gt", _num), ("FPS net", "fps_network", lambda v: _num(v, 2)),
    ("FPS tracker", "fps_tracker", lambda v: _num(v, 2)),
]
TRACKING_COLUMNS = [
    ("MOTA", "mota", _pct), ("MOTP", "motp", _pct), ("IDF1", "idf1", _pct),
    ("IDP", "idp", _pct), ("IDR", "idr", _pct), ("HOTA", "hota", _pct),
    ("DetA", "deta", _pct), ("AssA", "assa", _pct), ("MT", "mt", _num), ("PT", "pt", _num),
    ("ML", "ml", _num), ("FP", "fp", _num), ("FN", "fn", _num), ("IDs", "ids", _num),
    ("FM", "fm", _num),
]
REALTIME_PAIRS = [("AP", "ap"), ("MOTA", "mota"), ("IDF1", "idf1"), ("HOTA", "hota")]


def table_rows(rows: Mapping[str, Mapping[str, float]],
               columns: list[tuple[str, str, Any]]) -> tuple[list[str], list[list[str]]]:
    header = ["Sequence"] + [c[0] for c in columns]
    body = [[name] + [fmt(row.get(key, float("nan"))) for _, key, fmt in columns]
            for name, row in rows.items()]
    return header, body


def realtime_rows(offline: Mapping[str, Mapping[str, float]],
                  live: Mapping[str, Mapping[str, float]],
                  fps: Mapping[str, float]) -> tuple[list[str], list[list[str]]]:
    header = ["Sequence", "input FPS"]
    for title, _ in REALTIME_PAIRS:
        header += [f"{title} offline", f"{title} real-time"]
    header += ["dropped", "of frames", "latency ms (mean)", "latency ms (p95)",
               "FPS net (rt)", "FPS tracker (rt)"]
    body = []
    for name, row in live.items():
        line = [name, _num(fps.get(name, float("nan")), 1)]
        for _, key in REALTIME_PAIRS:
            line += [_pct(offline.get(name, {}).get(key, float("nan"))), _pct(row.get(key))]
        line += [_num(row.get("frames_dropped")), _num(row.get("frames_out")),
                 _num(row.get("latency_ms_mean", float("nan")), 1),
                 _num(row.get("latency_ms_p95", float("nan")), 1),
                 _num(row.get("fps_network"), 2), _num(row.get("fps_tracker"), 2)]
        body.append(line)
    return header, body


def write_csv(path: Path, header: list[str], body: list[list[str]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(body)


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars, paths and non-finite floats made plain JSON."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, Path):
        return str(value)
    return value


# --------------------------------------------------------------------------- the whole run

@dataclass
class Evaluation:
    """Per-sequence and combined rows of one evaluation (offline, and real-time)."""

    offline: dict[str, dict[str, float]]
    realtime: dict[str, dict[str, float]]
    input_fps: dict[str, float]


def evaluate(sequences: list[Sequence], config: Config, output: Path, *,
             results_dir: Path | None = None, realtime: bool = False,
             realtime_fps: float | None = None, progress: bool = True) -> Evaluation:
    """Run (or read) and score every sequence; the rows include ``COMBINED``."""
    scores: dict[str, list[SequenceScore]] = {"offline": [], "realtime": []}
    speeds: dict[str, list[dict[str, float]]] = {"offline": [], "realtime": []}
    latencies: dict[str, list[float]] = {"offline": [], "realtime": []}
    rows: dict[str, dict[str, dict[str, float]]] = {"offline": {}, "realtime": {}}
    # every input file is read (and so checked) before anything runs or is written
    gts = [load_gt(seq.gt_path, seq.benchmark) if seq.gt_path is not None else None
           for seq in sequences]
    given = [find_results(results_dir, seq) for seq in sequences] if results_dir else []
    given_hyps = [load_results(path) for path in given]
    for index, (seq, gt) in enumerate(zip(sequences, gts)):
        modes = [("offline", False)] + ([("realtime", True)] if realtime else [])
        for mode, live in modes:
            if results_dir is not None:
                path = given[index]
                hyp, summary = given_hyps[index], _read_summary(path)
                run_speed = speed(summary) if summary else {}
                run_lat: list[float] = []
                # a run of ours limited by Source.MaxFrames is scored on its frames only
                limited = (summary.get("config") or {}).get("Source", {}).get("MaxFrames")
                last = int(summary["frames_in"]) if limited and "frames_in" in summary \
                    else None
            else:
                folder = output / ("results" if mode == "offline" else "results-realtime")
                run = run_sequence(seq, config, realtime=live, realtime_fps=realtime_fps,
                                   results_path=folder / f"{seq.name}.txt", progress=progress,
                                   label=" (real-time)" if live else "")
                hyp, run_speed, run_lat = run.results, run.speed, run.latencies_ms
                last = run.frames if config.settings.source.max_frames else None
            if gt is None:
                print(f"mot: {seq.name}: no gt/gt.txt, results written but not scored",
                      file=sys.stderr)
                continue
            score = evaluate_sequence(seq, hyp, last, gt=gt)
            scores[mode].append(score)
            speeds[mode].append(run_speed)
            latencies[mode].extend(run_lat)
            rows[mode][seq.name] = {**score.metrics, **run_speed}
    for mode in rows:
        if len(rows[mode]) > 1:
            rows[mode][TOTAL] = {**combine(scores[mode]),
                                 **combine_speed(speeds[mode], latencies[mode])}
    fps = {s.name: float(realtime_fps or s.fps) for s in sequences}
    return Evaluation(rows["offline"], rows["realtime"], fps)


def report(result: Evaluation, output: Path, meta: Mapping[str, Any]) -> str:
    """The Markdown tables (returned) and the CSV/JSON files in ``output``."""
    output.mkdir(parents=True, exist_ok=True)
    parts = []
    header, body = table_rows(result.offline, DETECTION_COLUMNS)
    write_csv(output / "detection.csv", header, body)
    parts.append("Detection (thesis Table 2: every output box with its score, IoU >= 0.5, "
                 "VOC all-points AP)\n\n" + markdown(header, body))
    header, body = table_rows(result.offline, TRACKING_COLUMNS)
    write_csv(output / "tracking.csv", header, body)
    parts.append("Tracking (CLEAR and identity via motmetrics, HOTA via TrackEval; "
                 "IoU >= 0.5; MOTP = mean IoU of matches)\n\n" + markdown(header, body))
    if result.realtime:
        header, body = realtime_rows(result.offline, result.realtime, result.input_fps)
        write_csv(output / "realtime.csv", header, body)
        parts.append("Offline vs real-time (live replay at the input FPS, buffer "
                     "scheduler; dropped frames are misses)\n\n" + markdown(header, body))
    document = {"meta": dict(meta), "offline": result.offline}
    if result.realtime:
        document["realtime"] = result.realtime
    write_atomic(output / "metrics.json", json.dumps(jsonable(document), indent=1) + "\n")
    return "\n\n".join(parts)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m objecttracker.evaluation.mot", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example: python -m objecttracker.evaluation.mot --data ../shared/data/mot15 "
               "--video-dir asset: --output out/mot15 --realtime")
    parser.add_argument("config", nargs="?", default=None,
                        help=f"configuration file (default: {DEFAULT_CONFIG.name})")
    parser.add_argument("--data", required=True, help="dataset folder (see docs/evaluation.md)")
    parser.add_argument("--seqs", nargs="+", help="only these sequences")
    parser.add_argument("--set", action="append", default=[], dest="overrides",
                        metavar="K=V", help="override a config key (repeatable)")
    parser.add_argument("--output", default="out/evaluation", help="output folder")
    parser.add_argument("--results", metavar="DIR",
                        help="score existing MOTChallenge files DIR/SEQ.txt; run nothing")
    parser.add_argument("--realtime", action="store_true",
                        help="also replay each sequence live (buffer scheduler)")
    parser.add_argument("--realtime-fps", type=float, metavar="X",
                        help="live replay rate (default: seqinfo.ini frameRate)")
    parser.add_argument("--video-dir", metavar="DIR",
                        help="folder with SEQ.avi/.mp4 for sequences without img1/")
    parser.add_argument("--source", action="append", default=[], metavar="SEQ=PATH",
                        help="frames of one sequence (video, folder); repeatable")
    parser.add_argument("--benchmark", choices=["MOT15", "MOT16", "MOT17", "MOT20"],
                        help="GT convention (default: from the name or the GT file)")
    parser.add_argument("--plots", action="store_true",
                        help="write OUTPUT/plots/sequences.png")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--report", metavar="PATH",
                        help="also write the tables as Markdown, headed by the command and "
                             "date (docs/results/mot15.md is the docs' copy)")
    return parser


def parse_sources(items: list[str]) -> dict[str, str]:
    sources = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise UserError(f"--source: expected SEQ=PATH, got {item!r}")
        sources[name.strip()] = path.strip()
    return sources


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    args = build_parser().parse_args(argv)
    try:
        if args.results and args.realtime:
            raise UserError("--realtime runs the pipeline; score an earlier real-time run "
                            "with --results OUTPUT/results-realtime")
        if args.realtime_fps is not None and not args.realtime_fps > 0:
            raise UserError("--realtime-fps must be positive")
        config = load_config(args.config if args.config else DEFAULT_CONFIG)
        overrides = dict(parse_override(item) for item in args.overrides)
        config = config.with_overrides(overrides)
        sequences = find_sequences(args.data, args.seqs, video_dir=args.video_dir,
                                   sources=parse_sources(args.source),
                                   benchmark=args.benchmark)
        if not args.results:
            for seq in sequences:
                seq.require_source()
        output = Path(args.output)
        result = evaluate(sequences, config, output,
                          results_dir=Path(args.results) if args.results else None,
                          realtime=args.realtime, realtime_fps=args.realtime_fps,
                          progress=not args.no_progress)
        if not result.offline:
            raise UserError("no sequence with ground truth to score")
        meta = {"data": args.data, "sequences": [s.name for s in sequences],
                "benchmarks": {s.name: s.benchmark for s in sequences},
                "config": str(args.config or DEFAULT_CONFIG), "overrides": overrides,
                "results": args.results, "realtime_fps": args.realtime_fps}
        text = report(result, output, meta)
        print(text)
        if args.report:
            from objecttracker.logger.writers import write_report

            write_report(args.report, "MOTChallenge evaluation", "objecttracker.evaluation.mot",
                         sys.argv[1:] if argv is None else argv, text)
        if args.plots:
            from objecttracker.evaluation.charts import sequence_bars

            path = sequence_bars(result.offline, output / "plots" / "sequences.png",
                                 realtime=result.realtime or None)
            print(f"\nplot: {path}")
        print(f"\nwritten: {output}/detection.csv, tracking.csv"
              f"{', realtime.csv' if result.realtime else ''}, metrics.json")
    except UserError as exc:
        print(f"objecttracker.evaluation.mot: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
