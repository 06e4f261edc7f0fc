"""Whole processes against the peer: start-up, the run and its output, as a user times them.

    python -m bench.process [--source PATH] [--repeat 3] [--max-frames N]

Each case is one command in a fresh interpreter, timed from launch to exit (wall
seconds, and CPU seconds of the child from ``resource.getrusage``), writing its output
into a temporary folder:

* **peer**: ``python -m bench.peer --source S --output results.txt`` (OpenCV decode →
  YOLOX-nano on onnxruntime → roboflow ByteTrack, every frame; a MOTChallenge result
  file);
* **ours**: ``python -m objecttracker --no-gui --source S --output DIR`` with the shipped
  ``objecttracker.yml`` (so the output is on: ``results.txt`` and a YAML file per
  frame), every_frame, interval 4 MOSSE and the default interval 4 MEDIANFLOW.

The cases run interleaved (one of each per round, so a busy spell of the machine
spreads over all of them); the table gives the median round's wall time, its ratio to
the peer's median (**×peer**: peer wall / our wall, higher is faster) and the frames
per second of wall time. Markdown on stdout, progress on stderr; exit 2 with one line
when the video or model is missing, 1 when a case fails. Nothing asserts on timings.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from bench.common import (DEFAULT_MODEL, DEFAULT_SOURCE, EXIT_BAD_INPUT, EXIT_OK, REPO_ROOT,
                          BenchError, positive_int)
from bench.pipeline_fps import check_assets, core_count, cpu_model, load_average

PROG = "bench.process"


@dataclass(frozen=True)
class Case:
    """One command line to time; ``{out}`` is replaced by its temporary output folder."""

    label: str
    argv: tuple[str, ...]


def cases(source: str, max_frames: int | None) -> list[Case]:
    ours = (sys.executable, "-m", "objecttracker", "--no-gui", "--source", source,
            "--output", "{out}")
    limit = ("--set", f"Source.MaxFrames={max_frames}") if max_frames else ()
    peer_limit = ("--max-frames", str(max_frames)) if max_frames else ()
    return [
        Case("peer ByteTrack", (sys.executable, "-m", "bench.peer", "--source", source,
                                "--output", "{out}/results.txt", *peer_limit)),
        Case("every_frame", (*ours, *limit, "--set", "Tracker.Scheduler=every_frame")),
        Case("interval 4 MOSSE", (*ours, *limit, "--set", "Tracker.Type=MOSSE")),
        Case("interval 4 MEDIANFLOW (defaults)", (*ours, *limit)),
    ]


def time_case(case: Case) -> tuple[float, float]:
    """``(wall s, CPU s)`` of one run of ``case``; raises ``RuntimeError`` if it fails."""
    with tempfile.TemporaryDirectory(prefix="objecttracker-process-") as out:
        argv = [part.replace("{out}", out) for part in case.argv]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        done = subprocess.run(argv, cwd=REPO_ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - started
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode != 0:
            raise RuntimeError(f"{case.label} failed (exit {done.returncode}): "
                               f"{done.stderr.strip()[-2000:]}")
        if not any(Path(out).rglob("results.txt")):
            raise RuntimeError(f"{case.label} wrote no results.txt")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def frame_count(source: str, max_frames: int | None) -> int:
    from objecttracker.camera.sources import open_source

    with open_source(source) as frames:
        total = frames.info.frame_count or 0
    return min(total, max_frames) if max_frames else total


def report(results: dict[str, list[tuple[float, float]]], frames: int) -> str:
    def median_round(runs: list[tuple[float, float]]) -> tuple[float, float]:
        return sorted(runs)[len(runs) // 2]

    peer_wall = statistics.median(w for w, _ in results["peer ByteTrack"])
    lines = ["| case | wall s (median) | min–max | ×peer | FPS of wall time | CPU s |",
             "|---|---:|---:|---:|---:|---:|"]
    for label, runs in results.items():
        wall, cpu = median_round(runs)
        walls = [w for w, _ in runs]
        lines.append(f"| {label} | {wall:.2f} | {min(walls):.2f}–{max(walls):.2f} | "
                     f"{peer_wall / wall:.2f} | {frames / wall:.1f} | {cpu:.1f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=f"python -m {PROG}",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--source", metavar="PATH", default=str(DEFAULT_SOURCE),
                        help="video or image sequence (default: the demo video)")
    parser.add_argument("--repeat", metavar="N", type=positive_int, default=3,
                        help="rounds; the table shows the median (default: 3)")
    parser.add_argument("--max-frames", metavar="N", type=positive_int, default=None,
                        help="stop every case after N frames (default: the whole source)")
    args = parser.parse_args(argv)
    try:
        check_assets(args.source, str(DEFAULT_MODEL))
    except BenchError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    chosen = cases(args.source, args.max_frames)
    results: dict[str, list[tuple[float, float]]] = {c.label: [] for c in chosen}
    started = time.monotonic()
    load_before = load_average()
    try:
        for round_number in range(1, args.repeat + 1):
            for case in chosen:
                wall, cpu = time_case(case)
                results[case.label].append((wall, cpu))
                print(f"{PROG}: round {round_number}/{args.repeat} {case.label}: "
                      f"{wall:.2f} s wall, {cpu:.1f} s CPU", file=sys.stderr, flush=True)
    except RuntimeError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    print(f"`python -m {PROG} {' '.join(argv if argv is not None else sys.argv[1:])}`, "
          f"{time.strftime('%Y-%m-%d')}, {cpu_model()}, {core_count()} cores, load "
          f"{load_before} before, {load_average()} after, {time.monotonic() - started:.0f} s, "
          f"{frame_count(args.source, args.max_frames)} frames of {Path(args.source).name}:\n")
    print(report(results, frame_count(args.source, args.max_frames)))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
