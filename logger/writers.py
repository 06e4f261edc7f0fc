"""Writers of a run's output: per-frame YAML, MOTChallenge results, the summary.

Every file appears atomically (written beside its final name, then renamed), so a
crash or a full disk never leaves a half-written file: ``frames/000042.yml`` either
exists whole or not at all, and ``results.txt`` is assembled in ``results.txt.part``
and renamed when the run closes (also after Ctrl-C).  Which run owns the folder, and
how a folder says that its run did not finish, is :mod:`objecttracker.logger.folder`'s concern.
"""

from __future__ import annotations

import datetime
import os
import shlex
from pathlib import Path
from typing import Sequence

from objecttracker.core.errors import UserError
from objecttracker.core.types import FrameResult, RunSummary
from objecttracker.logger.folder import (FRAMES, RESULTS, RESULTS_PART, SUMMARY, OutputFolder,
                                         dump_yaml, write_atomic, write_yaml)

__all__ = ["RunWriter", "mot_rows", "write_atomic", "write_report"]


def write_report(path: str | Path, title: str, program: str, argv: Sequence[str],
                 text: str) -> None:
    """A generated Markdown report: ``# title``, then the command that made it
    (``python -m program argv``) and today's date, then ``text`` (the docs link such
    files instead of retyping their figures)."""
    command = " ".join(["python", "-m", program, *map(shlex.quote, argv)])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stamp = f"`{command}`, {datetime.date.today().isoformat()}"
    write_atomic(path, f"# {title}\n\n{stamp}\n\n{text.rstrip()}\n")


def mot_rows(result: FrameResult) -> str:
    """MOTChallenge rows ``frame,id,x,y,w,h,score,-1,-1,-1`` for one frame."""
    return "".join(
        f"{result.index},{o.id},{o.box[0]:.2f},{o.box[1]:.2f},{o.box[2]:.2f},"
        f"{o.box[3]:.2f},{o.score:.4f},-1,-1,-1\n"
        for o in result.objects)


class RunWriter:
    """Writes one run's output folder: ``frames/``, ``results.txt``, ``summary.yml``.

    ``out`` is a folder this process has claimed (:class:`~objecttracker.logger.folder.OutputFolder`,
    the command line claims it before loading the model) or a path, claimed here.
    Either way the writer begins the folder (an earlier run's output is cleared, the
    folder is marked incomplete) and releases it when it closes or is abandoned.
    """

    def __init__(self, out: OutputFolder | str | Path, frame_files: bool = True) -> None:
        self.folder = out if isinstance(out, OutputFolder) else OutputFolder(out, frame_files)
        self.out_dir = self.folder.path
        self.frame_files = frame_files
        self._results_part = self.out_dir / RESULTS_PART
        try:
            self.folder.begin()
            self._results = open(self._results_part, "w", encoding="utf-8")
        except OSError as exc:
            self.folder.release()
            raise UserError(f"cannot write output folder {self.out_dir}: "
                            f"{exc.strerror or exc}") from None
        except BaseException:
            self.folder.release()
            raise
        self._closed = False

    def write_frame(self, result: FrameResult) -> None:
        """Record one frame (called in frame order)."""
        if self.frame_files:
            write_atomic(self.out_dir / FRAMES / f"{result.index:06d}.yml",
                         dump_yaml(result.as_dict()))
        self._results.write(mot_rows(result))

    def close(self, summary: RunSummary) -> None:
        """Finish ``results.txt``, write ``summary.yml`` (the run is then complete) and
        release the folder; safe to call once only.  On failure (disk full) the folder
        stays marked incomplete."""
        if self._closed:
            return
        self._closed = True
        try:
            try:
                self._results.close()  # the last buffered rows are written here (disk full?)
                os.replace(self._results_part, self.out_dir / RESULTS)
            except BaseException:
                self._results_part.unlink(missing_ok=True)  # no half-written results.txt.part
                raise
            write_yaml(self.out_dir / SUMMARY, summary)
        finally:
            self.folder.release()

    def abandon(self) -> None:
        """Remove the partial results after a failure that leaves nothing worth keeping;
        the folder stays marked incomplete."""
        if not self._closed:
            self._closed = True
            try:
                self._results.close()  # flushes the buffered rows: fails on a full disk
            except OSError:
                pass  # those rows are being thrown away anyway
            finally:
                self._results_part.unlink(missing_ok=True)
                self.folder.release()
