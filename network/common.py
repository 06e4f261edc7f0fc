"""Pre- and post-processing shared by the ONNX detector decoders, and their base class.

Kept free of any one architecture's constants so each decoder only states its own
choices (canvas placement, pad value, normalisation, how its output rows read) and
reuses the mechanics: letterbox/resize with the inverse mapping
(:class:`InputTransform`), blob building, class filtering and candidate selection,
class-aware NMS, and the conversion to :class:`~objecttracker.network.base.Detection`.
:class:`NetworkDetector` ties them together around an
:class:`~objecttracker.network.backends.InferenceBackend`.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Sequence

import cv2
import numpy as np

from objecttracker.core.types import Detection
from objecttracker.network.backends import BACKENDS
from objecttracker.network.base import Detector

if TYPE_CHECKING:
    from objecttracker.network.backends import InferenceBackend
    from objecttracker.network.layouts import LayoutMatch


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



# -- pre-processing --------------------------------------------------------------------

@dataclass(frozen=True)
class InputTransform:
    """How network-input pixels map back to the frame: ``frame = (p - pad) / scale``.

    A letterbox has one scale on both axes; a plain resize (FastestDet) has two.
    """

    scale_x: float
    scale_y: float
    pad_x: float = 0.0
    pad_y: float = 0.0

    def to_frame(self, boxes: np.ndarray) -> np.ndarray:
        """``(N, 4)`` corner boxes ``(x1, y1, x2, y2)`` in input pixels -> frame pixels."""
        offset = np.array([self.pad_x, self.pad_y, self.pad_x, self.pad_y], dtype=np.float32)
        scale = np.array([self.scale_x, self.scale_y, self.scale_x, self.scale_y],
                         dtype=np.float32)
        return (boxes - offset) / scale


def as_bgr(frame: np.ndarray) -> np.ndarray:
    """A 3-channel view of ``frame``: grey is repeated, BGRA loses its alpha."""
    if frame.ndim == 2:
        return np.repeat(frame[:, :, None], 3, axis=2)
    if frame.shape[2] == 4:
        return frame[:, :, :3]
    return frame


def fit_letterbox(
    frame: np.ndarray,
    hw: tuple[int, int],
    *,
    pad_value: int,
    center: bool,
    interpolation: int = cv2.INTER_LINEAR,
) -> tuple[np.ndarray, InputTransform]:
    """:func:`letterbox` onto an ``hw`` canvas, with its inverse as an :class:`InputTransform`.

    ``interpolation`` matters for matching a model's reference outputs: the NanoDet and
    FastestDet reference pipelines shrink with ``INTER_AREA``, YOLOX's with ``INTER_LINEAR``.
    """
    canvas, r, (pad_x, pad_y) = letterbox(frame, hw, pad_value=pad_value, center=center,
                                          interpolation=interpolation)
    return canvas, InputTransform(r, r, pad_x, pad_y)


def fit_resize(
    frame: np.ndarray, hw: tuple[int, int], *, interpolation: int = cv2.INTER_LINEAR
) -> tuple[np.ndarray, InputTransform]:
    """Stretch ``frame`` to ``hw`` (no aspect ratio kept), with the inverse mapping."""
    height, width = hw
    h, w = frame.shape[:2]
    resized = cv2.resize(frame, (width, height), interpolation=interpolation)
    return resized, InputTransform(width / w, height / h)


def to_blob(
    image: np.ndarray,
    *,
    scale: float = 1.0,
    mean: Sequence[float] | None = None,
    std: Sequence[float] | None = None,
    swap_rb: bool = False,
) -> np.ndarray:
    """HWC uint8 image -> ``1x3xHxW`` float32 blob: ``((x - mean) / std) * scale``.

    ``swap_rb`` turns BGR into RGB (Ultralytics exports); mean/std are per channel in
    the image's (possibly swapped) channel order.
    """
    data = image[:, :, ::-1] if swap_rb else image
    blob = data.astype(np.float32)
    if mean is not None:
        blob -= np.asarray(mean, dtype=np.float32)
    if std is not None:
        blob /= np.asarray(std, dtype=np.float32)
    if scale != 1.0:
        blob *= np.float32(scale)
    return np.ascontiguousarray(blob.transpose(2, 0, 1)[None])


# -- post-processing -------------------------------------------------------------------

def class_mask(class_filter: set[int] | None, num_classes: int) -> np.ndarray | None:
    """Boolean mask over class ids (``None``: keep every class), one fancy-index per frame."""
    if class_filter is None:
        return None
    keep = np.zeros(num_classes, dtype=bool)
    keep[[i for i in class_filter if 0 <= i < num_classes]] = True
    return keep


def select_candidates(
    class_scores: np.ndarray,
    confidence: float,
    keep_class: np.ndarray | None = None,
    objectness: np.ndarray | None = None,
    weights: tuple[float, float] = (1.0, 1.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows worth decoding: ``(row indices, class ids, scores)``.

    Each row's class is its best class score (argmax over all classes, then the class
    filter drops rows whose best class is not kept). The score is
    ``objectness ** weights[0] * class_score ** weights[1]`` (just the class score
    without objectness); rows below ``confidence`` are dropped. Decoders call this
    before decoding boxes so box maths runs only on the few surviving rows.
    """
    class_ids = class_scores.argmax(axis=1)
    scores = class_scores[np.arange(len(class_scores)), class_ids]
    if weights[1] != 1.0:
        scores = np.power(np.clip(scores, 0.0, None), weights[1])
    if objectness is not None:
        obj = objectness if weights[0] == 1.0 else np.power(np.clip(objectness, 0.0, None),
                                                            weights[0])
        scores = obj * scores
    mask = scores >= confidence
    if keep_class is not None:
        mask &= keep_class[class_ids]
    idx = np.flatnonzero(mask)
    return idx, class_ids[idx], scores[idx]


