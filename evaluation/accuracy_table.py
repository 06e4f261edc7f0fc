"""Accuracy of the tracker on a MOTChallenge sequence, per scheduler and visual tracker.

    python -m objecttracker.evaluation.accuracy_table [--source PATH] [--gt GT.txt]
        [--trackers MEDIANFLOW KCF ...] [--intervals 1 2 4 8] [--set K=V ...]

Runs the real pipeline headless (``interval`` scheduler; interval 1 is every frame)
and evaluates its MOTChallenge output with motmetrics at IoU >= 0.5.  Defaults: the
PETS09-S2L1 video in the asset cache against ``../shared/data/mot15/PETS09-S2L1/gt``.
Prints a Markdown table: MOTA, IDF1, IDSW, FP, FN and the pipeline's FPS.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from objecttracker.core.assets import VIDEO_NAME, asset_dir
from objecttracker.core.errors import UserError
from objecttracker.evaluation.metrics import clear_metrics
from objecttracker.logger.writers import RunWriter
from objecttracker.pipeline.config import load_config, parse_override
from objecttracker.pipeline.runner import Pipeline

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SOURCE = asset_dir() / VIDEO_NAME
DEFAULT_GT = REPO.parent / "shared" / "data" / "mot15" / "PETS09-S2L1" / "gt" / "gt.txt"
TRACKERS = ["MEDIANFLOW", "KCF", "MOSSE", "CORRELATION", "NONE"]


def evaluate(source: str, gt: str, tracker: str, interval: int,
             overrides: dict | None = None) -> dict[str, float]:
    """Run one configuration over ``source`` and score it against ``gt``."""
    values = {"Source.Path": source, "Tracker.Scheduler": "interval",
              "Tracker.Interval": interval, "Tracker.Type": tracker,
              "Tracker.Lib": "dlib" if tracker == "CORRELATION" else "opencv",
              "Logger.FrameFiles": False}
    values.update(overrides or {})
    config = load_config(REPO / "objecttracker.yml").with_overrides(values)
    with tempfile.TemporaryDirectory() as out:
        writer = RunWriter(out, frame_files=False)
        summary = Pipeline(config).run([writer.write_frame])
        writer.close(summary)
        metrics = clear_metrics(gt, Path(out) / "results.txt")
    metrics["fps_pipeline"] = summary["fps_pipeline"]
    return metrics


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--source", default=str(DEFAULT_SOURCE))
    parser.add_argument("--gt", default=str(DEFAULT_GT))
    parser.add_argument("--trackers", nargs="+", default=TRACKERS)
    parser.add_argument("--intervals", nargs="+", type=int, default=[1, 2, 4, 8])
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    args = parser.parse_args(argv)
    try:
        overrides = dict(parse_override(item) for item in args.overrides)
        for path in (args.source, args.gt):
            if not Path(path).exists():
                raise UserError(f"not found: {path} (run scripts/setup.sh; ../shared holds GT)")
        print("| schedule | tracker | MOTA | IDF1 | IDSW | FP | FN | FPS |")
        print("|---|---|---:|---:|---:|---:|---:|---:|")
        for interval in args.intervals:
            for tracker in args.trackers:
                m = evaluate(args.source, args.gt, tracker, interval, overrides)
                schedule = "every_frame" if interval == 1 else f"interval {interval}"
                print(f"| {schedule} | {tracker} | {100 * m['mota']:.1f} | "
                      f"{100 * m['idf1']:.1f} | {m['num_switches']:.0f} | "
                      f"{m['num_false_positives']:.0f} | {m['num_misses']:.0f} | "
                      f"{m['fps_pipeline']:.1f} |", flush=True)
    except UserError as exc:
        print(f"accuracy_table: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
