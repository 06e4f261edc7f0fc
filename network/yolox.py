"""YOLOX (e.g. ``yolox_nano.onnx``) on onnxruntime, registered as ``"yolox"``.

The exported model takes a ``1x3xSxS`` BGR float image in 0-255 (no mean/std), made
by a keep-ratio resize placed at the top-left of an ``S x S`` canvas filled with 114.
It outputs ``[1, N, 5 + C]`` rows for strides 8, 16 and 32 (each grid row-major, y
then x): ``[dx, dy, log w, log h, obj, C class scores]`` with obj/class already
passed through a sigmoid. Decoding is vectorised over all rows with grids built once.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from network.base import Detection, Detector
from network.common import letterbox, nms, onnx_session
from network.registry import register
from pipeline.errors import UserError

STRIDES = (8, 16, 32)
PAD_VALUE = 114
DEFAULT_INPUT_SIZE = 416  # yolox_nano/tiny; used only for dynamic-shape models


def make_grids(size: int, strides: tuple[int, ...] = STRIDES) -> tuple[np.ndarray, np.ndarray]:
    """Per-row grid offsets ``(N, 2)`` (gx, gy) and strides ``(N,)`` for an ``S x S`` input.

    Row order matches the YOLOX head: stride 8 first, each grid row-major (y, then x).
    """
    grids, row_strides = [], []
    for stride in strides:
        n = size // stride
        gy, gx = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        grids.append(np.stack([gx.ravel(), gy.ravel()], axis=1))
        row_strides.append(np.full(n * n, stride))
    return (
        np.concatenate(grids).astype(np.float32),
        np.concatenate(row_strides).astype(np.float32),
    )


@register("yolox")
class YoloxDetector(Detector):
    """YOLOX detector: letterbox, one onnxruntime run, grid decode, class-aware NMS."""

    backends = ("onnxruntime",)

    def __init__(
        self,
        model: str | Path,
        *,
        labels: list[str],
        class_filter: set[int] | None = None,
        confidence: float = 0.3,
        nms: float = 0.45,
        input_size: int | None = None,
        backend: str = "onnxruntime",
        threads: int = 0,
    ) -> None:
        """Load ``model``; see :func:`network.registry.create_detector` for the settings."""
        if backend != "onnxruntime":
            raise UserError(f"backend '{backend}' is not supported by yolox; valid: onnxruntime")
        self.model = Path(model)
        self.labels = list(labels)
        self.confidence = float(confidence)
        self.nms_threshold = float(nms)
        self._session = onnx_session(self.model, threads)

        inp = self._session.get_inputs()[0]
        self._input_name = inp.name
        self.input_size = self._input_side(inp.shape, input_size)
        self._grids, self._strides = make_grids(self.input_size)

        num_classes = len(self.labels)
        out_shape = self._session.get_outputs()[0].shape
        rows, width = (out_shape[-2], out_shape[-1]) if len(out_shape) == 3 else (None, None)
        if (
            len(out_shape) != 3
            or (isinstance(width, int) and width != 5 + num_classes)
            or (isinstance(rows, int) and rows != len(self._strides))
        ):
            raise UserError(
                f"model {self.model} does not look like YOLOX with {num_classes} classes: "
                f"output shape {out_shape}, expected [1, {len(self._strides)}, {5 + num_classes}]"
            )

        # Boolean mask over class ids, so filtering is one fancy-index per frame.
        self._keep_class: np.ndarray | None = None
        if class_filter is not None:
            self._keep_class = np.zeros(num_classes, dtype=bool)
            self._keep_class[[i for i in class_filter if 0 <= i < num_classes]] = True

    def _input_side(self, shape: list, override: int | None) -> int:
        """The square input side ``S``: the model's own, or ``override`` when dynamic."""
        if len(shape) != 4:
            raise UserError(f"model {self.model} has input shape {shape}, expected 1x3xSxS")
        h, w = shape[2], shape[3]
        if isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0:
            if h != w:
                raise UserError(f"model {self.model} has non-square input {h}x{w}")
            return h
        side = override or DEFAULT_INPUT_SIZE
        if side % max(STRIDES):
            raise UserError(f"input size must be a multiple of {max(STRIDES)}, got {side}")
        return side

    def preprocess(self, frame: np.ndarray) -> tuple[np.ndarray, float]:
        """BGR uint8 frame -> ``(1x3xSxS float32 blob, scale r)``."""
        if frame.ndim == 2:
            frame = np.repeat(frame[:, :, None], 3, axis=2)
        elif frame.shape[2] == 4:
            frame = frame[:, :, :3]
        canvas, r, _ = letterbox(frame, self.input_size, pad_value=PAD_VALUE)
        blob = canvas.transpose(2, 0, 1)[None].astype(np.float32)  # HWC -> 1xCHW, copies
        return blob, r

    def decode(self, out: np.ndarray, r: float) -> list[Detection]:
        """Raw ``(N, 5 + C)`` head output and letterbox scale -> detections, best first."""
        class_scores = out[:, 5:]
        class_ids = class_scores.argmax(axis=1)
        scores = out[:, 4] * class_scores[np.arange(len(out)), class_ids]
        mask = scores >= self.confidence
        if self._keep_class is not None:
            mask &= self._keep_class[class_ids]
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return []

        sel, stride, grid = out[idx], self._strides[idx, None], self._grids[idx]
        centers = (sel[:, 0:2] + grid) * stride
        sizes = np.exp(sel[:, 2:4]) * stride
        boxes = np.concatenate([centers - sizes / 2, sizes], axis=1) / r  # x, y, w, h
        scores, class_ids = scores[idx], class_ids[idx]

        keep = nms(boxes, scores, class_ids, self.nms_threshold)
        return [
            Detection(
                box=(float(boxes[k, 0]), float(boxes[k, 1]), float(boxes[k, 2]), float(boxes[k, 3])),
                score=float(scores[k]),
                class_id=int(class_ids[k]),
                label=self.labels[int(class_ids[k])],
            )
            for k in keep
        ]

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        """Detect objects in a BGR frame; boxes in the frame's own pixels, best score first."""
        blob, r = self.preprocess(frame)
        out = self._session.run(None, {self._input_name: blob})[0]
        return self.decode(out[0], r)

    def close(self) -> None:
        """Drop the onnxruntime session (it frees its memory and threads when collected)."""
        self._session = None  # type: ignore[assignment]
