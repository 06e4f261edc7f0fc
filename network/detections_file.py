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

import io
import warnings
from pathlib import Path

import numpy as np

from objecttracker.core.errors import UserError, shown
from objecttracker.core.types import Detection
from objecttracker.network.base import Detector
from objecttracker.network.common import nms as nms_indices
from objecttracker.network.registry import register

NAME = "detections-file"
LABEL = "person"
MIN_COLUMNS = 7  # frame, id, x, y, w, h, score


def read_mot_detections(path: str | Path, what: str = "detections file") -> np.ndarray:
    """Rows of a MOTChallenge text file (``det.txt``, ``gt.txt``, results: ``what`` names
    it in errors) as a float ``(N, >=7)`` array; an empty file gives ``(0, 7)``.

    Every problem (missing file, not text, a short or non-numeric row, a value that is
    not finite, a frame number that is not an integer >= 1, an id that is not an
    integer, a negative size) is one
    :class:`UserError` line naming the file and row.  A well-formed file is read and
    checked in one vectorised pass; only a bad one is walked row by row for the message.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise UserError(f"{what} not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{what} {path} is not a text file (expected MOTChallenge rows "
                        "'frame,id,x,y,w,h,score,...')") from None
    except OSError as exc:
        raise UserError(f"cannot read {what} {path}: {exc.strerror}") from None
    rows = _well_formed(text)
    return rows if rows is not None else _rows_checked(text, path, what)


def _well_formed(text: str) -> np.ndarray | None:
    """All rows at once when the file is plain comma-separated and every row is valid;
    ``None`` sends it to :func:`_rows_checked`, which finds and names what is wrong."""
    if not text.strip():
        return np.zeros((0, MIN_COLUMNS))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = np.loadtxt(io.StringIO(text), delimiter=",", comments="#", ndmin=2)
    except ValueError:
        return None
    if data.shape[1] < MIN_COLUMNS:
        return None
    frames, ids = data[:, 0], data[:, 1]
    valid = (np.isfinite(data).all() and (frames >= 1).all()
             and (frames == np.floor(frames)).all() and (ids == np.floor(ids)).all()
             and (data[:, 4:6] >= 0).all())
    return data if valid else None


def _rows_checked(text: str, path: Path, what: str) -> np.ndarray:
    rows: list[list[float]] = []
    width = None
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{what} {path}:{number}"
        fields = [f.strip() for f in line.replace(";", ",").split(",")]
        if len(fields) == 1:  # some tools write whitespace-separated rows
            fields = line.split()
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise UserError(f"{where}: not a MOT row (expected numbers "
                            f"'frame,id,x,y,w,h,score,...'): {shown(line)}") from None
        if len(values) < MIN_COLUMNS:
            raise UserError(f"{where}: {len(values)} columns, a MOT row "
                            f"has at least {MIN_COLUMNS} (frame,id,x,y,w,h,score)")
        if not all(np.isfinite(values)):
            raise UserError(f"{where}: non-finite value in {shown(line)}")
        if values[0] < 1 or values[0] != int(values[0]):
            raise UserError(f"{where}: frame number must be an integer >= 1, "
                            f"got {shown(fields[0])}")
        if values[1] != int(values[1]):
            raise UserError(f"{where}: the id must be an integer, got {shown(fields[1])}")
        if values[4] < 0 or values[5] < 0:
            raise UserError(f"{where}: negative box size {shown(fields[4])}x"
                            f"{shown(fields[5])}")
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
