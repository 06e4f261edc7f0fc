"""A cheap appearance cue: colour histograms of a box's upper and lower half.

Association by overlap alone cannot tell two people apart where their boxes meet: as
they cross, either track's prediction overlaps either detection.  Their clothes
usually differ, so each detection is described by the hue–saturation histograms of
its upper and lower half (torso and legs, :data:`HUE_BINS` × :data:`SATURATION_BINS`
bins each, the low-saturation pixels in one grey bin per brightness third), computed
on the frame already in memory, on a crop resized to :data:`CROP_SIZE`.  Two
descriptors compare by the Bhattacharyya coefficient of their halves (1: the same
colours), which does not depend on the box's size.

Its cost per box is measured by ``python -m bench.appearance``
(docs/performance.md#appearance-cue-benchappearance): well under the 1 ms a box that the cue may cost.
"""

from __future__ import annotations

import cv2
import numpy as np

from objecttracker.core.types import Box

HUE_BINS = 12
SATURATION_BINS = 3
GREY_BINS = 8  # pixels too grey for their hue to mean anything, by brightness
CROP_SIZE = (16, 32)  # width, height the box is resized to before counting
_MIN_SATURATION = 40  # of 255: below it a pixel is counted as grey
_HUE_SHIFT = 180 // (2 * HUE_BINS)  # red, at both ends of OpenCV's 0..179, is one bin
_HALF_BINS = HUE_BINS * SATURATION_BINS + GREY_BINS
DESCRIPTOR_SIZE = 2 * _HALF_BINS


def describe(frame: np.ndarray, boxes: list[Box]) -> np.ndarray:
    """One descriptor per box (``len(boxes)`` × :data:`DESCRIPTOR_SIZE`, each half
    summing to 1); a box with no pixels in the frame gets zeros (similar to nothing)."""
    out = np.zeros((len(boxes), DESCRIPTOR_SIZE), np.float32)
    height, width = frame.shape[:2]
    for row, (x, y, w, h) in enumerate(boxes):
        x0, y0 = max(int(x), 0), max(int(y), 0)
        x1, y1 = min(int(x + w + 0.5), width), min(int(y + h + 0.5), height)
        if x1 - x0 < 2 or y1 - y0 < 2:
            continue
        crop = cv2.resize(frame[y0:y1, x0:x1], CROP_SIZE, interpolation=cv2.INTER_AREA)
        hsv = cv2.cvtColor(crop, cv2.COLOR_BGR2HSV).reshape(2, -1, 3)  # upper, lower half
        for half in range(2):
            out[row, half * _HALF_BINS:(half + 1) * _HALF_BINS] = _histogram(hsv[half])
    return out


def _histogram(pixels: np.ndarray) -> np.ndarray:
    hue, sat, val = (pixels[:, i].astype(np.int32) for i in range(3))
    coloured = sat >= _MIN_SATURATION
    bins = np.where(
        coloured,
        ((hue + _HUE_SHIFT) % 180 * HUE_BINS // 180) * SATURATION_BINS
        + np.minimum((sat - _MIN_SATURATION) * SATURATION_BINS // (256 - _MIN_SATURATION),
                     SATURATION_BINS - 1),
        HUE_BINS * SATURATION_BINS + val * GREY_BINS // 256)
    counts = np.bincount(bins, minlength=_HALF_BINS).astype(np.float32)
    return counts / counts.sum()


def similarity(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise similarity (``len(a)`` × ``len(b)``, 0..1) of descriptors: the mean over
    both halves of the Bhattacharyya coefficient."""
    a = np.sqrt(np.asarray(a, np.float32).reshape(-1, DESCRIPTOR_SIZE))
    b = np.sqrt(np.asarray(b, np.float32).reshape(-1, DESCRIPTOR_SIZE))
    return np.clip(a @ b.T / 2.0, 0.0, 1.0)
