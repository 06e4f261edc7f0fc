"""YOLOX (e.g. ``yolox_nano.onnx``), registered as ``"yolox"``.

The exported model takes a ``1x3xHxW`` BGR float image in 0-255 (no mean/std), made
by a keep-ratio resize placed at the top-left of the canvas, filled with 114.
It outputs ``[1, N, 5 + C]`` rows for strides 8, 16 and 32 (each grid row-major, y
then x): ``[dx, dy, log w, log h, obj, C class scores]`` with obj/class already
passed through a sigmoid; ``xy = (d + grid) * stride``, ``wh = exp(.) * stride``,
score = obj * class. Decoding is vectorised over all rows with grids built once.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from objecttracker.network.common import (Candidates, InputTransform, NetworkDetector,
                                          center_to_corners, fit_letterbox, to_blob)
from objecttracker.network.registry import register

STRIDES = (8, 16, 32)
PAD_VALUE = 114
DEFAULT_INPUT_SIZE = 416  # yolox_nano/tiny; used only for dynamic-shape models


def make_grids(
    size: int | tuple[int, int], strides: Sequence[int] = STRIDES
) -> tuple[np.ndarray, np.ndarray]:
    """Per-row grid offsets ``(N, 2)`` (gx, gy) and strides ``(N,)`` for an input.

    ``size`` is the side ``S`` or ``(H, W)``. Row order matches the YOLOX head:
    stride 8 first, each grid row-major (y, then x).
    """
    height, width = (size, size) if isinstance(size, int) else size
    grids, row_strides = [], []
    for stride in strides:
        gy, gx = np.meshgrid(np.arange(height // stride), np.arange(width // stride),
                             indexing="ij")
        grids.append(np.stack([gx.ravel(), gy.ravel()], axis=1))
        row_strides.append(np.full(gx.size, stride))
    return (
        np.concatenate(grids).astype(np.float32),
        np.concatenate(row_strides).astype(np.float32),
    )


@register("yolox")
class YoloxDetector(NetworkDetector):
    """YOLOX: top-left letterbox (114), raw 0-255 BGR, grid decode of ``[1, N, 5+C]``."""

    layout = "yolox"
    default_input_size = DEFAULT_INPUT_SIZE

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """See :class:`~objecttracker.network.common.NetworkDetector`; builds the grids for the input size."""
        super().__init__(*args, **kwargs)
        self._grids, self._strides = make_grids(self.input_hw, self.match.strides or STRIDES)

    def preprocess(self, frame: np.ndarray) -> tuple[np.ndarray, InputTransform]:
        """BGR frame -> (raw 0-255 blob of the top-left letterbox, its inverse)."""
        canvas, transform = fit_letterbox(frame, self.input_hw, pad_value=PAD_VALUE,
                                          center=False)
        return to_blob(canvas), transform

    def decode(self, outputs: list[np.ndarray]) -> Candidates:
        """``[1, N, 5+C]`` rows -> candidate corner boxes in input pixels."""
        out = outputs[self.match.outputs[0]][0]
        idx, class_ids, scores = self.select(out[:, 5:], objectness=out[:, 4])
        sel, stride = out[idx], self._strides[idx, None]
        centers = (sel[:, 0:2] + self._grids[idx]) * stride
        sizes = np.exp(sel[:, 2:4]) * stride
        return center_to_corners(np.concatenate([centers, sizes], axis=1)), scores, class_ids
