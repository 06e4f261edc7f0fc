"""Drawing the views' pictures: scale a frame to its view, then draw the overlays on it.

Pure numpy/OpenCV, no Qt.  Every function returns a *new* array: the frame handed in is
never modified (the tracker keeps frames by reference, and the same frame is shown in
several views).  Scaling comes first, so the overlays are drawn on a small copy and the
cost per view does not grow with the source's resolution.
"""

from __future__ import annotations

import colorsys
from functools import lru_cache
from typing import Iterable, Sequence

import cv2
import numpy as np

Size = tuple[int, int]  # width, height

FONT = cv2.FONT_HERSHEY_SIMPLEX
DETECTION_COLOR = (0, 200, 255)  # BGR: amber, for raw network detections
TEXT_COLOR = (255, 255, 255)


@lru_cache(maxsize=4096)
def text_size(text: str, scale: float) -> tuple[tuple[int, int], int]:
    """``cv2.getTextSize`` of a label, remembered: the same IDs and captions come back
    every frame."""
    return cv2.getTextSize(text, FONT, scale, 1)


def fit(frame_size: Size, box: Size) -> Size:
    """The largest size with ``frame_size``'s aspect ratio that fits in ``box``."""
    fw, fh = frame_size
    bw, bh = max(1, box[0]), max(1, box[1])
    scale = min(bw / fw, bh / fh)
    return max(1, int(fw * scale)), max(1, int(fh * scale))


def id_color(track_id: int) -> tuple[int, int, int]:
    """A stable, well-separated BGR colour per track ID (golden-ratio hues)."""
    hue = (track_id * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(hue, 0.85, 1.0)
    return int(b * 255), int(g * 255), int(r * 255)


def scaled(image: np.ndarray, size: Size) -> np.ndarray:
    """A contiguous copy of ``image`` resized to ``size`` (width, height)."""
    if (image.shape[1], image.shape[0]) == tuple(size):
        return np.ascontiguousarray(image).copy()
    return cv2.resize(image, tuple(size), interpolation=cv2.INTER_LINEAR)


Rect = tuple[int, int, int, int]  # x1, y1, x2, y2


def _overlaps(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _label(canvas: np.ndarray, text: str, x: int, y: int, color: Sequence[int],
           taken: list[Rect] | None = None) -> Rect:
    """``text`` on a filled box of ``color`` whose bottom-left corner is at (x, y).

    With ``taken`` (the label boxes drawn so far), a label that would cover one is moved
    down a line at a time (into its own box), so close people keep readable IDs; its
    box is added to ``taken``."""
    (tw, th), base = text_size(text, 0.42)
    h, w = canvas.shape[:2]
    x = min(max(0, x), max(0, w - tw - 4))
    y = min(max(th + base + 2, y), h)
    step = th + base + 2
    rect = (x, y - step, x + tw + 4, y)
    if taken is not None:
        for _ in range(8):  # at most a few lines: beyond that, overlap is the lesser evil
            if not any(_overlaps(rect, other) for other in taken) or rect[3] + step > h:
                break
            rect = (rect[0], rect[1] + step, rect[2], rect[3] + step)
        taken.append(rect)
    cv2.rectangle(canvas, rect[:2], rect[2:], tuple(color), -1)
    cv2.putText(canvas, text, (rect[0] + 2, rect[3] - base), FONT, 0.42, (0, 0, 0), 1,
                cv2.LINE_AA)
    return rect


def draw_tracks(canvas: np.ndarray, objects: Iterable, scale: float, *,
                labels: bool = True, thickness: int = 2) -> np.ndarray:
    """Tracked objects (``.id``, ``.box``, ``.label``) as boxes coloured by ID; labels
    that would cover each other are moved apart."""
    taken: list[Rect] = []
    for obj in objects:
        x, y, w, h = (float(v) * scale for v in obj.box)
        color = id_color(obj.id)
        cv2.rectangle(canvas, (int(x), int(y)), (int(x + w), int(y + h)), color, thickness)
        if labels:
            _label(canvas, f"{obj.id} {obj.label}", int(x), int(y) - 1, color, taken)
    return canvas


def draw_detections(canvas: np.ndarray, detections: Iterable, scale: float) -> np.ndarray:
    """Raw detections (``.box``, ``.score``) in one colour, with their scores."""
    for det in detections:
        x, y, w, h = (float(v) * scale for v in det.box)
        cv2.rectangle(canvas, (int(x), int(y)), (int(x + w), int(y + h)), DETECTION_COLOR, 2)
        _label(canvas, f"{det.score:.2f}", int(x), int(y) - 1, DETECTION_COLOR)
    return canvas


def draw_caption(canvas: np.ndarray, text: str) -> np.ndarray:
    """A caption in the top-left corner, white on translucent black."""
    (tw, th), base = text_size(text, 0.5)
    x1, y1 = min(canvas.shape[1], tw + 10), min(canvas.shape[0], th + base + 8)
    region = canvas[:y1, :x1]
    cv2.convertScaleAbs(region, dst=region, alpha=0.4)  # darkened in place, in C++
    cv2.putText(canvas, text, (5, th + 4), FONT, 0.5, TEXT_COLOR, 1, cv2.LINE_AA)
    return canvas