def center_to_corners(boxes: np.ndarray) -> np.ndarray:
    """``(N, 4)`` ``(cx, cy, w, h)`` -> ``(x1, y1, x2, y2)``."""
    half = boxes[:, 2:4] / 2
    return np.concatenate([boxes[:, 0:2] - half, boxes[:, 0:2] + half], axis=1)


def to_detections(
    boxes: np.ndarray,
    scores: np.ndarray,
    class_ids: np.ndarray,
    transform: InputTransform,
    nms_threshold: float,
    labels: Sequence[str],
) -> list[Detection]:
    """Corner boxes in input pixels -> NMS'd :class:`Detection` list in frame pixels, best first."""
    if len(boxes) == 0:
        return []
    corners = transform.to_frame(np.asarray(boxes, dtype=np.float32))
    xywh = np.concatenate([corners[:, 0:2], corners[:, 2:4] - corners[:, 0:2]], axis=1)
    finite = np.flatnonzero(np.isfinite(xywh).all(axis=1) & np.isfinite(scores))
    xywh, scores, class_ids = xywh[finite], np.asarray(scores)[finite], class_ids[finite]
    keep = nms(xywh, scores, class_ids, nms_threshold)
    return [
        Detection(
            box=(float(xywh[k, 0]), float(xywh[k, 1]), float(xywh[k, 2]), float(xywh[k, 3])),
            score=float(scores[k]),
            class_id=int(class_ids[k]),
            label=labels[int(class_ids[k])] if 0 <= class_ids[k] < len(labels)
            else str(int(class_ids[k])),
        )
        for k in keep
    ]


Candidates = tuple[np.ndarray, np.ndarray, np.ndarray]
"""``(boxes (N, 4) x1 y1 x2 y2 in input pixels, scores (N,), class ids (N,))``."""


class NetworkDetector(Detector):
    """Base of the ONNX decoders: preprocess -> backend run -> decode -> NMS.

    A subclass names its output layout (``layout``, a key of
    :data:`objecttracker.network.layouts.LAYOUTS`), its input side for dynamic-input models
    (``default_input_size``), and implements :meth:`preprocess` and :meth:`decode`.
    It is built by :func:`objecttracker.network.registry.create_detector` from an opened backend
    and the :class:`~objecttracker.network.layouts.LayoutMatch` that says which output is which.
    """

    layout: ClassVar[str] = ""
    default_input_size: ClassVar[int] = 640
    backends: ClassVar[tuple[str, ...]] = BACKENDS

    def __init__(
        self,
        backend: InferenceBackend,
        match: LayoutMatch,
        *,
        labels: Sequence[str],
        class_filter: set[int] | None = None,
        confidence: float = 0.3,
        nms: float = 0.45,
    ) -> None:
        self.backend = backend
        self.match = match
        self.model = backend.model
        self.labels = list(labels)
        self.num_classes = len(self.labels)
        self.confidence = float(confidence)
        self.nms_threshold = float(nms)
        self.input_hw = backend.input_hw
        self._keep_class = class_mask(class_filter, self.num_classes)

    @property
    def input_size(self) -> int:
        """The network input side (height; inputs are square unless the model says not)."""
        return self.input_hw[0]

    @abc.abstractmethod
    def preprocess(self, frame: np.ndarray) -> tuple[np.ndarray, InputTransform]:
        """3-channel BGR frame -> ``(1x3xHxW float32 blob, input-to-frame transform)``."""

    @abc.abstractmethod
    def decode(self, outputs: list[np.ndarray]) -> Candidates:
        """The backend's outputs (graph order) -> candidates above the threshold."""

    def select(self, class_scores: np.ndarray, objectness: np.ndarray | None = None,
               weights: tuple[float, float] = (1.0, 1.0)) -> tuple[np.ndarray, ...]:
        """:func:`select_candidates` with this detector's threshold and class filter."""
        return select_candidates(class_scores, self.confidence, self._keep_class,
                                 objectness, weights)

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        """Detect objects in a BGR frame; boxes in the frame's own pixels, best score first."""
        blob, transform = self.preprocess(as_bgr(frame))
        outputs = self.backend.run(blob)
        # A model's raw outputs may be extreme (exp overflows, inf - inf): the rows that
        # turn non-finite are dropped in to_detections, without a RuntimeWarning line.
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            boxes, scores, class_ids = self.decode(outputs)
            return to_detections(boxes, scores, class_ids, transform, self.nms_threshold,
                                 self.labels)

    def close(self) -> None:
        """Release the backend."""
        self.backend.close()
