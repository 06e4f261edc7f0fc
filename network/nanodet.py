"""NanoDet (e.g. ``nanodet_m_320.onnx``), registered as ``"nanodet"``.

Input: BGR, ``(x - mean) / std`` with the ImageNet statistics in BGR order, a
keep-ratio resize (``INTER_AREA``, as the reference pipeline; ``INTER_LINEAR`` moves
scores by up to 0.03) **centred** on a canvas padded with 0. Output: per stride 8/16/32
a class tensor ``[N_s, C]`` (already sigmoid) and a box tensor ``[N_s, 4 * bins]``
of Generalized Focal Loss distributions (bins = ``reg_max + 1``, 8 for NanoDet-m):
softmax over the bins, integral (expected bin index), times the stride gives the
distances left, top, right, bottom from the cell centre ``i * s + 0.5 * (s - 1)``
(as in the source repository). The exported file's output *names* are scrambled, so
:mod:`objecttracker.network.layouts` pairs the tensors by shape and this decoder never looks at
names.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from objecttracker.network.common import (Candidates, InputTransform, NetworkDetector,
                                          fit_letterbox, to_blob)
from objecttracker.network.registry import register

MEAN = (103.53, 116.28, 123.675)
STD = (57.375, 57.12, 58.395)
PAD_VALUE = 0
INTERPOLATION = cv2.INTER_AREA
DEFAULT_INPUT_SIZE = 320


@register("nanodet")
class NanoDetDetector(NetworkDetector):
    """NanoDet: centred letterbox (0), mean/std, GFL integral decode per stride."""

    layout = "nanodet"
    default_input_size = DEFAULT_INPUT_SIZE

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """See :class:`~objecttracker.network.common.NetworkDetector`; builds the cell centres once."""
        super().__init__(*args, **kwargs)
        height, width = self.input_hw
        centers, strides = [], []
        for s in self.match.strides:
            gy, gx = np.meshgrid(np.arange(height // s), np.arange(width // s), indexing="ij")
            centers.append(np.stack([gx.ravel(), gy.ravel()], axis=1) * s + 0.5 * (s - 1))
            strides.append(np.full(gx.size, s))
        self._centers = np.concatenate(centers).astype(np.float32)
        self._strides = np.concatenate(strides).astype(np.float32)
        self._bins = np.arange(self.match.bins, dtype=np.float32)

    def preprocess(self, frame: np.ndarray) -> tuple[np.ndarray, InputTransform]:
        """BGR frame -> (normalised blob of the centred letterbox, its inverse)."""
        canvas, transform = fit_letterbox(frame, self.input_hw, pad_value=PAD_VALUE,
                                          center=True, interpolation=INTERPOLATION)
        return to_blob(canvas, mean=MEAN, std=STD), transform

    def decode(self, outputs: list[np.ndarray]) -> Candidates:
        """Class and GFL box tensors (paired by the layout match) -> candidate boxes."""
        roles = self.match.outputs  # cls8, box8, cls16, box16, cls32, box32
        cls = np.concatenate([outputs[i].reshape(-1, self.num_classes) for i in roles[0::2]])
        box = np.concatenate([outputs[i].reshape(-1, 4 * len(self._bins)) for i in roles[1::2]])
        idx, class_ids, scores = self.select(cls)
        logits = box[idx].reshape(len(idx), 4, len(self._bins))
        logits = np.exp(logits - logits.max(axis=2, keepdims=True))
        distances = (logits / logits.sum(axis=2, keepdims=True)) @ self._bins
        distances *= self._strides[idx, None]  # l, t, r, b in input pixels
        center = self._centers[idx]
        boxes = np.concatenate([center - distances[:, 0:2], center + distances[:, 2:4]], axis=1)
        return boxes, scores, class_ids
