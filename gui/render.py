"""Drawing the views' pictures: scale a frame to its view, then draw the overlays on it.

Pure numpy/OpenCV, no Qt.  Every function returns a *new* array: the frame handed in is
never modified (the tracker keeps frames by reference, and the same frame is shown in
several views).  Scaling comes first, so the overlays are drawn on a small copy and the
cost per view does not grow with the source's resolution.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, Iterable, Mapping, Sequence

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


#: Following a track, the Output view shows this many times its box around it ...
FOLLOW_ZOOM = 3.0
#: ... and never less than this part of the frame's width and height.
FOLLOW_MIN_PART = 1 / 3


def follow_window(frame_size: Size, box: Sequence[float]) -> Rect:
    """The part of the frame (``x1, y1, x2, y2``) that keeps ``box`` (x, y, w, h) in its
    centre, :data:`FOLLOW_ZOOM` times its size, with the frame's aspect ratio, inside
    the frame."""
    width, height = frame_size
    x, y, w, h = (float(v) for v in box)
    side_w = min(width, max(width * FOLLOW_MIN_PART, w * FOLLOW_ZOOM, h * FOLLOW_ZOOM
                            * width / height))
    side_h = side_w * height / width
    cx = min(max(x + w / 2, side_w / 2), width - side_w / 2)
    cy = min(max(y + h / 2, side_h / 2), height - side_h / 2)
    x1, y1 = int(round(cx - side_w / 2)), int(round(cy - side_h / 2))
    return x1, y1, min(width, x1 + int(round(side_w))), min(height, y1 + int(round(side_h)))


@lru_cache(maxsize=4096)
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


#: Box line widths with ``highlight``: the followed track's, and every other one's.
HIGHLIGHT_THICKNESS, DIMMED_THICKNESS = 4, 1

Trails = Mapping[int, Sequence[tuple[float, float]]]  # track ID -> points, image pixels


@dataclass(frozen=True)
class TrackStyle:
    """How :func:`draw_tracks` draws: labels (``"7 person"``), with the score
    (``"7 person 0.83"``), and the box line width in pixels."""

    labels: bool = True
    scores: bool = False
    thickness: int = 2


DEFAULT_STYLE = TrackStyle()


def draw_tracks(canvas: np.ndarray, objects: Iterable, scale: float, *,
                highlight: int | None = None, trails: Trails | None = None,
                style: TrackStyle = DEFAULT_STYLE, **changes: Any) -> np.ndarray:
    """Tracked objects (``.id``, ``.box``, ``.label``; ``.score`` with ``scores``) as
    boxes coloured by ID.  ``style``, with ``changes`` to its fields
    (``labels=False``, ``scores=True``, ``thickness=1``), says how.

    ``trails`` (ID -> points in image pixels, oldest first, e.g.
    :meth:`objecttracker.gui.tracks.TrackHistory.trails`) are drawn as lines in the ID's
    colour.  ``highlight`` (an ID) draws that box thick and every other one thin, so a
    followed person stands out.  Every line (trails, then boxes) is drawn before any
    label, so in a crowd no box covers another's label; labels that would cover each
    other are moved apart (the highlighted one keeps its place)."""
    if changes:
        style = replace(style, **changes)
    objects = list(objects)
    if trails:
        _draw_trails(canvas, trails, scale, style.thickness, highlight)
    for obj in objects:
        x, y, w, h = (float(v) * scale for v in obj.box)
        cv2.rectangle(canvas, (int(x), int(y)), (int(x + w), int(y + h)), id_color(obj.id),
                      _box_thickness(obj.id, style.thickness, highlight))
    if style.labels:
        taken: list[Rect] = []
        # The highlighted label first: the others make way for it.
        for obj in sorted(objects, key=lambda o: o.id != highlight):
            text = f"{obj.id} {obj.label} {float(obj.score):.2f}" if style.scores \
                else f"{obj.id} {obj.label}"
            _label(canvas, text, int(float(obj.box[0]) * scale),
                   int(float(obj.box[1]) * scale) - 1, id_color(obj.id), taken)
    return canvas


def _box_thickness(track_id: int, thickness: int, highlight: int | None) -> int:
    if highlight is None:
        return thickness
    return max(HIGHLIGHT_THICKNESS, thickness) if track_id == highlight else DIMMED_THICKNESS


def _draw_trails(canvas: np.ndarray, trails: Trails, scale: float, thickness: int,
                 highlight: int | None) -> None:
    """Each trail as one open polyline (one OpenCV call per track, no Python per pixel);
    thinner than the boxes, except the highlighted track's."""
    for track_id, points in trails.items():
        if len(points) < 2:
            continue
        path = np.rint(np.asarray(points, np.float32) * scale).astype(np.int32)
        width = thickness if track_id == highlight else max(1, thickness // 2)
        cv2.polylines(canvas, [path.reshape(-1, 1, 2)], False, id_color(track_id), width)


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
