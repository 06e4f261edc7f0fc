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
import math
import os
import sys
from pathlib import Path
from typing import Any, Mapping

from objecttracker.core.errors import UserError

BAR_METRICS = [("MOTA", "mota"), ("IDF1", "idf1"), ("HOTA", "hota")]
TOTAL = "COMBINED"


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise UserError("plots need matplotlib: .venv/bin/pip install matplotlib==3.11.2") \
            from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, path: str | Path) -> Path:
    """Lay ``fig`` out, write it to ``path`` (creating its folder), close it."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _value(row: Mapping[str, Any], key: str) -> float:
    value = row.get(key)
    return 100.0 * float(value) if value is not None and math.isfinite(float(value)) \
        else float("nan")


def sequence_bars(offline: Mapping[str, Mapping[str, Any]], path: str | Path,
                  realtime: Mapping[str, Mapping[str, Any]] | None = None,
                  title: str = "objecttracker per sequence") -> Path:
    """Grouped bars: per sequence (and COMBINED), MOTA / IDF1 / HOTA in percent."""
    plt = _pyplot()
    names = list(offline)
    runs = [("offline", offline)] + ([("real-time", realtime)] if realtime else [])
    width = 0.8 / (len(BAR_METRICS) * len(runs))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(names) + 2), 4.2))
    colours = ["tab:blue", "tab:orange", "tab:green"]
    slot = 0
    for r, (run_name, rows) in enumerate(runs):
        for m, (label, key) in enumerate(BAR_METRICS):
            xs = [i - 0.4 + (slot + 0.5) * width for i in range(len(names))]
            ys = [_value(rows.get(n, {}), key) for n in names]
            bars = ax.bar(xs, ys, width, color=colours[m], alpha=1.0 if r == 0 else 0.55,
                          hatch=None if r == 0 else "//", edgecolor="white",
                          label=label if len(runs) == 1 else f"{label} ({run_name})")
            for bar, y in zip(bars, ys):
                if math.isfinite(y):
                    ax.annotate(f"{y:.0f}", (bar.get_x() + bar.get_width() / 2, max(y, 0)),
                                ha="center", va="bottom", fontsize=7)
            slot += 1
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("%")
    low = min([0.0] + [_value(rows.get(n, {}), k) for _, rows in runs for n in names
                       for _, k in BAR_METRICS if math.isfinite(_value(rows.get(n, {}), k))])
    ax.set_ylim(min(0.0, low - 5), 118)  # room for the legend above the bars
    ax.axhline(0, color="black", linewidth=0.6)
    ax.set_title(title)
    ax.legend(fontsize=8, ncol=len(runs), loc="upper right")
    ax.grid(axis="y", alpha=0.3)
    return _save(plt, fig, path)


def accuracy_vs_fps(points: list[Mapping[str, Any]], path: str | Path,
                    title: str = "accuracy vs speed") -> Path:
    """One line per tracker over its intervals: MOTA and HOTA (%) against pipeline FPS.

    ``points``: dicts with ``tracker``, ``interval``, ``fps_pipeline``, ``mota``, ``hota``.
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    trackers = list(dict.fromkeys(p["tracker"] for p in points))
    for ax, (label, key) in zip(axes, [("MOTA", "mota"), ("HOTA", "hota")]):
        for tracker in trackers:
            mine = sorted((p for p in points if p["tracker"] == tracker),
                          key=lambda p: p["interval"])
            xs = [float(p["fps_pipeline"]) for p in mine]
            ys = [_value(p, key) for p in mine]
            ax.plot(xs, ys, marker="o", label=tracker)
            for p, x, y in zip(mine, xs, ys):
                ax.annotate(f"{p['interval']}", (x, y), textcoords="offset points",
                            xytext=(4, 4), fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("pipeline FPS (log scale)")
        ax.set_ylabel(f"{label} (%)")
        ax.set_title(f"{label} vs FPS (labels: detection interval)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return _save(plt, fig, path)


def curve_points(ranked: list[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Sweep rows (grid Tracker.Type × Tracker.Interval) as plot points."""
    points = []
    for row in ranked:
        m = row["metrics"]
        points.append({"tracker": row["labels"]["Tracker.Type"],
                       "interval": int(row["labels"]["Tracker.Interval"]),
                       **{k: m.get(k, float("nan")) for k in (
                           "fps_pipeline", "fps_network", "fps_tracker", "mota", "idf1",
                           "hota", "ap")}})
    return sorted(points, key=lambda p: (p["tracker"], p["interval"]))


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
