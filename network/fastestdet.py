"""FastestDet (e.g. ``fastestdet_352.onnx``), registered as ``"fastestdet"``.

Input: BGR stretched to the input size (no letterbox, ``INTER_AREA`` as in the
reference pipeline: ``INTER_LINEAR`` shifts boxes by ~10 px and adds weak people),
divided by 255. Output
``[1, 5 + C, H/16, W/16]``: per cell ``[obj, tx, ty, tw, th, C class scores]`` with
obj and class scores already in 0-1; score = ``obj ** 0.6 * cls ** 0.4``; the box
centre is ``((j + tanh tx) / W', (i + tanh ty) / H')`` and its size
``(sigmoid tw, sigmoid th)``, all relative to the image (so boxes may reach past its
edges, as in the reference output).
"""

from __future__ import annotations

import cv2
import numpy as np

from objecttracker.network.common import (Candidates, InputTransform, NetworkDetector,
                                          center_to_corners, fit_resize, to_blob)
from objecttracker.network.registry import register

SCORE_WEIGHTS = (0.6, 0.4)  # obj ** 0.6 * cls ** 0.4, as in the source repository
DEFAULT_INPUT_SIZE = 352
INTERPOLATION = cv2.INTER_AREA


@register("fastestdet")
class FastestDetDetector(NetworkDetector):
    """FastestDet: plain resize, /255, one ``[1, 5+C, H', W']`` map decoded per cell."""

    layout = "fastestdet"
    default_input_size = DEFAULT_INPUT_SIZE

    def preprocess(self, frame: np.ndarray) -> tuple[np.ndarray, InputTransform]:
        """BGR frame -> (0-1 blob of the stretched frame, its inverse)."""
        resized, transform = fit_resize(frame, self.input_hw, interpolation=INTERPOLATION)
        return to_blob(resized, scale=1.0 / 255.0), transform

    def decode(self, outputs: list[np.ndarray]) -> Candidates:
        """The ``[1, 5+C, H', W']`` map -> candidate corner boxes in input pixels."""
        out = outputs[self.match.outputs[0]][0]
        channels, grid_h, grid_w = out.shape
        rows = out.reshape(channels, grid_h * grid_w).T  # one row per cell, row-major
        idx, class_ids, scores = self.select(rows[:, 5:], objectness=rows[:, 0],
                                             weights=SCORE_WEIGHTS)
        sel = rows[idx]
        cell_y, cell_x = np.divmod(idx, grid_w)
        height, width = self.input_hw
        cx = (cell_x + np.tanh(sel[:, 1])) / grid_w * width
        cy = (cell_y + np.tanh(sel[:, 2])) / grid_h * height
        w = width / (1.0 + np.exp(-sel[:, 3]))
        h = height / (1.0 + np.exp(-sel[:, 4]))
        return center_to_corners(np.stack([cx, cy, w, h], axis=1)), scores, class_ids
