"""Public detections from a MOTChallenge ``det/det.txt``, registered as ``"detections-file"``.

MOTChallenge compares trackers on the same *public* detections; this detector replays
them so objecttracker's trackers can be compared that way too::

    Network:
      Architecture: detections-file
      Model: ../shared/data/mot15/TUD-Campus/det/det.txt
      Confidence: 0.5      # rows with a lower score are dropped
      Nms: 1.0             # 1: keep the rows as published; < 1: NMS at that IoU

Each row is ``frame, id, x, y, w, h, score, ...`` (frame 1-based, box in pixels,
top-left corner and size; ``id`` is -1 and the trailing world coordinates are
ignored).  MOT public detections are pedestrians, so every detection is ``person``
(the index of ``person`` in the configured label set, 0 for COCO).

The file is read once at construction: rows are filtered by score, optionally
suppressed by NMS, and grouped by frame, so :meth:`detect` is a dictionary look-up by
the frame index the pipeline passes (the frame image itself is not looked at).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from objecttracker.core.errors import UserError
from objecttracker.core.types import Detection
from objecttracker.network.base import Detector
from objecttracker.network.common import nms as nms_indices
from objecttracker.network.registry import register

NAME = "detections-file"
LABEL = "person"
MIN_COLUMNS = 7  # frame, id, x, y, w, h, score


def read_mot_detections(path: str | Path) -> np.ndarray:
    """Rows of a MOT ``det.txt`` as a float ``(N, >=7)`` array; an empty file gives ``(0, 7)``.

    Every problem (missing file, not text, a short or non-numeric row, a frame number
    below 1, a negative size) is one :class:`UserError` line naming the file and row.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise UserError(f"detections file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UserError(f"detections file {path} is not a text file (expected MOT det.txt "
                        "rows 'frame,id,x,y,w,h,score')") from None
    except OSError as exc:
        raise UserError(f"cannot read detections file {path}: {exc.strerror}") from None

    rows: list[list[float]] = []
    width = None
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.replace(";", ",").split(",")]
        if len(fields) == 1:  # some tools write whitespace-separated rows
            fields = line.split()
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise UserError(f"{path}:{number}: not a MOT detection row (expected numbers "
                            f"'frame,id,x,y,w,h,score,...'): {line[:80]!r}") from None
        if len(values) < MIN_COLUMNS:
            raise UserError(f"{path}:{number}: {len(values)} columns, a MOT detection row "
                            f"has at least {MIN_COLUMNS} (frame,id,x,y,w,h,score)")
        if not all(np.isfinite(values[:MIN_COLUMNS])):
            raise UserError(f"{path}:{number}: non-finite value in {line[:80]!r}")
        if values[0] < 1 or values[0] != int(values[0]):
            raise UserError(f"{path}:{number}: frame number must be an integer >= 1, "
                            f"got {fields[0]!r}")
        if values[4] < 0 or values[5] < 0:
            raise UserError(f"{path}:{number}: negative box size {fields[4]}x{fields[5]}")
        width = len(values) if width is None else min(width, len(values))
        rows.append(values)
    if not rows:
        return np.zeros((0, MIN_COLUMNS))
    return np.array([r[:width] for r in rows], dtype=np.float64)


@register(NAME)
class DetectionsFileDetector(Detector):
    """Replays a MOTChallenge detection file frame by frame (see the module docstring)."""

    # No inference happens: any backend the configuration names is accepted.
    backends = ("onnxruntime", "opencv")

    def __init__(
        self,
        model: str | Path,
        *,
        labels: list[str] | None = None,
        class_filter: set[int] | None = None,
        confidence: float = 0.0,
        nms: float = 1.0,
    ) -> None:
        """Read ``model`` (the det.txt path); see :func:`objecttracker.network.registry.create_detector`
        (the input size and backend settings do not apply)."""
        self.path = Path(model).expanduser()
        self.confidence = float(confidence)
        self.nms_threshold = float(nms)
        lowered = [label.strip().lower() for label in (labels or [])]
        self.class_id = lowered.index(LABEL) if LABEL in lowered else 0
        if class_filter is not None and self.class_id not in class_filter:
            names = ", ".join(sorted(labels[i] for i in class_filter if 0 <= i < len(labels)))
            raise UserError(f"{NAME} gives only '{LABEL}' detections (MOT public detections "
                            f"are pedestrians); Network.Classes [{names}] would drop all of "
                            f"them: use [{LABEL}] or []")

        data = read_mot_detections(self.path)
        data = data[data[:, 6] >= self.confidence]
        self.rows_kept = 0
        self._frames: dict[int, list[Detection]] = {}
        for frame in np.unique(data[:, 0]).astype(int):
            rows = data[data[:, 0] == frame]
            boxes, scores = rows[:, 2:6], rows[:, 6]
            if self.nms_threshold < 1.0:
                keep = nms_indices(boxes, scores, np.zeros(len(rows), dtype=np.int32),
                                   self.nms_threshold)
            else:
                keep = np.argsort(-scores, kind="stable")
            self._frames[int(frame)] = [
                Detection(box=(float(boxes[k, 0]), float(boxes[k, 1]), float(boxes[k, 2]),
                               float(boxes[k, 3])),
                          score=float(scores[k]), class_id=self.class_id, label=LABEL)
                for k in keep
            ]
            self.rows_kept += len(keep)
        self.last_frame = max(self._frames, default=0)

    @property
    def frames(self) -> list[int]:
        """Frame numbers that have at least one detection kept, ascending."""
        return sorted(self._frames)

    def detect(self, frame: np.ndarray | None, frame_index: int | None = None) -> list[Detection]:
        """The detections of frame ``frame_index`` (1-based), best score first.

        ``frame`` is not looked at. A frame with no rows gives an empty list.
        """
        if frame_index is None:
            raise UserError(f"{NAME} looks detections up by frame number: call "
                            "detect(frame, frame_index) with the 1-based index the pipeline "
                            "passes")
        return list(self._frames.get(int(frame_index), ()))
