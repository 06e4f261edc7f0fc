"""Long run: loop PETS09-S2L1 through the real pipeline and watch memory and speed.

    python -m bench.long_run [--frames 20000] [--sample 500] [--warmup 2000]
                             [--source PATH] [--model PATH] [--tracker MEDIANFLOW]
                             [--interval 4] [--no-write] [--plot PNG | --no-plot]

Runs :class:`objecttracker.pipeline.runner.Pipeline` headless in this process (interval scheduler,
``--tracker``, the regime controller off as for any batch run) over a source that
loops the video: at its end the video is closed and opened again, so ``--frames``
frames go through one run, one pipeline, one tracker and one writer.  By default the
per-frame YAML files and ``results.txt`` are written (:class:`objecttracker.logger.writers.RunWriter`)
into a temporary folder, removed afterwards; ``--no-write`` measures without them.

Every ``--sample`` output frames it records the resident set size (``/proc/self/statm``)
and the FPS of the last window, prints a Markdown table on stdout, the verdict
"memory within ±5 % after warm-up (first N frames)" (the reference is the first sample
after the warm-up; every later sample must stay within ±5 % of it) and the RSS slope,
and, when matplotlib is importable, plots RSS and FPS over the frames into ``--plot``
(default ``docs/img/long_run.png``).  Progress goes to stderr, one line per sample.

Exit status: 0 memory held, 1 it did not, 2 bad input (one line on stderr).
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # keep OpenCV's own warnings off stderr
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import numpy as np  # noqa: E402

from bench.common import (DEFAULT_MODEL, DEFAULT_SOURCE, EXIT_BAD_INPUT, EXIT_OK, REPO_ROOT,
                          positive_int)
from bench.pipeline_fps import core_count, cpu_model, load_average, versions  # noqa: E402
from objecttracker.camera.sources import FrameSource, SourceInfo, open_source  # noqa: E402

DEFAULT_PLOT = REPO_ROOT / "docs" / "img" / "long_run.png"
TOLERANCE = 0.05  # ±5 % of the reference RSS
EXIT_DRIFT = 1
PROG = "bench.long_run"
PAGE = os.sysconf("SC_PAGE_SIZE")


class LoopingSource(FrameSource):
    """A file source that starts over at its end, up to ``frames`` frames in all.

    Each loop closes the capture and opens the file again, so opening and releasing
    a video is part of what the long run exercises.
    """

    def __init__(self, path: str, frames: int) -> None:
        self._path, self._frames = path, frames
        self._inner: FrameSource | None = open_source(path)
        self._read = 0
        self.loops = 1
        inner = self._inner.info
        self.info = SourceInfo(kind=inner.kind, description=f"{inner.description}, looped",
                               fps=inner.fps, frame_count=frames, size=inner.size,
                               is_live=False)

    def read(self) -> np.ndarray | None:
        if self._inner is None or self._read >= self._frames:
            return None
        frame = self._inner.read()
        if frame is None:  # end of the video: start over
            self._inner.close()
            self._inner = open_source(self._path)
            self.loops += 1
            frame = self._inner.read()
            if frame is None:
                return None
        self._read += 1
        return frame

    def close(self) -> None:
        if self._inner is not None:
            self._inner.close()
            self._inner = None


def rss_mib() -> float:
    """Resident set size of this process now, in MiB (second field of /proc/self/statm)."""
    with open("/proc/self/statm", encoding="ascii") as handle:
        return int(handle.read().split()[1]) * PAGE / (1024 * 1024)


@dataclass
class Sample:
    frame: int
    seconds: float  # since the run started
    rss_mib: float
    fps_window: float  # over the frames since the previous sample
    fps_total: float  # since the start


class Sampler:
    """A result sink that records RSS and FPS every ``every`` output frames."""

    def __init__(self, every: int) -> None:
        self.every = every
        self.samples: list[Sample] = []
        self._count = 0
        self._start = self._last = time.monotonic()

    def __call__(self, result: Any) -> None:
        self._count += 1
        if self._count % self.every:
            return
        now = time.monotonic()
        sample = Sample(self._count, now - self._start, rss_mib(),
                        self.every / (now - self._last) if now > self._last else 0.0,
                        self._count / (now - self._start) if now > self._start else 0.0)
        self._last = now
        self.samples.append(sample)
        print(f"{PROG}: frame {sample.frame}: RSS {sample.rss_mib:.1f} MiB, "
              f"{sample.fps_window:.1f} FPS (window), {sample.fps_total:.1f} FPS (total)",
              file=sys.stderr, flush=True)


@dataclass
class Verdict:
    held: bool
    reference: Sample | None
    low: float  # lowest / highest RSS after warm-up, relative to the reference
    high: float
    slope_mib_per_10k: float  # least-squares trend of RSS after warm-up

    def line(self, warmup: int) -> str:
        if self.reference is None:
            return (f"memory within ±{TOLERANCE * 100:.0f} % after warm-up (first {warmup} frames): "
                    "not measured (no sample after the warm-up; run more --frames)")
        return (f"memory within ±{TOLERANCE * 100:.0f} % after warm-up (first {warmup} "
                f"frames): {'yes' if self.held else 'NO'} — reference "
                f"{self.reference.rss_mib:.1f} MiB at frame {self.reference.frame}, range "
                f"{self.low * 100:+.1f} % … {self.high * 100:+.1f} %, trend "
                f"{self.slope_mib_per_10k:+.2f} MiB per 10,000 frames")


def judge(samples: list[Sample], warmup: int) -> Verdict:
    after = [s for s in samples if s.frame >= warmup]
    if not after:
        return Verdict(False, None, 0.0, 0.0, 0.0)
    ref = after[0]
    rel = [(s.rss_mib - ref.rss_mib) / ref.rss_mib for s in after]
    slope = 0.0
    if len(after) >= 2:
        slope = float(np.polyfit([s.frame for s in after], [s.rss_mib for s in after], 1)[0])
    held = all(abs(r) <= TOLERANCE for r in rel)
    return Verdict(held, ref, min(rel), max(rel), slope * 10_000)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=f"python -m {PROG}",
        description="Loop PETS09-S2L1 through the headless pipeline and record RSS and FPS.",
        epilog="Smoke check: python -m bench.long_run --frames 1500 --sample 250 "
               "--warmup 500 --no-plot")
    parser.add_argument("--frames", type=positive_int, default=20_000,
                        help="frames in the run (default: 20000)")
    parser.add_argument("--sample", type=positive_int, default=500,
                        help="record RSS and FPS every N frames (default: 500)")
    parser.add_argument("--warmup", type=int, default=2000,
                        help="frames before the memory reference is taken (default: 2000)")
    parser.add_argument("--source", default=str(DEFAULT_SOURCE),
                        help="video to loop (default: the demo video in the asset cache)")
    parser.add_argument("--model", default=str(DEFAULT_MODEL),
                        help="ONNX detector (default: yolox_nano.onnx in the asset cache)")
    parser.add_argument("--tracker", default="MEDIANFLOW",
                        help="visual tracker type (default: MEDIANFLOW)")
    parser.add_argument("--interval", type=positive_int, default=4,
                        help="detect on every N-th frame (default: 4)")
    parser.add_argument("--no-write", action="store_true",
                        help="do not write the frame files and results.txt")
    parser.add_argument("--plot", default=str(DEFAULT_PLOT),
                        help="PNG to write (default: docs/img/long_run.png)")
    parser.add_argument("--no-plot", action="store_true", help="do not write the plot")
    return parser



def run(args: argparse.Namespace) -> tuple[dict[str, Any], list[Sample], int]:
    """The long run; returns the pipeline summary, the samples and the loops made."""
    from objecttracker.logger.writers import RunWriter
    from objecttracker.pipeline.config import load_config
    from objecttracker.pipeline.runner import Pipeline

    for what, path in (("source video", args.source), ("model", args.model)):
        if not Path(path).is_file():
            from objecttracker.core.errors import UserError
            raise UserError(f"{what} not found: {path} (run scripts/setup.sh)")
    config = load_config(None).with_overrides({
        "Source.Path": os.path.abspath(args.source),
        "Network.Model": os.path.abspath(args.model),
        "Tracker.Type": args.tracker.strip().upper(),
        "Tracker.Scheduler": "interval", "Tracker.Interval": args.interval,
        "Tracker.MaxAge": max(30, args.interval),
        "Logger.Status": not args.no_write, "GUI.Enabled": False,
    }, origin=PROG)
    source = LoopingSource(os.path.abspath(args.source), args.frames)
    pipeline = Pipeline(config, source=source)
    sampler = Sampler(args.sample)
    with tempfile.TemporaryDirectory(prefix="objecttracker-long-run-") as out:
        writer = None if args.no_write else RunWriter(out, frame_files=True)
        sinks = ([writer.write_frame] if writer else []) + [sampler]
        try:
            summary = pipeline.run(sinks)
        except BaseException:
            if writer:
                writer.abandon()
            raise
        if writer:
            writer.close(summary)
    return summary, sampler.samples, source.loops


def table(samples: list[Sample], verdict: Verdict) -> str:
    lines = ["| frame | time s | RSS MiB | RSS vs reference | FPS (window) | FPS (total) |",
             "|---:|---:|---:|---:|---:|---:|"]
    ref = verdict.reference
    for s in samples:
        rel = "warm-up" if ref is None or s.frame < ref.frame else \
            f"{(s.rss_mib - ref.rss_mib) / ref.rss_mib * 100:+.1f} %"
        lines.append(f"| {s.frame} | {s.seconds:.0f} | {s.rss_mib:.1f} | {rel} "
                     f"| {s.fps_window:.1f} | {s.fps_total:.1f} |")
    return "\n".join(lines)


def plot(samples: list[Sample], verdict: Verdict, warmup: int, path: Path,
         title: str) -> bool:
    """RSS and FPS over frames into ``path``; False when matplotlib is not installed."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    frames = [s.frame for s in samples]
    fig, (ax_rss, ax_fps) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    ax_rss.plot(frames, [s.rss_mib for s in samples], marker=".", color="tab:blue",
                label="RSS")
    for ax in (ax_rss, ax_fps):
        ax.axvline(warmup, color="black", linewidth=0.8, linestyle=":",
                   label="end of warm-up")
        ax.grid(alpha=0.3)
    if verdict.reference is not None:
        ref = verdict.reference.rss_mib
        ax_rss.axhspan(ref * (1 - TOLERANCE), ref * (1 + TOLERANCE), color="tab:green",
                       alpha=0.15, label=f"reference ±{TOLERANCE * 100:.0f} %")
    ax_rss.legend(loc="lower right")
    ax_rss.set_ylabel("RSS (MiB)")
    ax_rss.set_ylim(bottom=0)
    ax_fps.plot(frames, [s.fps_window for s in samples], marker=".", color="tab:orange",
                label=f"per {samples[1].frame - samples[0].frame if len(samples) > 1 else ''}"
                      " frames")
    ax_fps.plot(frames, [s.fps_total for s in samples], color="tab:gray", linestyle="--",
                label="since start")
    ax_fps.set_ylabel("FPS")
    ax_fps.set_ylim(bottom=0)
    ax_fps.set_xlabel("frame")
    ax_fps.legend(loc="lower right")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from objecttracker.core.errors import UserError

    load_before = load_average()
    started = time.monotonic()
    try:
        summary, samples, loops = run(args)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    elapsed = time.monotonic() - started
    verdict = judge(samples, args.warmup)
    output = "none (--no-write)" if args.no_write else \
        "per-frame YAML + results.txt (RunWriter) into a temporary folder"
    print("\n".join([
        "## Long run",
        "",
        f"- command: `{shlex.join(['python', '-m', PROG, *argv])}`",
        f"- machine: {cpu_model()}, {core_count()} cores, {platform.system()} "
        f"{platform.release()}",
        "- versions: " + ", ".join(f"{name} {ver}" for name, ver in versions().items()),
        f"- source: {summary['source']} ({loops} passes), tracker "
        f"{summary['config']['Tracker']['Type']}, interval {args.interval}",
        f"- output: {output}",
        f"- frames: {summary['frames_in']} in, {summary['frames_out']} out, "
        f"{summary['frames_dropped']} dropped, {summary['detections_run']} detections; "
        f"end: {summary['end_reason']}",
        f"- {elapsed:.0f} s wall, {summary['fps_pipeline']:.1f} FPS pipeline; load average "
        f"(1 min) before / after: {load_before} / {load_average()} on {os.cpu_count()} cores",
        "",
        table(samples, verdict),
        "",
        verdict.line(args.warmup),
    ]), flush=True)
    if not args.no_plot and samples:
        path = Path(args.plot)
        title = (f"{Path(args.source).name} looped, {summary['frames_out']} frames, "
                 f"{summary['config']['Tracker']['Type']}, interval {args.interval}, "
                 f"writer {'off' if args.no_write else 'on'}")
        if plot(samples, verdict, args.warmup, path, title):
            print(f"{PROG}: plot written to {path}", file=sys.stderr)
        else:
            print(f"{PROG}: matplotlib is not installed; no plot", file=sys.stderr)
    return EXIT_OK if verdict.held else EXIT_DRIFT


if __name__ == "__main__":
    sys.exit(main())
