"""Many sources: wall time of ``objecttracker batch`` with 1 and 2 local workers.

    python -m bench.batch [--sources 8] [--frames 100] [--workers 1,2]

Cuts ``--sources`` clips of ``--frames`` frames from the demo video (PETS09-S2L1,
768x576, consecutive segments) into a temporary folder, then runs the batch command's
own code (:func:`objecttracker.pipeline.batch.run_batch`: spawned pool, one headless run per clip,
output written) once per worker count with interval 4 and MOSSE, the default
``Network.Threads`` (cores / workers).  Printed: wall time, speed-up against one worker,
frames per second over the whole batch, the CPU time of the driver and its workers
(``getrusage``) and the cores it kept busy on average (CPU / wall: one worker that
already keeps nearly every core busy leaves little for a second one), and whether
every clip's ``results.txt`` is
byte-identical across worker counts and to a single run of the clip
(:func:`objecttracker.pipeline.headless.run_headless`).  Needs the set-up assets.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path
from typing import Sequence

import cv2

from bench.common import DEFAULT_SOURCE
from objecttracker.pipeline.batch import expand_sources, run_batch
from objecttracker.pipeline.config import load_config
from objecttracker.pipeline.headless import run_headless

DEMO = DEFAULT_SOURCE
SETTINGS = {"Tracker.Scheduler": "interval", "Tracker.Interval": 4, "Tracker.Type": "MOSSE"}


def cut_clips(folder: Path, sources: int, frames: int) -> list[Path]:
    """``sources`` consecutive ``frames``-frame MJPEG clips of the demo video."""
    capture = cv2.VideoCapture(str(DEMO))
    size = (int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    clips = []
    for index in range(sources):
        path = folder / f"clip{index + 1:02d}.avi"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 7, size)
        for _ in range(frames):
            ok, frame = capture.read()
            if not ok:  # the video is shorter than asked: start it again
                capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                ok, frame = capture.read()
            writer.write(frame)
        writer.release()
        clips.append(path)
    capture.release()
    return clips


def cpu_seconds() -> float:
    """CPU time of this process and of its finished children (the pool's workers)."""
    return sum(usage.ru_utime + usage.ru_stime for usage in (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN)))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.batch",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--sources", type=int, default=8)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--workers", default="1,2", help="worker counts, comma-separated")
    args = parser.parse_args(argv)
    counts = [int(n) for n in args.workers.split(",")]
    config = load_config(None).with_overrides(SETTINGS)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        clips = cut_clips(root, args.sources, args.frames)
        sources = expand_sources([str(root)])
        outputs: dict[int, dict[str, str]] = {}
        rows = []
        for workers in counts:
            out = root / f"out-w{workers}"
            started, cpu = time.monotonic(), cpu_seconds()
            outcome = run_batch(sources, config, out, workers=workers, progress=False)
            seconds, cpu = time.monotonic() - started, cpu_seconds() - cpu
            assert outcome.status == 0, [r.line for r in outcome.results]
            outputs[workers] = {s.name: (out / s.name / "results.txt").read_text()
                                for s in sources}
            frames = sum(r.frames_out for r in outcome.results)
            rows.append((workers, seconds, frames, cpu))
        single = run_headless(config.with_overrides(
            {"Source.Path": str(clips[0]), "Logger.Path": str(root / "single")}),
            progress=False)
        assert single.status == 0, single.line
        same_across = all(outputs[n] == outputs[counts[0]] for n in counts)
        same_single = (root / "single" / "results.txt").read_text() == \
            outputs[counts[0]][sources[0].name]
    base = rows[0][1]
    print(f"{args.sources} clips of {args.frames} frames (PETS09-S2L1 768x576), interval 4, "
          "MOSSE, YOLOX-nano 416, output written")
    print("| workers | wall s | × one worker | FPS (all frames / wall) | CPU s | cores busy |")
    print("|---:|---:|---:|---:|---:|---:|")
    for workers, seconds, frames, cpu in rows:
        print(f"| {workers} | {seconds:.2f} | {seconds / base:.2f} | {frames / seconds:.1f} "
              f"| {cpu:.1f} | {cpu / seconds:.2f} |")
    print(f"results.txt identical across worker counts: {same_across}; "
          f"identical to a single run: {same_single}")
    return 0 if same_across and same_single else 1


if __name__ == "__main__":
    raise SystemExit(main())
