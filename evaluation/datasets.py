"""MOTChallenge datasets: find the sequences, read their ground truth, filter as the devkit.

Layouts found by :func:`find_sequences` (``DATA`` is what ``--data`` names):

* ``DATA/SEQ/seqinfo.ini`` — sequence folders directly inside (``../shared/data/mot15``);
* ``DATA/train/SEQ/seqinfo.ini`` — an unpacked MOTChallenge zip (``MOT17/train/...``);
* ``DATA/seqinfo.ini`` — ``DATA`` is itself one sequence.

Each sequence's frames are, in this order: a per-sequence override (``--source
SEQ=PATH``), its ``imDir`` folder (``img1/``), a video beside ``seqinfo.ini``, or
``VIDEO_DIR/SEQ.{avi,mp4,mkv,mov}`` (``--video-dir``, for read-only datasets such as
``../shared/data/mot15/PETS09-S2L1``, whose frames are a video kept elsewhere).

Ground truth conventions (``gt/gt.txt``):

* **MOT15**: ``frame, id, x, y, w, h, conf, wx, wy, wz``; every row is a pedestrian.
  Rows with ``conf`` 0 are ignored (as TrackEval does; PETS09-S2L1 has 174), for
  tracking scores and detection AP alike (:func:`scored_rows`).
* **MOT16/17/20**: ``frame, id, x, y, w, h, conf, class, visibility``. As the official
  devkit (and TrackEval's ``MotChallenge2DBox``): only class 1 (pedestrian) with
  ``conf`` != 0 is scored; in each frame the hypotheses are matched (Hungarian, IoU >=
  0.5) to *all* GT boxes, and those matched to a distractor — 2 person on vehicle,
  7 static person, 8 distractor, 12 reflection (MOT20 also 6 non-motorized vehicle) —
  are removed before scoring, so they are neither counted nor penalised.

The benchmark is told by the sequence name (``MOT16-``/``MOT17-``/``MOT20-``), else by
the GT file (9 columns: MOT16+ style, else MOT15), or forced with ``benchmark=``.
Frames are dictionaries ``{frame: (N, 6) array [id, x, y, w, h, score]}``.
"""

from __future__ import annotations

import configparser
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from objecttracker.camera.sources import VIDEO_EXTENSIONS
from objecttracker.core.assets import resolve_asset
from objecttracker.core.errors import UserError
from objecttracker.tracker.geometry import iou_matrix

Frames = dict[int, np.ndarray]

BENCHMARKS = ("MOT15", "MOT16", "MOT17", "MOT20")
PEDESTRIAN = 1
#: MOT16/17 classes that are neither counted nor penalised (devkit, TrackEval).
DISTRACTORS = {2: "person_on_vehicle", 7: "static_person", 8: "distractor", 12: "reflection"}
#: MOT20 adds the non-motorized vehicle.
DISTRACTORS_MOT20 = {**DISTRACTORS, 6: "non_mot_vehicle"}
_EPS = np.finfo(float).eps
_MOT17_VARIANT = re.compile(r"^(MOT17-\d+)-(DPM|FRCNN|SDP)$")


@dataclass(frozen=True)
class Sequence:
    """One MOTChallenge sequence as described by its ``seqinfo.ini``."""

    name: str
    folder: Path
    fps: float
    length: int | None
    size: tuple[int, int] | None
    gt_path: Path | None
    source: Path | None  # frames for the pipeline (None: not found; --results only)
    benchmark: str

    def require_source(self) -> Path:
        if self.source is None:
            raise UserError(  # the remedy before the path, which may be long
                f"sequence {self.name}: no frames found: pass --video-dir DIR holding "
                f"{self.name}.avi or --source {self.name}=PATH, or place img1/ or a video "
                f"beside {self.folder}/seqinfo.ini")
        return self.source

    def require_gt(self) -> Path:
        if self.gt_path is None:
            raise UserError(f"sequence {self.name}: no ground truth {self.folder}/gt/gt.txt")
        return self.gt_path


