"""What the appearance cue costs: describing boxes and comparing them, per box.

    python -m bench.appearance [--repeat 5]

Describes the ground-truth boxes of every TUD-Campus frame (640×480, about 6 people a
frame, ``../shared/data/mot15/TUD-Campus``) with
:func:`objecttracker.tracker.appearance.describe` and compares each frame's
descriptors with the previous frame's (:func:`~objecttracker.tracker.appearance.similarity`),
as association does, then re-identifies each frame's boxes against the previous frame's
people as lost tracks (:func:`objecttracker.tracker.multi.reidentify`: gating, similarity,
assignment; the worst case, where every person was lost); prints the best of
``--repeat`` passes in ms per box.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Sequence

import cv2
import numpy as np

from bench.common import SHARED, BenchError, positive_int

PROG = "bench.appearance"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=positive_int, default=5)
    args = parser.parse_args(argv)
    from objecttracker.core.types import Detection
    from objecttracker.tracker import appearance
    from objecttracker.tracker.kalman import BoxKalman
    from objecttracker.tracker.multi import _Track, reidentify

    folder = SHARED / "data" / "mot15" / "TUD-Campus"
    try:
        if not folder.is_dir():
            raise BenchError(f"not found: {folder} (the shared data)")
        gt = np.loadtxt(folder / "gt" / "gt.txt", delimiter=",")
        frames = sorted((folder / "img1").glob("*.jpg"))
        images = [cv2.imread(str(path)) for path in frames]
        boxes = [[tuple(row[2:6]) for row in gt[gt[:, 0] == index]]
                 for index in range(1, len(images) + 1)]
    except BenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    count = sum(len(b) for b in boxes)
    detections = [[Detection(box, 0.9, 0, "person") for box in frame_boxes]
                  for frame_boxes in boxes]
    height, width = images[0].shape[:2]
    best_describe = best_compare = best_reid = float("inf")
    for _ in range(args.repeat):
        started = time.perf_counter()
        looks = [appearance.describe(image, frame_boxes)
                 for image, frame_boxes in zip(images, boxes)]
        described = time.perf_counter()
        for before, after in zip(looks, looks[1:]):
            appearance.similarity(before, after)
        compared = time.perf_counter()
        lost = [[_Track(i, d.box, d.score, 0, "person", BoxKalman(d.box), descriptor=look,
                        observed=d.box, frames_since_detection=10)
                 for i, (d, look) in enumerate(zip(dets, frame_looks))]
                for dets, frame_looks in zip(detections, looks)]
        ready = time.perf_counter()
        for tracks, dets, frame_looks in zip(lost, detections[1:], looks[1:]):
            reidentify(tracks, dets, list(frame_looks), 0.8, width, height)
        reidentified = time.perf_counter()
        best_describe = min(best_describe, described - started)
        best_compare = min(best_compare, compared - described)
        best_reid = min(best_reid, reidentified - ready)
    print("| boxes | describe ms/box | compare ms/box | re-identify ms/box | total ms/box |\n"
          "| ---: | ---: | ---: | ---: | ---: |")
    total = best_describe + best_compare + best_reid
    print(f"| {count} | {1000 * best_describe / count:.3f} | {1000 * best_compare / count:.3f} "
          f"| {1000 * best_reid / count:.3f} | {1000 * total / count:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
