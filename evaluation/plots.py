"""Plots of evaluation results (matplotlib, PNG, no display needed).

    python -m objecttracker.evaluation.plots bars OUT/metrics.json [--output PNG]
    python -m objecttracker.evaluation.plots curve --data DATASET [--seqs ...] [CONFIG] [--set K=V ...]
        [--trackers MEDIANFLOW KCF MOSSE NONE] [--intervals 1 2 4 8] [--workers 1]
        [--video-dir DIR] [--ray ADDRESS] --output DIR

``bars``: per-sequence MOTA / IDF1 / HOTA bars from the ``metrics.json`` that
``python -m objecttracker.evaluation.mot`` writes (``--plots`` there does the same), with the
real-time scores beside the offline ones when the run had ``--realtime``.

``curve``: accuracy versus speed: the pipeline runs over the sequences for every
tracker type × detection interval (``interval`` scheduler, through the sweep machinery,
:mod:`objecttracker.evaluation.sweep`), and MOTA and HOTA over all sequences are plotted against the
pipeline's FPS, one line per tracker type, each point labelled with its interval.
Writes ``DIR/accuracy_vs_fps.png`` and ``DIR/accuracy_vs_fps.csv``. The default is one
worker, so the FPS measured are those of a machine running one pipeline at a time.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from objecttracker.core.errors import UserError
from objecttracker.evaluation.charts import accuracy_vs_fps, curve_points, sequence_bars


def _bars_main(args: argparse.Namespace) -> int:
    try:
        document = json.loads(Path(args.metrics).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot read {args.metrics}: {exc}") from None
    if "offline" not in document:
        raise UserError(f"{args.metrics}: not a metrics.json of evaluation.mot")
    output = Path(args.output) if args.output else Path(args.metrics).parent / "plots" \
        / "sequences.png"
    print(sequence_bars(document["offline"], output, document.get("realtime")))
    return 0


def _curve_main(args: argparse.Namespace) -> int:
    from objecttracker.evaluation.mot import markdown, parse_sources, write_csv
    from objecttracker.evaluation.sweep import SweepSpec, run_sweep
    from objecttracker.pipeline.config import parse_override

    fixed = dict(parse_override(item) for item in args.overrides)
    fixed["Tracker.Scheduler"] = "interval"
    kinds = [{"name": t, "Tracker.Type": t,  # CORRELATION is dlib's, the others OpenCV's
              "Tracker.Lib": "dlib" if t.upper() == "CORRELATION" else "opencv"}
             for t in args.trackers]
    spec = SweepSpec(path=Path("<curve>"), data=Path(args.data), seqs=args.seqs,
                     video_dir=Path(args.video_dir) if args.video_dir else None,
                     sources={k: Path(v) for k, v in parse_sources(args.source).items()},
                     config=Path(args.config) if args.config else None, fixed=fixed,
                     grid={"Tracker.Type": kinds, "Tracker.Interval": args.intervals})
    outcome = run_sweep(spec, workers=args.workers, ray=args.ray, metric="mota",
                        progress=not args.no_progress)
    points = curve_points(outcome.ranked)
    out = Path(args.output)
    header = ["tracker", "interval", "FPS pipeline", "FPS net", "FPS tracker", "MOTA",
              "IDF1", "HOTA", "AP"]
    body = [[p["tracker"], str(p["interval"])] +
            [f"{p[k]:.1f}" for k in ("fps_pipeline", "fps_network", "fps_tracker")] +
            [f"{100 * p[k]:.1f}" for k in ("mota", "idf1", "hota", "ap")] for p in points]
    write_csv(out / "accuracy_vs_fps.csv", header, body)
    print(markdown(header, body, "l" + "r" * (len(header) - 1)))
    seqs = ", ".join(outcome.ranked[0]["sequences"]) if outcome.ranked else ""
    print(accuracy_vs_fps(points, out / "accuracy_vs_fps.png",
                          title=f"objecttracker on {seqs} ({outcome.backend})"))
    return 0


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    parser = argparse.ArgumentParser(prog="python -m objecttracker.evaluation.plots",
                                     description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    bars = sub.add_parser("bars", help="per-sequence MOTA/IDF1/HOTA bars from metrics.json")
    bars.add_argument("metrics", help="metrics.json written by evaluation.mot")
    bars.add_argument("--output", help="PNG (default: beside it, plots/sequences.png)")
    curve = sub.add_parser("curve", help="accuracy vs FPS over intervals, per tracker")
    curve.add_argument("config", nargs="?", default=None)
    curve.add_argument("--data", required=True)
    curve.add_argument("--seqs", nargs="+")
    curve.add_argument("--video-dir")
    curve.add_argument("--source", action="append", default=[], metavar="SEQ=PATH")
    curve.add_argument("--set", action="append", default=[], dest="overrides", metavar="K=V")
    curve.add_argument("--trackers", nargs="+", default=["MEDIANFLOW", "KCF", "MOSSE", "NONE"])
    curve.add_argument("--intervals", nargs="+", type=int, default=[1, 2, 4, 8])
    curve.add_argument("--workers", type=int, default=1,
                       help="parallel runs (default 1: FPS of an unloaded machine)")
    curve.add_argument("--ray", metavar="auto|local|ADDRESS")
    curve.add_argument("--output", required=True, help="output folder")
    curve.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    try:
        return _bars_main(args) if args.command == "bars" else _curve_main(args)
    except UserError as exc:
        print(f"objecttracker.evaluation.plots: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