def read_seqinfo(folder: Path) -> dict[str, str]:
    ini = folder / "seqinfo.ini"
    parser = configparser.ConfigParser(interpolation=None)
    try:
        with ini.open(encoding="utf-8") as handle:
            parser.read_file(handle)
    except (OSError, configparser.Error, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read {ini}: {' '.join(str(exc).split())}") from None
    if not parser.has_section("Sequence"):
        raise UserError(f"malformed {ini}: no [Sequence] section")
    return dict(parser["Sequence"])


def _int_or_none(raw: str | None) -> int | None:
    try:
        return int(raw) if raw is not None and raw.strip() else None
    except ValueError:
        return None


def guess_benchmark(name: str, gt_path: Path | None) -> str:
    """MOT16/17/20 from the sequence name, else from the GT's column count."""
    for bench in ("MOT16", "MOT17", "MOT20"):
        if name.upper().startswith(bench + "-"):
            return bench
    if gt_path is not None and gt_path.is_file():
        try:  # a peek only: an unreadable or binary file is load_gt's to report
            with gt_path.open(encoding="utf-8", errors="replace") as handle:
                first = next((line for line in handle if line.strip()), "")
        except OSError:
            first = ""
        if len(first.split(",")) == 9:
            return "MOT17"
    return "MOT15"


def _frames_source(folder: Path, info: dict[str, str], name: str,
                   video_dir: Path | None) -> Path | None:
    im_dir = folder / (info.get("imdir") or "img1").strip()
    if im_dir.is_dir():
        return folder  # camera.sources opens a MOT folder itself (imDir, frameRate)
    if any(p.suffix.lower() in VIDEO_EXTENSIONS for p in folder.iterdir() if p.is_file()):
        return folder  # a video beside seqinfo.ini: camera.sources finds it too
    if video_dir is not None:
        for ext in sorted(VIDEO_EXTENSIONS):
            for candidate in (video_dir / f"{name}{ext}", video_dir / name / f"{name}{ext}"):
                if candidate.is_file():
                    return candidate
    return None


def load_sequence(folder: Path, *, video_dir: Path | None = None,
                  source: Path | None = None, benchmark: str | None = None) -> Sequence:
    """The sequence in ``folder`` (which holds ``seqinfo.ini``)."""
    folder = Path(folder)
    info = read_seqinfo(folder)
    name = (info.get("name") or folder.name).strip()
    try:
        fps = float(info.get("framerate", ""))
    except ValueError:
        fps = 0.0
    if not fps > 0:
        raise UserError(f"malformed {folder / 'seqinfo.ini'}: frameRate must be positive")
    width, height = _int_or_none(info.get("imwidth")), _int_or_none(info.get("imheight"))
    gt = folder / "gt" / "gt.txt"
    gt_path = gt if gt.is_file() else None
    if benchmark is not None and benchmark not in BENCHMARKS:
        raise UserError(f"unknown benchmark {benchmark!r} (one of {', '.join(BENCHMARKS)})")
    if source is not None and not Path(source).exists():
        raise UserError(f"--source {name}: not found: {source}")
    return Sequence(
        name=name, folder=folder, fps=fps, length=_int_or_none(info.get("seqlength")),
        size=(width, height) if width and height else None, gt_path=gt_path,
        source=Path(source) if source is not None else _frames_source(folder, info, name,
                                                                       video_dir),
        benchmark=benchmark or guess_benchmark(name, gt_path))


def find_sequences(data: str | Path, seqs: list[str] | None = None, *,
                   video_dir: str | Path | None = None,
                   sources: dict[str, str | Path] | None = None,
                   benchmark: str | None = None) -> list[Sequence]:
    """Every sequence under ``data`` (see the module doc), or those named in ``seqs``.

    MOT17 ships each sequence three times (``-DPM``, ``-FRCNN``, ``-SDP``: the same
    frames and GT with different public detections); as objecttracker runs its own
    detector, only one variant (``-FRCNN`` preferred) is kept unless ``seqs`` names them.
    """
    root = Path(data)
    if not root.is_dir():
        raise UserError(f"--data: not a folder: {root}")
    if (root / "seqinfo.ini").is_file():
        folders = [root]
    else:
        folders = sorted(p for p in root.iterdir() if (p / "seqinfo.ini").is_file())
        if not folders and (root / "train").is_dir():
            folders = sorted(p for p in (root / "train").iterdir()
                             if (p / "seqinfo.ini").is_file())
    if not folders:
        raise UserError(f"--data {root}: no sequence folders with a seqinfo.ini "
                        f"(in it, or in {root / 'train'})")
    vdir = Path(resolve_asset(str(video_dir))) if video_dir is not None else None  # asset:
    if vdir is not None and not vdir.is_dir():
        raise UserError(f"--video-dir: not a folder: {vdir}")
    sources = dict(sources or {})
    found = [load_sequence(f, video_dir=vdir, source=sources.get(f.name),
                           benchmark=benchmark) for f in folders]
    by_name = {s.name: s for s in found} | {s.folder.name: s for s in found}
    unknown = sorted(set(sources) - set(by_name))
    if unknown:
        raise UserError(f"--source: no sequence named {', '.join(unknown)}")
    if seqs:
        missing = [s for s in seqs if s not in by_name]
        if missing:
            raise UserError(f"--seqs: not in {root}: {', '.join(missing)} "
                            f"(have: {', '.join(s.name for s in found)})")
        return [by_name[s] for s in dict.fromkeys(seqs)]
    return _one_mot17_variant(found)


def _one_mot17_variant(found: list[Sequence]) -> list[Sequence]:
    chosen: dict[str, Sequence] = {}
    rank = {"FRCNN": 0, "SDP": 1, "DPM": 2}
    kept: list[Sequence] = []
    for seq in found:
        match = _MOT17_VARIANT.match(seq.name)
        if not match:
            kept.append(seq)
            continue
        base, variant = match.groups()
        best = chosen.get(base)
        if best is None or rank[variant] < rank[_MOT17_VARIANT.match(best.name).group(2)]:
            chosen[base] = seq
    return sorted(kept + list(chosen.values()), key=lambda s: s.name)


# --------------------------------------------------------------------------- files

def _rows(path: str | Path, what: str) -> np.ndarray:
    """The validated rows of a MOTChallenge text file (``what``: ``ground truth``,
    ``results``) as a float ``(N, >=7)`` array; an empty file is no rows, ``(0, 7)``.

    The one reader of ``gt.txt`` and results files.  Their rows have the layout of a
    ``det.txt`` (``frame, id, x, y, w, h, conf, ...``), so they are checked by the same
    reader: a row that is short, not numbers, non-finite, with a frame number that is not
    an integer >= 1 or a negative size is a :class:`UserError` naming the file and line
    (scoring it would silently change the numbers: a negative width is a box no
    hypothesis matches, frame 5.5 is counted as 5).
    """
    from objecttracker.network.detections_file import read_mot_detections

    return read_mot_detections(path, what)


def load_gt(path: str | Path, benchmark: str = "MOT15") -> Frames:
    """GT rows by frame as ``[id, x, y, w, h, conf, class, visibility]``.

    The one reader of ``gt.txt``: MOT15 rows get class 1 and visibility 1; which rows
    are scored is :func:`scored_rows`'s choice, for tracking and detection AP alike.
    """
    data = _rows(path, "ground truth")
    mot15 = benchmark == "MOT15" or data.shape[1] < 8
    classes = np.ones(len(data)) if mot15 else data[:, 7]
    visibility = data[:, 8] if not mot15 and data.shape[1] > 8 else np.ones(len(data))
    table = np.column_stack([data[:, 1:7], classes, visibility])
    return _by_frame(data[:, 0], table)


def scored_rows(gt_rows: np.ndarray, benchmark: str) -> np.ndarray:
    """Which of one frame's :func:`load_gt` rows count: ``conf`` != 0 and, beyond MOT15,
    class 1 (pedestrian) only, as the devkit and TrackEval score them."""
    keep = gt_rows[:, 5] != 0
    if benchmark != "MOT15":
        keep &= gt_rows[:, 6] == PEDESTRIAN
    return keep


def load_results(path: str | Path) -> Frames:
    """Tracker output by frame as ``[id, x, y, w, h, score]`` (MOTChallenge rows)."""
    data = _rows(path, "results")
    return _by_frame(data[:, 0], data[:, 1:7])


def _by_frame(frame_column: np.ndarray, table: np.ndarray) -> Frames:
    frames = frame_column.astype(int)
    order = np.argsort(frames, kind="stable")
    frames, table = frames[order], table[order]
    keys, starts = np.unique(frames, return_index=True)
    return {int(k): part for k, part in zip(keys, np.split(table, starts[1:]))}


# --------------------------------------------------------------------------- devkit filter

def prepare(gt: Frames, hyp: Frames, benchmark: str = "MOT15",
            frames: range | list[int] | None = None) -> tuple[Frames, Frames]:
    """The GT and hypotheses that are scored, filtered as the MOTChallenge devkit does.

    Returns ``(gt, hyp)`` as frames of ``[id, x, y, w, h, score]`` (GT score = conf),
    one entry per frame in ``frames`` (default: every frame of either), possibly empty.
    Hypotheses outside ``frames`` are dropped (e.g. beyond ``seqLength``).
    """
    if frames is None:
        frames = sorted(set(gt) | set(hyp))
    distractors = np.array(sorted(DISTRACTORS_MOT20 if benchmark == "MOT20" else DISTRACTORS))
    filtered = benchmark != "MOT15"
    out_gt: Frames = {}
    out_hyp: Frames = {}
    for frame in frames:
        g = gt.get(frame, np.zeros((0, 8)))
        h = hyp.get(frame, np.zeros((0, 6)))
        if filtered and len(g) and len(h):
            scores = iou_matrix(g[:, 1:5], h[:, 1:5])
            scores[scores < 0.5 - _EPS] = 0.0
            rows, cols = linear_sum_assignment(-scores)
            matched = scores[rows, cols] > _EPS
            rows, cols = rows[matched], cols[matched]
            remove = cols[np.isin(g[rows, 6], distractors)]
            h = np.delete(h, remove, axis=0)
        out_gt[frame] = g[scored_rows(g, benchmark)][:, :6]
        out_hyp[frame] = h
    return out_gt, out_hyp


def sequence_frames(seq: Sequence, gt: Frames, hyp: Frames) -> range | list[int]:
    """The frames a sequence is scored on: ``1..seqLength`` (else those with data)."""
    if seq.length:
        return range(1, seq.length + 1)
    return sorted(set(gt) | set(hyp))
