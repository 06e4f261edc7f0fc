"""Throughput of the headless pipeline on PETS09-S2L1, per scheduler.

    python -m bench.pipeline_fps [--source PATH] [--model PATH] [--tracker MEDIANFLOW]
                                 [--repeat N] [--max-frames N] [--write-frames]
                                 [--set Section.Key=VALUE ...]

Runs :class:`objecttracker.pipeline.runner.Pipeline` in this process (no GUI, no progress bar, the
regime controller off as for any batch run over a file) for the schedulers
``every_frame``, ``interval`` 4, ``interval`` 2 and 8, and ``buffer``, each ``--repeat``
times, and prints a Markdown report on stdout: the machine, the library versions, the
command line and one table row per configuration (median of the repeats, with the
min-max of the pipeline FPS).  Progress goes to stderr, one line per run.

By default ``Logger.Status`` is false, so the figures are those of the pipeline and not
of the disk; ``--write-frames`` adds the per-frame YAML writer
(:class:`objecttracker.logger.writers.RunWriter`) writing into a temporary folder.
``--set`` changes any other setting of every run, e.g. ``--set Network.Backend=openvino
--set Network.Precision=bf16`` to compare backends inside the pipeline.

The repeats are interleaved (every configuration once, then again), so a slow spell
of the machine spreads over all rows instead of spoiling one.  One short warm-up run,
not counted, comes first.  Nothing here asserts on timings: the figures are noisy and
depend on what else the machine is doing.

Exit status: 0 done, 2 bad input (a missing asset, a bad setting: one line on stderr).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import shlex
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from bench.common import (DEFAULT_MODEL, DEFAULT_SOURCE, EXIT_BAD_INPUT, EXIT_OK, BenchError,
                          positive_int)

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # keep OpenCV's own warnings off stderr

WARMUP_FRAMES = 8
PROG = "bench.pipeline_fps"


@dataclass(frozen=True)
class Setup:
    """One benchmarked configuration: a scheduler and, for ``interval``, its N."""

    scheduler: str
    interval: int | None  # None: the scheduler decides (buffer)

    @property
    def label(self) -> str:
        return self.scheduler if self.scheduler != "interval" else f"interval {self.interval}"

    @property
    def interval_text(self) -> str:
        return "adaptive" if self.interval is None else str(self.interval)

    def overrides(self) -> dict[str, Any]:
        values: dict[str, Any] = {"Tracker.Scheduler": self.scheduler}
        if self.scheduler == "interval":
            values["Tracker.Interval"] = self.interval
        return values


#: The issue's two configurations first, then the extra rows.
SETUPS: tuple[Setup, ...] = (
    Setup("every_frame", 1),
    Setup("interval", 4),
    Setup("interval", 2),
    Setup("interval", 8),
    Setup("buffer", None),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=f"python -m {PROG}",
        description="Measure the headless pipeline's FPS on PETS09-S2L1 for the "
                    "every_frame, interval (2, 4, 8) and buffer schedulers.",
        epilog="Smoke check: python -m bench.pipeline_fps --max-frames 30 --repeat 1")
    parser.add_argument("--source", metavar="PATH", default=str(DEFAULT_SOURCE),
                        help="video or image sequence (default: the demo video in the asset cache)")
    parser.add_argument("--model", metavar="PATH", default=str(DEFAULT_MODEL),
                        help="ONNX detector (default: yolox_nano.onnx in the asset cache)")
    parser.add_argument("--tracker", metavar="TYPE", default="MEDIANFLOW",
                        help="visual tracker type, e.g. MEDIANFLOW, KCF, CSRT, MOSSE; "
                             "CORRELATION uses dlib (default: MEDIANFLOW)")
    parser.add_argument("--repeat", metavar="N", type=positive_int, default=3,
                        help="runs per configuration; the table shows the median "
                             "(default: 3)")
    parser.add_argument("--max-frames", metavar="N", type=positive_int, default=None,
                        help="stop each run after N frames (default: the whole source)")
    parser.add_argument("--write-frames", action="store_true",
                        help="also write the per-frame YAML files and results.txt "
                             "(logger.writers.RunWriter) into a temporary folder")
    parser.add_argument("--set", metavar="Section.Key=VALUE", action="append", default=[],
                        dest="overrides",
                        help="override a config key in every run (repeatable), e.g. "
                             "Network.Backend=openvino")
    return parser




def check_assets(source: str, model: str) -> None:
    """Fail early, in one line, when the video or the model is not there."""
    for what, option, path in (("source video", "--source", source),
                               ("model", "--model", model)):
        if not Path(path).exists():
            raise BenchError(f"{what} not found: {path} (run scripts/setup.sh to fetch "
                             f"the assets, or pass {option})")


# -------------------------------------------------------------------------- machine
def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as handle:
            for line in handle:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def core_count() -> str:
    from objecttracker.pipeline.runner import usable_cores

    total, usable = os.cpu_count() or 0, usable_cores()
    return f"{total}" if usable == total else f"{total} ({usable} usable by this process)"


def versions() -> dict[str, str]:
    import cv2
    import numpy
    import onnxruntime

    return {"Python": platform.python_version(), "onnxruntime": onnxruntime.__version__,
            "OpenCV": cv2.__version__, "numpy": numpy.__version__}


def load_average() -> str:
    """The 1-minute load average, to show how busy the machine was (other processes)."""
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except (AttributeError, OSError):
        return "n/a"


def peak_rss_mib() -> float:
    """This process's peak resident set size so far (``ru_maxrss`` is KiB on Linux)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024 * 1024) if sys.platform == "darwin" else peak / 1024


