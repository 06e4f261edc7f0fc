"""Box geometry shared by association, tests and evaluation (boxes are ``x, y, w, h``)."""

from __future__ import annotations

import numpy as np


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of boxes ``a`` (N×4) and ``b`` (M×4), both ``[x, y, w, h]``; N×M.

    Boxes of zero area, and boxes with a non-finite or overflowing value, have IoU 0
    with everything (never NaN, and no RuntimeWarning).
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        ax2, ay2 = a[:, 0] + a[:, 2], a[:, 1] + a[:, 3]
        bx2, by2 = b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
        iw = np.minimum(ax2[:, None], bx2[None, :]) - np.maximum(a[:, None, 0], b[None, :, 0])
        ih = np.minimum(ay2[:, None], by2[None, :]) - np.maximum(a[:, None, 1], b[None, :, 1])
        inter = np.clip(iw, 0, None) * np.clip(ih, 0, None)
        union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None, :] - inter
        ratio = np.where(union > 0, inter / union, 0.0)
    return np.where(np.isfinite(ratio), ratio, 0.0)


def buffered(boxes: np.ndarray, buffer: float) -> np.ndarray:
    """``[x, y, w, h]`` boxes grown by ``buffer`` times their size on every side.

    Matching on the IoU of buffered boxes (C-BIoU, Yang et al., WACV 2023) pairs a
    prediction with a detection that moved further than its own size would overlap,
    as happens when detections are frames apart; the centres and the size ratio are
    unchanged.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if buffer == 0:
        return boxes
    with np.errstate(over="ignore", invalid="ignore"):  # extreme boxes: inf, IoU 0
        return np.concatenate([boxes[:, :2] - buffer * boxes[:, 2:],
                               boxes[:, 2:] * (1.0 + 2.0 * buffer)], axis=1)


def iou(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    """IoU of two ``[x, y, w, h]`` boxes."""
    return float(iou_matrix(np.asarray(a), np.asarray(b))[0, 0])
