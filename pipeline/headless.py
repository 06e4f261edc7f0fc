"""One headless run, start to end: the command line's run and every source of a batch.

:func:`run_headless` opens the run (:func:`objecttracker.pipeline.assembly.open_run`:
the output folder claimed, the pipeline and the writer built), writes the output and
returns the exit status with the one line that reports the run, so that the command
line (:mod:`objecttracker`) and the batch workers (:mod:`objecttracker.pipeline.batch`) cannot differ
in what they write or how they judge a run.  Its summary records what the source was
(:func:`source_identity`), so that a batch's resume can tell a source that changed since.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from objecttracker.core.errors import UserError, one_line
from objecttracker.core.types import RunSummary
from objecttracker.logger.progress import ProgressBar
from objecttracker.pipeline.assembly import open_run
from objecttracker.pipeline.watchdog import StageStalled
from objecttracker.pipeline.config import Config, is_device_index
from objecttracker.pipeline.exits import EXIT_FAILED, EXIT_OK, EXIT_SIGINT
from objecttracker.pipeline.signals import Interrupted, StopSignals


#: What a file source is: ``files`` and ``bytes`` read, ``sha256`` of their names, sizes
#: and modification times (``summary.yml``'s ``source_identity``).
Identity = dict[str, Any]
IDENTITY_DEPTH = 2  # folder levels looked at: an image folder; a MOT sequence's img1/, det/


def source_identity(path: str | int) -> Identity | None:
    """What the source ``path`` (a ``Source.Path``) is now, read from the file system
    without opening anything: the size and modification time (ns) of a video or image,
    or of every file of a folder (an image folder, a MOT sequence with ``img1/``, the
    folder of an image pattern), digested.  ``None`` for a camera or stream (a live
    source is what it is) and for a path that is not there (its run fails anyway).

    A run of a source records it; a resume compares it with the source's now, so that
    a shrunk image folder or a replaced video is run again even where its path is the
    same."""
    text = str(path).strip()
    if text.lower().startswith("file://"):
        text = text[len("file://"):]
    elif "://" in text or is_device_index(text):
        return None
    target = Path(text).expanduser()
    depth = IDENTITY_DEPTH
    if "%" in target.name and not os.path.lexists(target):
        target, depth = target.parent, 1  # a pattern (img/%06d.jpg): its folder's files
    elif target.name == "seqinfo.ini" and target.is_file():
        target = target.parent  # the sequence it describes
    try:
        if target.is_dir():
            entries = _files(target, target, depth)
        elif target.is_file():
            status = target.stat()
            entries = [(target.name, status.st_size, status.st_mtime_ns)]
        else:
            return None  # not there, or not a file (a FIFO): refused when opened
    except OSError:
        return None
    digest = hashlib.sha256()
    for name, size, mtime in entries:
        digest.update(f"{name}\0{size}\0{mtime}\n".encode("utf-8", "surrogateescape"))
    return {"files": len(entries), "bytes": sum(size for _, size, _ in entries),
            "sha256": digest.hexdigest()[:16]}


def _files(root: Path, folder: Path, depth: int) -> list[tuple[str, int, int]]:
    """``(path below root, size, mtime_ns)`` of every file in ``folder``, ``depth``
    levels down, in name order; hidden names and what cannot be read are left out."""
    found: list[tuple[str, int, int]] = []
    with os.scandir(folder) as scan:
        entries = sorted(scan, key=lambda entry: entry.name)
    for entry in entries:
        if entry.name.startswith("."):
            continue
        try:
            if entry.is_dir():
                if depth > 1:
                    found.extend(_files(root, Path(entry.path), depth - 1))
            elif entry.is_file():
                status = entry.stat()
                found.append((Path(entry.path).relative_to(root).as_posix(),
                              status.st_size, status.st_mtime_ns))
        except OSError:
            continue  # vanished meanwhile, a dangling link: not a frame of the source
    return found


@dataclass
class RunOutcome:
    """How a run ended: its exit status, its summary and the line that reports it."""

    status: int
    summary: RunSummary
    line: str  # without the "objecttracker: " prefix

    def __post_init__(self) -> None:
        # One line, whatever a path in it holds (a newline in --output); long paths kept.
        object.__setattr__(self, "line", one_line(self.line, limit=4096))


def run_headless(config: Config, *, realtime: bool = False,
                 signals: StopSignals | None = None, progress: bool = True) -> RunOutcome:
    """Run ``config`` headless and write its output; bad input raises ``UserError``
    (nothing written), a stop signal during start-up raises ``Interrupted``.  The
    summary records the source's :func:`source_identity` as it was at the start."""
    signals = signals if signals is not None else StopSignals()
    logger = config.settings.logger
    identity = source_identity(config.settings.source.path)
    opened = open_run(config, realtime=realtime, signals=signals)
    pipeline, writer = opened.pipeline, opened.writer
    sinks = [writer.write_frame] if writer else []
    bar = ProgressBar(pipeline.total_frames, enabled=progress and not pipeline.live)
    sinks.append(bar.update)
    status = EXIT_OK
    try:
        summary = pipeline.run(sinks, signals)
    except Interrupted as stop:
        status, summary = stop.exit_status, pipeline.summary()
    except KeyboardInterrupt:
        status, summary = EXIT_SIGINT, pipeline.summary()
    except StageStalled:
        status, summary = EXIT_FAILED, pipeline.summary()  # reported below, one line
    except OSError as exc:  # a writer failed (disk full, folder removed)
        bar.close()
        if writer:
            writer.abandon()
        raise UserError(f"cannot write output in {logger.path}: "
                        f"{exc.strerror or exc}") from None
    except BaseException:
        bar.close()
        if writer:
            writer.close(pipeline.summary())
        raise
    bar.close()
    summary["source_identity"] = identity
    if writer:
        try:
            writer.close(summary)
        except OSError as exc:  # disk full while finishing results.txt / summary.yml
            raise UserError(f"cannot write output in {logger.path}: "
                            f"{exc.strerror or exc}") from None
    return judge(status, summary, logger.path if writer else None)