# -------------------------------------------------------------------------- running
def base_config(args: argparse.Namespace):  # -> pipeline.config.Config
    from objecttracker.pipeline.config import load_config, parse_override
    from objecttracker.tracker.single import TRACKER_TYPES

    kind = args.tracker.strip().upper()
    lib = "dlib" if kind in TRACKER_TYPES["dlib"] else "opencv"
    overrides: dict[str, Any] = {
        "Source.Path": os.path.abspath(args.source),
        "Network.Model": os.path.abspath(args.model),
        "Tracker.Lib": lib,
        "Tracker.Type": kind,
        "Logger.Status": bool(args.write_frames),
        "GUI.Enabled": False,
    }
    if args.max_frames is not None:
        overrides["Source.MaxFrames"] = args.max_frames
    overrides.update(parse_override(item) for item in args.overrides)
    return load_config(None).with_overrides(overrides, origin=PROG)


def cpu_seconds() -> float:
    """User + system CPU time of this process so far, all threads together."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def run_once(config, write_frames: bool) -> dict[str, Any]:
    """One headless run; returns the pipeline's summary plus ``cpu_seconds`` of the run."""
    before = cpu_seconds()
    summary = _run_pipeline(config, write_frames)
    summary["cpu_seconds"] = round(cpu_seconds() - before, 3)
    return summary


def _run_pipeline(config, write_frames: bool) -> dict[str, Any]:
    from objecttracker.logger.writers import RunWriter
    from objecttracker.pipeline.runner import Pipeline

    pipeline = Pipeline(config)
    if not write_frames:
        return pipeline.run([])
    with tempfile.TemporaryDirectory(prefix="objecttracker-bench-") as out:
        try:
            writer = RunWriter(out, frame_files=True)
        except BaseException:
            pipeline.close()
            raise
        try:
            summary = pipeline.run([writer.write_frame])
        except BaseException:
            writer.abandon()
            raise
        writer.close(summary)
    return summary


