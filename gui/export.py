"""Export a finished run as an annotated video: its source re-read, its tracks drawn.

::

    python -m objecttracker.gui.export OUTPUT_FOLDER DEST.mp4 [--source S]

A run's output folder (:mod:`objecttracker.logger.folder`) holds what was tracked but
not the pictures; this re-reads the run's source (``Source.Path`` and ``Source.Fps`` of
its ``summary.yml``, or ``source``) and draws every frame of the run with the Output
view's drawing (:func:`objecttracker.gui.render.draw_tracks`): boxes coloured by ID,
labelled ``ID label`` from the frame files (``frames/NNNNNN.yml``) or, when the run
wrote none (``Logger.FrameFiles: false``), ``ID`` alone from ``results.txt`` (which has
no labels).  A frame without objects is written as it is.  The video holds the run's
frames only: a run that began at frame N (a GUI seek) starts at N, at the source's
frame rate (:data:`DEFAULT_FPS` when neither the source nor the summary knows one).

Only a finished run is exported (its ``summary.yml`` written and not ``incomplete``),
and only from a source that can be read again (a camera or a stream cannot).  Frames
are streamed: one frame, one frame file or one frame's rows in memory at a time.  The
video is written as :class:`~objecttracker.gui.recorder.VideoRecorder` writes (codec by
extension, a hidden temporary file renamed at the end), so a failed or cancelled
export leaves the destination as it was and no partial file.  Every problem the user
can fix is one :class:`~objecttracker.core.errors.UserError` line; a cancel (the
``progress`` callback returned ``False``) is :class:`ExportCancelled`, one of them.

A run that wrote no frame files nor a ``first_frame`` in its summary does not say where
it began; its first frame is then taken as the earliest consistent with its rows and
``frames_out`` (1 unless its rows reach past ``frames_out``).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from objecttracker.camera.sources import FrameSource, open_source, start_at
from objecttracker.core.errors import UserError, shown
from objecttracker.gui.recorder import RecordingInfo, VideoRecorder
from objecttracker.gui.render import draw_tracks
from objecttracker.logger.folder import INCOMPLETE, RESULTS, RESULTS_PART, SUMMARY
from objecttracker.logger.progress import ProgressBar
from objecttracker.pipeline.exits import EXIT_BAD_INPUT, EXIT_OK, EXIT_SIGINT, OneLineParser
from objecttracker.pipeline.replay import frame_paths, read_record

__all__ = ["DEFAULT_FPS", "DrawnObject", "ExportCancelled", "FinishedRun", "Progress",
           "export_annotated", "load_run", "main", "objects_by_frame"]

#: The frame rate of an export whose source and summary know none (an image folder).
DEFAULT_FPS = 10.0
PROG = "objecttracker"
USAGE = "python -m objecttracker.gui.export OUTPUT_FOLDER DEST [--source S]"

#: ``progress(done, total)`` after each frame written; returning ``False`` cancels.
Progress = Callable[[int, int | None], bool | None]


class ExportCancelled(UserError):
    """The ``progress`` callback asked to stop: nothing was written at the destination."""


@dataclass(frozen=True)
class DrawnObject:
    """One object as :func:`~objecttracker.gui.render.draw_tracks` draws it."""

    id: int
    box: tuple[float, float, float, float]
    label: str = ""
    score: float = 0.0


@dataclass(frozen=True)
class FinishedRun:
    """What an export needs of a finished run's folder (see :func:`load_run`).

    ``first``..``first + count - 1`` are the run's frames (source positions, 1-based);
    ``frame_files`` maps them to their files, or is empty when the run wrote none (the
    objects then come from ``results.txt``)."""

    folder: Path
    source: str | int
    fps: float | None  # the run's Source.Fps override (None: the source's own rate)
    source_fps: float | None  # the rate the run saw (summary's source_fps)
    first: int
    count: int
    frame_files: Mapping[int, Path]

    @property
    def last(self) -> int:
        return self.first + self.count - 1


# -- reading the run --------------------------------------------------------------------

def _read_summary(folder: Path) -> dict[str, Any]:
    """The summary of a finished run in ``folder``; a missing folder, a folder without a
    summary or a run that has not finished is a :class:`UserError` saying so."""
    if not folder.exists():
        raise UserError(f"cannot export {folder}: no such output folder")
    if not folder.is_dir():
        raise UserError(f"cannot export {folder}: not a folder")
    path = folder / SUMMARY
    if not path.is_file():
        unfinished = (folder / RESULTS_PART).exists()
        raise UserError(f"cannot export {folder}: " + (
            "its run has not finished (no summary.yml yet)" if unfinished
            else "not a run's output folder (no summary.yml)"))
    summary = read_record(path)
    if summary.get("end_reason") == INCOMPLETE:
        raise UserError(f"cannot export {folder}: its run did not finish (summary.yml says "
                        "incomplete); run it again")
    return summary


def _number(summary: Mapping[str, Any], key: str, path: Path) -> float | None:
    value = summary.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        raise UserError(f"{path}: '{key}' must be a positive number, got {shown(value)}")
    return float(value)


def _count(value: Any, what: str, path: Path, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UserError(f"{path}: '{what}' must be an integer >= {low}, got {shown(value)}")
    return value


def _source_of(summary: Mapping[str, Any], path: Path) -> tuple[str | int, float | None]:
    """``Source.Path`` and ``Source.Fps`` of the run's configuration."""
    config = summary.get("config")
    section = config.get("Source") if isinstance(config, dict) else None
    if not isinstance(section, dict) or isinstance(section.get("Path"), bool) \
            or not isinstance(section.get("Path"), (str, int)):
        raise UserError(f"{path}: no config Source.Path (the run's source); give --source")
    return section["Path"], _number(section, "Fps", path)


