"""Third-party YOLO layouts users bring most often: ``"yolov5"`` and ``"yolov8"``.

Both follow the Ultralytics export convention: the frame is converted BGR -> RGB,
scaled to 0-1, and letterboxed **centred** on a canvas padded with 114; boxes come
out as ``(cx, cy, w, h)`` in input pixels (already decoded by the exported graph).

* ``yolov5`` (also YOLOv7 and other anchor-based heads): ``[1, N, 5 + C]`` rows
  ``[cx, cy, w, h, obj, C class scores]``, ``N`` = 3 anchors x cells; score =
  obj * class.
* ``yolov8`` (also YOLOv11 and other anchor-free Ultralytics heads): ``[1, 4 + C, N]``,
  one column per cell ``[cx, cy, w, h, C class scores]`` with no objectness; score =
  class score.
"""

from __future__ import annotations

import numpy as np

from objecttracker.network.common import (Candidates, InputTransform, NetworkDetector,
                                          center_to_corners, fit_letterbox, to_blob)
from objecttracker.network.registry import register

PAD_VALUE = 114
DEFAULT_INPUT_SIZE = 640


class UltralyticsStyleDetector(NetworkDetector):
    """Shared Ultralytics preprocessing: centred letterbox (114), RGB, /255."""

    default_input_size = DEFAULT_INPUT_SIZE

    def preprocess(self, frame: np.ndarray) -> tuple[np.ndarray, InputTransform]:
        """BGR frame -> (RGB 0-1 blob of the centred letterbox, its inverse)."""
        canvas, transform = fit_letterbox(frame, self.input_hw, pad_value=PAD_VALUE,
                                          center=True)
        return to_blob(canvas, scale=1.0 / 255.0, swap_rb=True), transform


@register("yolov5")
class YoloV5Detector(UltralyticsStyleDetector):
    """YOLOv5-style ``[1, N, 5 + C]``: centre boxes in input pixels, objectness x class."""

    layout = "yolov5"

    def decode(self, outputs: list[np.ndarray]) -> Candidates:
        """Rows ``[cx, cy, w, h, obj, C]`` -> candidate corner boxes in input pixels."""
        rows = outputs[self.match.outputs[0]][0]
        idx, class_ids, scores = self.select(rows[:, 5:], objectness=rows[:, 4])
        return center_to_corners(rows[idx, 0:4]), scores, class_ids


@register("yolov8")
class YoloV8Detector(UltralyticsStyleDetector):
    """YOLOv8-style ``[1, 4 + C, N]``: centre boxes in input pixels, class score only."""

    layout = "yolov8"

    def decode(self, outputs: list[np.ndarray]) -> Candidates:
        """Columns ``[cx, cy, w, h, C]`` -> candidate corner boxes in input pixels."""
        rows = outputs[self.match.outputs[0]][0].T
        idx, class_ids, scores = self.select(rows[:, 4:])
        return center_to_corners(rows[idx, 0:4]), scores, class_ids