def benchmark(args: argparse.Namespace) -> tuple[dict[Setup, list[dict[str, Any]]], float]:
    """Every configuration ``args.repeat`` times, interleaved; returns the summaries."""
    config = base_config(args)
    started = time.monotonic()
    args.load_before = load_average()
    warm = config.with_overrides({"Tracker.Scheduler": "every_frame",
                                  "Source.MaxFrames": min(WARMUP_FRAMES,
                                                          args.max_frames or WARMUP_FRAMES)},
                                 origin=PROG)
    print(f"{PROG}: warm-up ({warm['Source.MaxFrames']} frames, not counted)",
          file=sys.stderr, flush=True)
    run_once(warm, args.write_frames)
    results: dict[Setup, list[dict[str, Any]]] = {setup: [] for setup in SETUPS}
    total = len(SETUPS) * args.repeat
    done = 0
    for rep in range(1, args.repeat + 1):
        for setup in SETUPS:
            done += 1
            summary = run_once(config.with_overrides(setup.overrides(), origin=PROG),
                               args.write_frames)
            results[setup].append(summary)
            print(f"{PROG}: [{done}/{total}] {setup.label:<11} {config['Tracker.Type']} "
                  f"run {rep}/{args.repeat}: {summary['frames_out']} frames, "
                  f"{summary['detections_run']} detections, {summary['frames_dropped']} "
                  f"dropped, {summary['fps_pipeline']:.2f} FPS pipeline "
                  f"(network {summary['fps_network']:.2f}, tracker "
                  f"{summary['fps_tracker']:.2f}), {summary['wall_seconds']:.1f} s wall, "
                  f"{summary['cpu_seconds']:.1f} s CPU",
                  file=sys.stderr, flush=True)
    return results, time.monotonic() - started


# -------------------------------------------------------------------------- report
def _count(values: list[int]) -> str:
    low, high = min(values), max(values)
    return f"{low}" if low == high else f"{low}–{high}"


def table(results: dict[Setup, list[dict[str, Any]]], tracker: str) -> str:
    header = ("| scheduler | interval | tracker | frames | detections | dropped | "
              "FPS pipeline (median) | FPS pipeline (min–max) | FPS network | "
              "FPS tracker | wall s | CPU s |")
    lines = [header, "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for setup, runs in results.items():
        def med(key: str) -> float:
            return statistics.median(run[key] for run in runs)
        fps = [run["fps_pipeline"] for run in runs]
        lines.append(
            f"| {setup.scheduler} | {setup.interval_text} | {tracker} "
            f"| {_count([r['frames_out'] for r in runs])} "
            f"| {_count([r['detections_run'] for r in runs])} "
            f"| {_count([r['frames_dropped'] for r in runs])} "
            f"| {med('fps_pipeline'):.2f} | {min(fps):.2f}–{max(fps):.2f} "
            f"| {med('fps_network'):.2f} | {med('fps_tracker'):.2f} "
            f"| {med('wall_seconds'):.1f} | {med('cpu_seconds'):.1f} |")
    return "\n".join(lines)


def report(args: argparse.Namespace, argv: Sequence[str],
           results: dict[Setup, list[dict[str, Any]]], elapsed: float) -> str:
    first = next(iter(results.values()))[0]
    lib = versions()
    output = ("per-frame YAML + results.txt via logger.writers.RunWriter into a temporary "
              "folder" if args.write_frames else "none (Logger.Status false)")
    lines = [
        "## Pipeline FPS benchmark",
        "",
        f"- command: `{shlex.join(['python', '-m', PROG, *argv])}`",
        f"- interpreter: `{sys.executable}`",
        f"- machine: {cpu_model()}, {core_count()} cores, {platform.system()} "
        f"{platform.release()}",
        "- versions: " + ", ".join(f"{name} {ver}" for name, ver in lib.items()),
        f"- source: {first['source']}"
        + (f" (first {args.max_frames} frames)" if args.max_frames else ""),
        f"- model: {os.path.abspath(args.model)}",
        f"- output: {output}",
        f"- runs: {args.repeat} per configuration, interleaved, after one warm-up run; "
        f"median shown; {elapsed:.0f} s in all",
        f"- load average (1 min) before / after: {getattr(args, 'load_before', 'n/a')} / "
        f"{load_average()} (on {os.cpu_count()} cores; other processes count too)",
        f"- peak RSS of the benchmark process: {peak_rss_mib():.0f} MiB",
        "",
        table(results, first["config"]["Tracker"]["Type"]),
        "",
        "FPS pipeline = frames out / wall time of the run; FPS network = detections per "
        "second of the network thread's busy time; FPS tracker = frames per second of the "
        "tracker thread's busy time, which includes its waits for a key frame's detections "
        "(dropped frames excluded); CPU s = CPU time of the benchmark process during the "
        "run, all threads (CPU s / wall s = cores it kept busy).",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from objecttracker.core.errors import UserError

    try:
        check_assets(args.source, args.model)
        results, elapsed = benchmark(args)
    except (BenchError, UserError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    print(report(args, argv, results, elapsed), flush=True)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