def _result_rows(path: Path) -> Iterator[tuple[int, DrawnObject]]:
    """``(frame, object)`` of each MOTChallenge row of ``path``, in file order."""
    try:
        handle = path.open(encoding="utf-8")
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    with handle:
        for number, line in enumerate(handle, start=1):
            if not line.strip():
                continue
            fields = line.split(",")
            try:
                frame, track = int(fields[0]), int(fields[1])
                box = tuple(float(v) for v in fields[2:6])
                score = float(fields[6]) if len(fields) > 6 else 0.0
            except (ValueError, IndexError):
                raise UserError(f"{path}: line {number}: not a MOTChallenge row "
                                f"({shown(line.strip())})") from None
            if len(box) != 4 or not all(map(math.isfinite, box)):
                raise UserError(f"{path}: line {number}: not a MOTChallenge row "
                                f"({shown(line.strip())})")
            yield frame, DrawnObject(track, box, "", score)  # type: ignore[arg-type]


def _rows_span(path: Path) -> tuple[int, int] | None:
    """The first and last frame with rows in ``path`` (``None``: no rows); rows out of
    frame order are refused (a run writes them in order)."""
    span: tuple[int, int] | None = None
    for frame, _ in _result_rows(path):
        if span is not None and frame < span[1]:
            raise UserError(f"{path}: rows not in frame order (frame {frame} after "
                            f"{span[1]})")
        span = (frame, frame) if span is None else (span[0], frame)
    return span


def _first_frame(summary: Mapping[str, Any], folder: Path, files: Mapping[int, Path],
                 frames_out: int) -> int:
    """Where the run began: the summary's ``first_frame``, its first frame file, or the
    earliest start its ``results.txt`` rows allow (module docstring)."""
    if summary.get("first_frame") is not None:
        return _count(summary["first_frame"], "first_frame", folder / SUMMARY, 1)
    if files:
        return min(files)
    results = folder / RESULTS
    if not results.is_file():
        raise UserError(f"cannot export {folder}: no frame files and no {RESULTS}")
    span = _rows_span(results)
    return 1 if span is None else min(span[0], max(1, span[1] - frames_out + 1))


