"""Writers of a run's output: per-frame YAML, MOTChallenge results, the summary.

Every file appears atomically (written beside its final name, then renamed), so a
crash or a full disk never leaves a half-written file: ``frames/000042.yml`` either
exists whole or not at all, and ``results.txt`` is assembled in ``results.txt.part``
and renamed when the run closes (also after Ctrl-C).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

from pipeline.errors import UserError
from tracker.multi import TrackedObject


@dataclass
class FrameResult:
    """The pipeline's verdict on one input frame: its objects, or that it was dropped."""

    index: int
    timestamp: float
    source: str  # "network" | "tracker" | "dropped"
    regime: str
    buffer_len: int
    latency_ms: float
    objects: list[TrackedObject] = field(default_factory=list)
    drop_reason: str | None = None
    error: str | None = None
    schedule: str = ""  # the scheduler's reason to detect on this frame, or not to
    decisions: list[dict[str, Any]] = field(default_factory=list)  # policy inputs + outputs
    image: Any = field(default=None, repr=False)  # the frame, for display sinks; not logged
    captured_at: float = field(default=0.0, repr=False)  # monotonic capture time; not logged

    def as_dict(self) -> dict[str, Any]:
        record: dict[str, Any] = {
            "frame": self.index,
            "timestamp": round(self.timestamp, 4),
            "source": self.source,
            "regime": self.regime,
            "buffer_len": self.buffer_len,
            "latency_ms": round(self.latency_ms, 2),
            "objects": [
                {"id": o.id, "label": o.label, "score": round(float(o.score), 4),
                 "box": [round(float(v), 2) for v in o.box]}
                for o in self.objects
            ],
        }
        if self.schedule:
            record["schedule"] = {"detect": self.source == "network" or bool(
                self.error), "reason": self.schedule}
            if self.decisions:
                record["schedule"]["decisions"] = self.decisions
        if self.drop_reason:
            record["drop_reason"] = self.drop_reason
        if self.error:
            record["error"] = self.error
        return record


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old file or the whole new one."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def mot_rows(result: FrameResult) -> str:
    """MOTChallenge rows ``frame,id,x,y,w,h,score,-1,-1,-1`` for one frame."""
    return "".join(
        f"{result.index},{o.id},{o.box[0]:.2f},{o.box[1]:.2f},{o.box[2]:.2f},"
        f"{o.box[3]:.2f},{o.score:.4f},-1,-1,-1\n"
        for o in result.objects)


class RunWriter:
    """Writes one run's output folder: ``frames/``, ``results.txt``, ``summary.yml``."""

    def __init__(self, out_dir: str | Path, frame_files: bool = True) -> None:
        self.out_dir = Path(out_dir)
        self.frame_files = frame_files
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            if frame_files:
                frames = self.out_dir / "frames"
                frames.mkdir(exist_ok=True)
                for stale in frames.glob("[0-9]" * 6 + ".yml"):  # an earlier run's frames
                    stale.unlink()
            self._results_part = self.out_dir / "results.txt.part"
            self._results = open(self._results_part, "w", encoding="utf-8")
        except OSError as exc:
            raise UserError(f"cannot write output folder {self.out_dir}: "
                            f"{exc.strerror or exc}") from None
        self._closed = False

    def write_frame(self, result: FrameResult) -> None:
        """Record one frame (called in frame order)."""
        if self.frame_files:
            write_atomic(self.out_dir / "frames" / f"{result.index:06d}.yml",
                         yaml.safe_dump(result.as_dict(), sort_keys=False))
        self._results.write(mot_rows(result))

    def close(self, summary: Mapping[str, Any]) -> None:
        """Finish ``results.txt`` and write ``summary.yml``; safe to call once only."""
        if self._closed:
            return
        self._closed = True
        try:
            self._results.close()  # the last buffered rows are written here (disk full?)
            os.replace(self._results_part, self.out_dir / "results.txt")
        except BaseException:
            self._results_part.unlink(missing_ok=True)  # no half-written results.txt.part
            raise
        write_atomic(self.out_dir / "summary.yml",
                     yaml.safe_dump(dict(summary), sort_keys=False))

    def abandon(self) -> None:
        """Remove the partial results after a failure that leaves nothing worth keeping."""
        if not self._closed:
            self._closed = True
            try:
                self._results.close()  # flushes the buffered rows: fails on a full disk
            except OSError:
                pass  # those rows are being thrown away anyway
            finally:
                self._results_part.unlink(missing_ok=True)