def judge(status: int, summary: RunSummary, out: str | None) -> RunOutcome:
    """The final status and report line of a run that produced ``summary``."""
    where = f" to {out}" if out else ""
    reason = summary["end_reason"]
    if status == EXIT_FAILED:  # the watchdog: its reason names the stage and frame
        return RunOutcome(status, summary, f"error: {reason}; {summary['frames_out']} "
                                           f"frames written{where}")
    if status == EXIT_OK and reason.startswith("source_error"):
        # The source broke mid-stream (corrupt image, truncated video): the frames before
        # it are written, complete; say so in one line and fail the command.
        return RunOutcome(
            EXIT_FAILED, summary,
            f"error: the source failed after frame {summary['frames_in']}: "
            f"{reason.partition(': ')[2]}" + (f"; output for those frames in {out}" if out
                                              else ""))
    failed, tried = summary["detection_errors"], summary["detections_run"]
    if status == EXIT_OK and tried and failed == tried:
        return RunOutcome(
            EXIT_FAILED, summary,
            f"error: every detection failed ({failed} of {tried}), first: "
            f"{summary['first_detection_error']}; {summary['frames_out']} frames "
            f"written{where} without detections")
    line = (f"{summary['frames_out']} frames ({summary['frames_dropped']} dropped, "
            f"{summary['detections_run']} detections) in {summary['wall_seconds']:.1f} s, "
            f"{summary['fps_pipeline']:.1f} FPS; end: {reason}"
            + (f"; output in {out}" if out else "")
            + "".join(f"; the {name} thread did not stop in time (inside a library call) "
                      "and was abandoned" for name in summary.get("abandoned_stages", ())))
    return RunOutcome(status, summary, line)
