"""Cost of the visual trackers between detections, with 1 and 2 worker threads.

    python -m bench.parallel_trackers [--objects 10] [--frames 100]
                                      [--trackers MOSSE MEDIANFLOW KCF CORRELATION CSRT]
                                      [--source PATH] [--gt PATH]

Loads ``--frames + 2`` real frames into memory (the demo video in the asset cache, or the
TUD-Campus images of ../shared when the video is absent), seeds a
:class:`objecttracker.tracker.multi.MultiObjectTracker` with ``--objects`` detections on the first
frame (the ground-truth boxes of frame 1 from ``gt.txt``; when there are fewer, copies
of them shifted across the image) and times ``MultiObjectTracker.track(frame)`` on each
following frame, once with ``workers=1`` and once with ``workers=2``.  Only ``track``
is timed, from the second frame after seeding on: decoding, seeding and the first
``track`` call (where the visual trackers may be built lazily) are not.  Tracks are never removed (``max_age`` is
longer than the run), so every visual tracker that has not failed is updated on every
frame; the column "followed" says how many were still being followed at the end (a
failed tracker is dropped and the track goes on with its Kalman filter alone, which
costs almost nothing, so a low count there means a cheaper run).

Prints a Markdown report: the machine, the library versions, and one row per tracker
type.  Nothing is asserted: the figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Sequence

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from bench.common import DEFAULT_SOURCE, SHARED  # noqa: E402
from objecttracker.core.types import Detection  # noqa: E402
from objecttracker.core.types import Box
from objecttracker.tracker.multi import MultiObjectTracker  # noqa: E402
from objecttracker.tracker.single import TRACKER_TYPES, create_visual_tracker  # noqa: E402

DEFAULT_VIDEO = DEFAULT_SOURCE
FALLBACK_IMAGES = SHARED / "data" / "mot15" / "TUD-Campus" / "img1"
PETS_GT = SHARED / "data" / "mot15" / "PETS09-S2L1" / "gt" / "gt.txt"
TUD_GT = SHARED / "data" / "mot15" / "TUD-Campus" / "gt" / "gt.txt"
DEFAULT_TRACKERS = ["MOSSE", "MEDIANFLOW", "KCF", "CORRELATION", "CSRT"]
WARMUP_FRAMES = 3
PROG = "bench.parallel_trackers"



def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", type=int, default=10, help="tracked objects (default 10)")
    parser.add_argument("--frames", type=int, default=100,
                        help="frames timed after the seeding frame (default 100)")
    parser.add_argument("--trackers", nargs="+", default=DEFAULT_TRACKERS,
                        help="tracker types (default: %(default)s)")
    parser.add_argument("--source", type=Path, default=None,
                        help="a video file or a folder of images (default: the PETS09 video, "
                             "else TUD-Campus img1)")
    parser.add_argument("--gt", type=Path, default=None,
                        help="MOT gt.txt whose frame-1 boxes seed the objects")
    return parser


def lib_of(kind: str) -> str:
    return next(lib for lib, kinds in TRACKER_TYPES.items() if kind in kinds)


def load_frames(source: Path, count: int) -> list[np.ndarray]:
    """The first ``count`` frames of a video file or an image folder (sorted names)."""
    frames: list[np.ndarray] = []
    if source.is_dir():
        for path in sorted(source.glob("*.jpg"))[:count]:
            image = cv2.imread(str(path))
            if image is not None:
                frames.append(image)
    else:
        capture = cv2.VideoCapture(str(source))
        while len(frames) < count:
            ok, image = capture.read()
            if not ok:
                break
            frames.append(image)
        capture.release()
    return frames


def frame1_boxes(gt: Path) -> list[Box]:
    boxes = []
    for line in gt.read_text().splitlines():
        fields = line.split(",")
        if len(fields) >= 6 and int(float(fields[0])) == 1:
            boxes.append(tuple(float(v) for v in fields[2:6]))
    return boxes  # type: ignore[return-value]


def seed_boxes(base: list[Box], count: int, width: int, height: int) -> list[Box]:
    """``count`` boxes: ``base`` first, then copies of it shifted across the frame."""
    if not base:
        base = [(width / 2 - 20, height / 2 - 50, 40.0, 100.0)]
    boxes: list[Box] = []
    copy = 0
    while len(boxes) < count:
        for x, y, w, h in base:
            if len(boxes) == count:
                break
            # copy 0 is the original; later copies step over a coarse grid, wrapping around
            dx, dy = (copy * 137) % max(width - w, 1), (copy * 89) % max(height - h, 1)
            nx = (x + dx) % max(width - w, 1)
            ny = (y + dy) % max(height - h, 1)
            boxes.append((float(nx), float(ny), float(w), float(h)))
        copy += 1
    return boxes


def time_run(kind: str, workers: int, frames: list[np.ndarray],
             boxes: list[Box]) -> tuple[float, int]:
    """Mean seconds per ``track`` call over ``frames[2:]`` and visual trackers left.

    The first ``track`` call (``frames[1]``) is not timed: the tracker may build its
    visual trackers lazily there, and only their update cost is measured here.
    """
    mot = MultiObjectTracker(lib=lib_of(kind), kind=kind, min_hits=1, max_age=len(frames) + 10,
                             workers=workers)
    try:
        mot.update(frames[0], [Detection(box=b, score=0.9, class_id=0, label="person")
                               for b in boxes])
        mot.track(frames[1])
        elapsed = 0.0
        for frame in frames[2:]:
            start = time.perf_counter()
            mot.track(frame)
            elapsed += time.perf_counter() - start
        followed = mot.followed_visually
    finally:
        mot.close()
    return elapsed / max(len(frames) - 2, 1), followed


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine_info() -> list[str]:
    from objecttracker.pipeline.runner import usable_cores

    total, usable = os.cpu_count() or 0, usable_cores()
    try:
        load = " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        load = "n/a"
    try:
        import dlib
        dlib_version = dlib.__version__
    except ImportError:
        dlib_version = "not installed"
    return [
        f"- CPU: {cpu_model()}",
        f"- cores: {total} logical, {usable} usable by this process",
        f"- load average (1/5/15 min) at start: {load}",
        f"- Python {platform.python_version()}, OpenCV {cv2.__version__} "
        f"(cv2.getNumThreads() = {cv2.getNumThreads()}), dlib {dlib_version}, "
        f"NumPy {np.__version__}",
    ]


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.objects < 1 or args.frames < 1:
        print(f"{PROG}: --objects and --frames must be >= 1", file=sys.stderr)
        return 2
    source = args.source or (DEFAULT_VIDEO if DEFAULT_VIDEO.exists() else FALLBACK_IMAGES)
    gt = args.gt or (PETS_GT if source == DEFAULT_VIDEO else TUD_GT)
    if not source.exists():
        print(f"{PROG}: no frames: {source} is missing", file=sys.stderr)
        return 2
    kinds = [k.upper() for k in args.trackers]
    for kind in kinds:
        try:
            create_visual_tracker(lib_of(kind), kind)
        except StopIteration:
            print(f"{PROG}: unknown tracker {kind}", file=sys.stderr)
            return 2
        except Exception as exc:  # e.g. dlib missing
            print(f"{PROG}: {kind}: {exc}", file=sys.stderr)
            return 2

    frames = load_frames(source, args.frames + 2)
    if len(frames) < 3:
        print(f"{PROG}: could not read frames from {source}", file=sys.stderr)
        return 2
    height, width = frames[0].shape[:2]
    base = frame1_boxes(gt) if gt.exists() else []
    boxes = seed_boxes(base, args.objects, width, height)
    timed = len(frames) - 2

    print("# Visual-tracker cost in MultiObjectTracker.track\n")
    print("\n".join(machine_info()))
    print(f"- frames: {source.name}, {width}x{height}, {timed} timed frames "
          f"(+1 seeding frame, +1 untimed first track frame)")
    print(f"- objects: {len(boxes)} ({min(len(base), len(boxes))} from "
          f"{gt.parent.parent.name if gt.exists() else 'no'} GT frame 1, the rest shifted copies)")
    print(f"- command: python -m {PROG} " + " ".join(argv if argv is not None else sys.argv[1:]))
    print()
    print("| tracker | objects | ms/frame, 1 worker | ms/frame, 2 workers | speed-up "
          "| ms/object/frame (1 worker) | followed at end (1 / 2) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for kind in kinds:
        time_run(kind, 1, frames[:WARMUP_FRAMES + 2], boxes)  # warm-up, not counted
        one, followed1 = time_run(kind, 1, frames, boxes)
        two, followed2 = time_run(kind, 2, frames, boxes)
        print(f"| {kind} | {len(boxes)} | {one * 1e3:.2f} | {two * 1e3:.2f} | "
              f"{one / two:.2f}x | {one * 1e3 / len(boxes):.3f} | "
              f"{followed1} / {followed2} |", flush=True)
        print(f"{PROG}: {kind} done", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