def load_run(output_folder: str | Path, source: str | int | None = None) -> FinishedRun:
    """The finished run in ``output_folder``, checked: its summary, source and frames.

    ``source`` replaces the summary's ``Source.Path`` (a moved video).  Frame files,
    when the run wrote them, must be the ``frames_out`` consecutive frames it says."""
    folder = Path(output_folder).expanduser()
    summary = _read_summary(folder)
    path = folder / SUMMARY
    spec, fps = _source_of(summary, path)
    frames_out = _count(summary.get("frames_out"), "frames_out", path, 0)
    if not frames_out:
        raise UserError(f"cannot export {folder}: its run has no frames")
    files = frame_paths(folder)
    first = _first_frame(summary, folder, files, frames_out)
    if files and sorted(files) != list(range(first, first + frames_out)):
        raise UserError(f"cannot export {folder}: its frame files are not the run's "
                        f"{frames_out} frames from {first} (a file missing or extra)")
    return FinishedRun(folder, spec if source is None else source, fps,
                       _number(summary, "source_fps", path), first, frames_out, files)


def _objects_of(path: Path) -> list[DrawnObject]:
    """The objects of one frame file (``FrameResult.as_dict``'s ``objects``)."""
    record = read_record(path)
    objects = record.get("objects") or []
    if not isinstance(objects, list):
        raise UserError(f"{path}: 'objects' must be a list")
    drawn = []
    for number, item in enumerate(objects, start=1):
        try:
            box = tuple(float(v) for v in item["box"])
            track = item["id"]
            if len(box) != 4 or isinstance(track, bool) or not isinstance(track, int) \
                    or not all(map(math.isfinite, box)):
                raise ValueError
            drawn.append(DrawnObject(track, box, str(item.get("label") or ""),  # type: ignore[arg-type]
                                     float(item.get("score") or 0.0)))
        except (KeyError, TypeError, ValueError):
            raise UserError(f"{path}: object {number} is not an id and a 4-number box") \
                from None
    return drawn


def objects_by_frame(run: FinishedRun) -> Iterator[tuple[int, list[DrawnObject]]]:
    """``(frame, objects)`` for every frame of ``run`` in order, read as they are
    needed (frame files, else ``results.txt``)."""
    if run.frame_files:
        for index in range(run.first, run.last + 1):
            yield index, _objects_of(run.frame_files[index])
        return
    path = run.folder / RESULTS
    rows = _result_rows(path)
    pending = next(rows, None)
    for index in range(run.first, run.last + 1):
        objects = []
        while pending is not None and pending[0] <= index:
            if pending[0] < index:
                raise UserError(f"{path}: a row for frame {pending[0]}, outside the run's "
                                f"frames {run.first}-{run.last} or out of order")
            objects.append(pending[1])
            pending = next(rows, None)
        yield index, objects
    if pending is not None:
        raise UserError(f"{path}: a row for frame {pending[0]}, past the run's last frame "
                        f"{run.last}")


# -- writing the video ------------------------------------------------------------------

def _looks_live(spec: str | int) -> bool:
    """Whether :func:`~objecttracker.camera.sources.open_source` would open ``spec`` as a
    camera or a stream: told from its form, so nothing live is opened to find out."""
    if isinstance(spec, int):
        return True
    text = spec.strip()
    return (text.isascii() and text.isdecimal()) or (
        "://" in text and not text.lower().startswith("file://"))


def _open_again(run: FinishedRun) -> FrameSource:
    """The run's source, opened from its start; a live one is refused."""
    refusal = "cannot export a live source: nothing to re-read"
    if _looks_live(run.source):
        raise UserError(f"{refusal} ({run.source})")
    opened = open_source(run.source, fps=run.fps)
    if opened.info.is_live:
        opened.close()
        raise UserError(f"{refusal} ({opened.info.description})")
    return opened


