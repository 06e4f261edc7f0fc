"""Pre- and post-processing shared by the ONNX detector decoders (YOLOX, NanoDet, FastestDet).

Kept free of any one architecture's constants so each decoder only states its own
choices (canvas placement, pad value, normalisation) and reuses the mechanics.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pipeline.errors import UserError

if TYPE_CHECKING:
    import onnxruntime as ort


def letterbox(
    frame: np.ndarray,
    size: int | tuple[int, int],
    *,
    pad_value: int = 114,
    center: bool = False,
    interpolation: int = cv2.INTER_LINEAR,
) -> tuple[np.ndarray, float, tuple[int, int]]:
    """Resize ``frame`` keeping its aspect ratio and pad it onto a fixed canvas.

    ``size`` is the canvas side ``S`` or ``(height, width)``. The scale is
    ``r = min(H/h, W/w)``; the image goes at the top-left corner (YOLOX) or in the
    middle when ``center`` is true. Returns ``(canvas, r, (pad_x, pad_y))`` where a
    canvas point ``p`` maps back to the frame as ``(p - pad) / r``. The canvas keeps
    the frame's dtype and channel count (HWC).
    """
    height, width = (size, size) if isinstance(size, int) else size
    h, w = frame.shape[:2]
    r = min(height / h, width / w)
    new_w, new_h = max(1, int(round(w * r))), max(1, int(round(h * r)))
    # Never upsample past the canvas because of rounding.
    new_w, new_h = min(new_w, width), min(new_h, height)
    resized = frame if (new_w, new_h) == (w, h) else cv2.resize(
        frame, (new_w, new_h), interpolation=interpolation
    )
    canvas = np.full((height, width) + frame.shape[2:], pad_value, dtype=frame.dtype)
    pad_x, pad_y = ((width - new_w) // 2, (height - new_h) // 2) if center else (0, 0)
    canvas[pad_y : pad_y + new_h, pad_x : pad_x + new_w] = resized
    return canvas, r, (pad_x, pad_y)


def nms(
    boxes: np.ndarray,
    scores: np.ndarray,
    class_ids: np.ndarray,
    iou_threshold: float,
    score_threshold: float = 0.0,
) -> np.ndarray:
    """Class-aware non-maximum suppression; returns kept indices, best score first.

    ``boxes`` is ``(N, 4)`` as ``(x, y, w, h)``; boxes of different classes never
    suppress each other (``cv2.dnn.NMSBoxesBatched``). Candidates are expected to be
    pre-filtered by score already, ``score_threshold`` is a second guard.
    """
    if len(boxes) == 0:
        return np.zeros(0, dtype=np.int64)
    keep = cv2.dnn.NMSBoxesBatched(
        np.ascontiguousarray(boxes, dtype=np.float64),
        np.ascontiguousarray(scores, dtype=np.float32),
        np.ascontiguousarray(class_ids, dtype=np.int32),
        float(score_threshold),
        float(iou_threshold),
    )
    keep = np.asarray(keep, dtype=np.int64).reshape(-1)
    # Sort explicitly: the batched variant's order across classes is not guaranteed.
    return keep[np.argsort(-np.asarray(scores)[keep], kind="stable")]


def onnx_session(model: str | Path, threads: int = 0) -> ort.InferenceSession:
    """Open ``model`` with onnxruntime on the CPU provider.

    ``threads`` sets ``intra_op_num_threads`` (0 keeps onnxruntime's default). A file
    onnxruntime cannot load becomes a one-line :class:`UserError` with the short
    reason, because it is almost always a wrong path or a non-ONNX file.
    """
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = int(threads)
    try:
        return ort.InferenceSession(
            str(model), sess_options=options, providers=["CPUExecutionProvider"]
        )
    except Exception as exc:  # onnxruntime raises its own pybind exception types
        raise UserError(f"cannot load model {model}: {_short_reason(exc)}") from None


def _short_reason(exc: BaseException) -> str:
    """The useful tail of an onnxruntime error, on one line."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    # "[ONNXRuntimeError] : 7 : INVALID_PROTOBUF : Load model from X failed:Protobuf parsing failed."
    if "failed:" in text:
        text = text.split("failed:", 1)[1].strip()
    else:
        text = re.sub(r"^\[ONNXRuntimeError\]\s*:\s*\d+\s*:\s*[A-Z_]+\s*:\s*", "", text)
    return text[:200]