def _same_file(a: Path, b: str | int) -> bool:
    try:
        return not isinstance(b, int) and a.exists() and a.samefile(Path(b).expanduser())
    except OSError:
        return False


def _record(run: FinishedRun, frames: FrameSource, recorder: VideoRecorder,
            progress: Progress | None) -> None:
    """Write the run's frames, each with its objects drawn, from ``frames`` (positioned
    at the run's first frame) into the started ``recorder``."""
    for done, (index, objects) in enumerate(objects_by_frame(run), start=1):
        image = frames.read()
        if image is None:
            raise UserError(f"cannot export {run.folder}: its source ended at frame "
                            f"{index - 1}, before the run's last frame {run.last} (is "
                            f"{run.source} the run's source?)")
        if objects:
            image = draw_tracks(np.ascontiguousarray(image).copy(), objects, 1.0)
        recorder.write(image)
        if progress is not None and progress(done, run.count) is False:
            raise ExportCancelled(f"export to {recorder.path} cancelled after {done} of "
                                  f"{run.count} frames; nothing written")


def export_annotated(output_folder: str | Path, destination: str | Path, *,
                     source: str | int | None = None,
                     progress: Progress | None = None) -> RecordingInfo:
    """Render the finished run in ``output_folder`` into the video ``destination``.

    ``source`` replaces the run's ``Source.Path``; ``progress(done, total)`` is called
    after every frame and cancels by returning ``False`` (``None`` does not).  Returns
    what was written (path, frames, size, fps).  Raises :class:`UserError` (one line)
    for a missing or unfinished run, a live source, a source that no longer has the
    run's frames, a destination that cannot be written, and :class:`ExportCancelled`
    on a cancel; in every such case the destination is untouched and no partial file
    is left.
    """
    run = load_run(output_folder, source)
    target = Path(destination).expanduser()
    if _same_file(target, run.source):
        raise UserError(f"cannot export to {target}: it is the run's source")
    opened = _open_again(run)
    try:
        fps = opened.info.fps or run.source_fps or DEFAULT_FPS
        size = opened.info.size
        assert size is not None  # a file source knows it from its first frame
        with VideoRecorder().start(target, fps, size) as recorder:  # aborted on errors
            _record(run, start_at(opened, run.first), recorder, progress)
            return recorder.stop()
    finally:
        opened.close()


# -- the command line -------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG, usage=USAGE,
                           description="Write a finished run as a video with its tracks "
                                       "drawn (the Output view's drawing).")
    parser.add_argument("folder", metavar="OUTPUT_FOLDER", help="a finished run's folder")
    parser.add_argument("destination", metavar="DEST",
                        help="the video to write (.mp4, .m4v, .mov: mp4v; .avi, .mkv: MJPG)")
    parser.add_argument("--source", metavar="S",
                        help="read the frames from S instead of the run's Source.Path")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The command: exit 0 with one summary line, 2 with one ``objecttracker: error:``
    line for bad input, 130 on Ctrl-C (no partial file either way).  The progress bar
    (tqdm) is shown on stderr when it is a terminal."""
    args = build_parser().parse_args(argv)
    bar: ProgressBar | None = None

    def advance(done: int, total: int | None) -> bool:
        nonlocal bar
        if bar is None:
            bar = ProgressBar(total, desc="export")
        bar.update()
        return True

    try:
        info = export_annotated(args.folder, args.destination, source=args.source,
                                progress=advance)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; nothing written", file=sys.stderr)
        return EXIT_SIGINT
    finally:
        if bar is not None:
            bar.close()
    print(f"{PROG}: exported {info.frames} frames ({info.size[0]}x{info.size[1]}, "
          f"{info.fps:g} fps) to {info.path}", file=sys.stderr)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
