"""``objecttracker batch``: track many sources, one output folder each, in parallel.

    objecttracker batch SOURCES... --output DIR [--config FILE] [--set KEY=VALUE ...]
                        [--workers N | --ray auto|local|ADDRESS [--ship]] [--threads T]
                        [--force]

SOURCES are video files, image folders, MOTChallenge sequence folders, folders of
videos, MOTChallenge dataset folders (every sequence below them, ``train/`` and
``test/`` included), stream URLs, device indices, and text files (``.txt``, ``.lst``)
listing any of these, one per line (``#`` comments; relative paths are relative to the
list file).  Each source is one headless run (:func:`objecttracker.pipeline.headless.run_headless`,
exactly what ``objecttracker --no-gui`` does) into ``DIR/NAME`` (the file's stem, the
folder's name, or the URL made a file name; ``-2``, ``-3`` … when two collide), with the
same layout as a single run.  ``DIR/batch.yml`` and ``DIR/batch.csv`` list every source:
status, frames, detections, FPS, end reason and its one-line error.

Runs go to a local process pool (``--workers``, default: the cores) or to Ray
(:mod:`objecttracker.pipeline.executor`); each run's detector gets ``--threads`` inference threads
(default: cores / workers on the pool, 1 on Ray; a single worker keeps
``Network.Threads``' own auto choice) unless the config sets ``Network.Threads``, and
then one network thread (``Network.Workers`` 1) unless the config sets that: the pool
already shares the cores out.  The configuration is loaded and validated once, by the driver, and
travels with each job.  On a Ray cluster every node must see the model, the sources and
``DIR`` at the same paths (a shared file system), and the workers write the outputs;
with ``--ship`` the workers need to see only the sources (streams, say): the model goes
with each job and each output comes back to the driver, which publishes it in
``DIR/NAME``.

``DIR`` follows the output-folder contract of a single run
(:mod:`objecttracker.logger.folder`): the batch's driver holds its lock from start to end,
so a second batch (or a single run) into ``DIR`` is refused at once, exit 2, and no
source runs twice.

A source whose folder already holds a complete run (``end_reason: end_of_stream``) of
the same configuration *and the same source* is skipped; ``--force`` runs it again.
"The same source" compares what the source is, not only its path: the size and
modification time of a video, or of every file of an image folder or MOT sequence
(:func:`~objecttracker.pipeline.headless.source_identity`, recorded in ``summary.yml``), so
a source that changed since is run again.  A failing source is reported and the others
go on.  Exit status: 0 when every source succeeded or was skipped, 1 when any failed, 2
for a bad command line or configuration (or ``DIR`` in use), 130 / 143 / 129 when
interrupted by Ctrl-C, SIGTERM or SIGHUP (the running sources stop cleanly, the finished
ones stay complete, and ``batch.yml`` lists what ran).  Workers die with the driver,
even when it is killed (its running sources' folders then say ``incomplete``: a rerun
redoes them).
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import re
import socket
import sys
import tarfile
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence


from objecttracker.camera.sources import IMAGE_EXTENSIONS, VIDEO_EXTENSIONS
from objecttracker.core.errors import UserError, shown
from objecttracker.core.yamlcheck import read_own_yaml
from objecttracker.logger.folder import (LOCK, RESULTS, RESULTS_PART, SUMMARY, OutputFolder,
                                         write_atomic, write_yaml)
from objecttracker.logger.progress import ProgressBar
from objecttracker.pipeline.config import (DEFAULT_CONFIG, Config, flat_keys, is_device_index,
                                           load_with_overrides)
from objecttracker.pipeline.executor import Interrupt, interruptible, ray_initialised, run_jobs
from objecttracker.pipeline.exits import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_SIGINT,
                                          OneLineParser)
from objecttracker.pipeline.runner import usable_cores
from objecttracker.pipeline.signals import STOP_SIGNALS, Interrupted, StopSignals

if TYPE_CHECKING:  # the run's modules load in the workers (and on resume), not for --help
    from objecttracker.pipeline.headless import Identity

PROG = "objecttracker batch"
LIST_SUFFIXES = (".txt", ".lst")
SKIPPED, NOT_RUN = "skipped", "not run"
OUTCOMES = ("succeeded", "skipped", "failed", "interrupted")
STOP_STATUSES = tuple(status for _, status in STOP_SIGNALS.values())
#: Settings a finished run may differ in and still count as the same run.
RUN_INDEPENDENT = ("Network.Threads", "Network.Workers", "Logger.Path")
REPORTS = ("batch.yml", "batch.csv")  # the batch's own files in DIR: no source's name
#: Names no source's folder may take: the reports, and the files that claiming ``DIR``
#: as an output folder checks (a source folder named ``summary.yml`` would make the next
#: batch's claim fail).
RESERVED = (*REPORTS, RESULTS, RESULTS_PART, SUMMARY, LOCK)


@dataclass(frozen=True)
class BatchSource:
    """One source of a batch: ``name`` of its output folder, ``path`` as Source.Path."""

    name: str
    path: str


@dataclass(frozen=True)
class SourceJob:
    """What a worker needs to run one source: the validated configuration's values, and
    with ``ship`` the model's bytes (the worker may not see the driver's files)."""

    source: BatchSource
    out: str
    values: dict[str, Any]
    origin: str
    model: bytes | None = field(default=None, repr=False)  # shipped: run on a copy
    ship: bool = False  # the output comes back to the driver as an archive

    @property
    def config(self) -> Config:
        return Config(self.values, self.origin)


@dataclass
class SourceResult:
    """How one source's run ended (a row of ``batch.yml`` / ``batch.csv``)."""

    name: str
    source: str
    output: str
    status: int | str  # the run's exit status, or "skipped"
    line: str  # the run's one-line report, or its error
    frames_in: int = 0
    frames_out: int = 0
    detections_run: int = 0
    detection_errors: int = 0
    fps_pipeline: float = 0.0
    wall_seconds: float = 0.0
    end_reason: str = ""
    host: str = field(default_factory=socket.gethostname)
    archive: bytes | None = field(default=None, repr=False)  # shipped output (tar.gz)

    @property
    def succeeded(self) -> bool:
        return self.status in (EXIT_OK, SKIPPED)

    @property
    def outcome(self) -> str:
        """``succeeded``, ``skipped``, ``interrupted`` (stopped, or never started) or
        ``failed``."""
        if self.status == EXIT_OK:
            return "succeeded"
        if self.status == SKIPPED:
            return SKIPPED
        return "interrupted" if self.status in (*STOP_STATUSES, NOT_RUN) else "failed"


COLUMNS = [name for name in SourceResult.__dataclass_fields__ if name != "archive"]


# -- sources -------------------------------------------------------------------------------

def _is_sequence(folder: Path) -> bool:
    return (folder / "seqinfo.ini").is_file() or (folder / "img1").is_dir()


def _has_images(folder: Path) -> bool:
    return any(p.suffix.lower() in IMAGE_EXTENSIONS for p in folder.iterdir() if p.is_file())


def _within(folder: Path, depth: int = 2) -> list[Path]:
    """The sources inside a folder that is no source itself: MOT sequences (down to
    ``depth`` levels, e.g. ``MOT17/train/SEQ``) and video files, in name order."""
    found: list[Path] = []
    for child in sorted(folder.iterdir()):
        if child.is_dir():
            if _is_sequence(child):
                found.append(child)
            elif depth > 1:
                found.extend(_within(child, depth - 1))
        elif child.suffix.lower() in VIDEO_EXTENSIONS:
            found.append(child)
    return found


def _expand(item: str, base: Path, listed: bool) -> list[str]:
    """``item`` as Source.Path values: a list file's lines, a folder's sources, or itself."""
    text = item.strip()
    if "://" in text or is_device_index(text):
        return [text]
    path = Path(text).expanduser()
    if not path.is_absolute():
        path = base / path
    if path.is_file() and path.suffix.lower() in LIST_SUFFIXES and not listed:
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"cannot read the source list {path}: "
                            f"{getattr(exc, 'strerror', None) or exc}") from None
        entries = [line.strip() for line in lines]
        return [source for entry in entries if entry and not entry.startswith("#")
                for source in _expand(entry, path.parent, listed=True)]
    if path.is_dir() and not _is_sequence(path) and not _has_images(path):
        inside = _within(path)
        if inside:
            return [str(p) for p in inside]
    return [str(path)]  # a source, or something that fails in its run with one line


def _name(path: str) -> str:
    """The output folder name of a source: stem, folder name, or the URL as a name."""
    if "://" in path:
        text = path.split("://", 1)[1]
    elif is_device_index(path):
        text = f"device{path}"
    else:
        candidate = Path(path)
        text = candidate.stem if candidate.suffix.lower() in VIDEO_EXTENSIONS \
            else candidate.name
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "source"


def expand_sources(items: Iterable[str], base: Path | None = None) -> list[BatchSource]:
    """Every source that ``items`` name (see the module docstring), each with a unique
    output folder name, duplicates (the same path twice) removed."""
    base = base or Path.cwd()
    paths = list(dict.fromkeys(source for item in items
                               for source in _expand(item, base, listed=False)))
    taken = set(RESERVED)
    sources = []
    for path in paths:
        base = name = _name(path)
        copy = 1
        while name in taken:  # a later "clip-2" must not take an earlier clip's folder
            copy += 1
            name = f"{base}-{copy}"
        taken.add(name)
        sources.append(BatchSource(name, path))
    return sources


# -- one source, in a worker -----------------------------------------------------------------

def is_complete(out: Path, config: Config, identity: Identity | None) -> bool:
    """Whether ``out`` holds a finished run of ``config`` over the source as it is now,
    ``identity`` (:func:`~objecttracker.pipeline.headless.source_identity`): to skip on resume."""
    try:
        summary = read_own_yaml(out / SUMMARY)
    except UserError:
        return False
    from objecttracker.pipeline.headless import judge

    if not isinstance(summary, dict) or summary.get("end_reason") != "end_of_stream":
        return False
    try:
        if judge(EXIT_OK, summary, None).status != EXIT_OK:
            return False  # e.g. every detection failed: a failed run, run it again
    except (KeyError, TypeError, AttributeError):
        return False  # not a summary this version writes
    if summary.get("source_identity") != identity:
        return False  # the source changed since (or an older summary, which lacks it)
    recorded = flat_keys(summary.get("config") or {})
    wanted = config.flat()
    return all(recorded.get(key) == value for key, value in wanted.items()
               if key not in RUN_INDEPENDENT)


def _run_source(job: SourceJob, signals: StopSignals) -> SourceResult:
    """One source's run, as ``objecttracker --no-gui`` would do it (in a worker)."""
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    if job.model is None and not job.ship:
        return _run_in(job, job.out, {}, signals)
    with tempfile.TemporaryDirectory(prefix="objecttracker-batch-") as scratch:
        overrides = {}
        if job.model is not None:
            model = Path(scratch) / Path(job.config.settings.network.model).name
            model.write_bytes(job.model)
            overrides["Network.Model"] = str(model)
        out = Path(scratch) / "out" if job.ship else Path(job.out)
        result = _run_in(job, str(out), overrides, signals)
        result.line = result.line.replace(str(out), job.out)
        if job.ship and (out / SUMMARY).is_file():
            _as_driver_sees_it(out / SUMMARY, job)
            result.archive = _pack(out)
        return result


def _run_in(job: SourceJob, out: str, overrides: dict[str, Any],
            signals: StopSignals) -> SourceResult:
    """``job``'s run with its output in ``out`` and ``overrides`` on its configuration."""
    from objecttracker.pipeline.headless import run_headless

    result = SourceResult(job.source.name, job.source.path, job.out, EXIT_FAILED, "")
    try:
        config = job.config.with_overrides(
            {"Source.Path": job.source.path, "Logger.Path": out, **overrides}, origin=PROG)
        try:
            outcome = run_headless(config, signals=signals, progress=False)
        except UserError:
            signals.check()  # a step cut short by a stop signal is reported as the signal
            raise
    except UserError as exc:
        result.status, result.line = EXIT_BAD_INPUT, f"error: {exc}"
        return result
    except Interrupted as stop:
        result.status, result.line = stop.exit_status, stop.reason
        return result
    except Exception as exc:  # noqa: BLE001 - a bug in one run must not stop the batch
        result.line = f"error: internal error: {type(exc).__name__}: {exc}"
        return result
    summary = outcome.summary
    result.status, result.line = outcome.status, outcome.line
    for key in ("frames_in", "frames_out", "detections_run", "detection_errors",
                "fps_pipeline", "wall_seconds", "end_reason"):
        setattr(result, key, summary[key])
    return result


def _as_driver_sees_it(summary_path: Path, job: SourceJob) -> None:
    """A shipped run's summary with the driver's model and output paths, not the copies
    the worker ran on (so that it reads right, and a resume recognises it)."""
    summary = read_own_yaml(summary_path)
    if isinstance(summary.get("config"), dict):
        summary["config"]["Network"]["Model"] = job.config.settings.network.model
        summary["config"]["Logger"]["Path"] = job.out
    write_yaml(summary_path, summary)


def _pack(folder: Path) -> bytes:
    """``folder`` as a tar.gz, ``summary.yml`` last."""
    data = io.BytesIO()
    files = sorted((p for p in folder.rglob("*") if p.is_file()),
                   key=lambda p: (p.name == SUMMARY, p.as_posix()))
    with tarfile.open(fileobj=data, mode="w:gz") as tar:
        for path in files:
            tar.add(path, arcname=path.relative_to(folder).as_posix())
    return data.getvalue()


def _failed(job: SourceJob, exc: BaseException) -> SourceResult:
    """The row of a source whose job raised or whose worker died (``on_error``)."""
    detail = " ".join(str(exc).split())[:300] or "no message"
    return SourceResult(job.source.name, job.source.path, job.out, EXIT_FAILED,
                        f"error: its worker failed ({type(exc).__name__}: {detail}); run "
                        "the batch again to retry it")


def _publish(result: SourceResult) -> None:
    """Unpack a shipped output into its folder; a failure becomes the source's row."""
    archive, result.archive = result.archive, None
    if archive is None:
        return
    try:
        unpack_output(archive, Path(result.output))
    except (UserError, OSError, tarfile.TarError) as exc:
        result.status = EXIT_FAILED
        result.line = f"error: cannot publish its output in {result.output}: {exc}"


def unpack_output(archive: bytes, target: Path) -> None:
    """Publish a shipped run's output in ``target`` under the output-folder contract
    (:mod:`objecttracker.logger.folder`: claimed, marked incomplete, ``summary.yml`` written last)."""
    folder = OutputFolder(target)
    try:
        folder.begin()
        with tarfile.open(fileobj=io.BytesIO(archive), mode="r:gz") as tar:
            members = tar.getmembers()
            tar.extractall(target, members=[m for m in members if m.name != SUMMARY],
                           filter="data")
            summary = tar.extractfile(SUMMARY) if SUMMARY in tar.getnames() else None
            if summary is not None:
                write_atomic(target / SUMMARY, summary.read().decode("utf-8"))
    finally:
        folder.release()


run_source = interruptible(_run_source)


# -- the batch, in the driver ----------------------------------------------------------------

@dataclass
class BatchOutcome:
    """The results of a batch (every source: unfinished ones as ``not run``)."""

    results: list[SourceResult]
    seconds: float
    backend: str
    interrupted: Interrupted | KeyboardInterrupt | None = None

    @property
    def status(self) -> int:
        if self.interrupted is not None:
            return getattr(self.interrupted, "exit_status", EXIT_SIGINT)
        return EXIT_OK if all(r.succeeded for r in self.results) else EXIT_FAILED

    def counts(self) -> dict[str, int]:
        """How many sources ended each way (:data:`OUTCOMES`)."""
        return {name: sum(r.outcome == name for r in self.results) for name in OUTCOMES}


@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs: ``workers`` processes (default: one per core, at most one per
    source) or ``ray`` (an address, ``auto`` or ``local``), ``threads`` inference threads
    per run (default: the cores shared out), ``force`` re-runs complete sources, ``ship``
    sends the model with each job and brings each output back as an archive (for
    workers that do not share the driver's file system)."""

    workers: int | None = None
    ray: str | None = None
    threads: int | None = None
    force: bool = False
    ship: bool = False


def _not_complete(sources: Sequence[BatchSource], config: Config, output: Path,
                  force: bool) -> tuple[dict[str, SourceResult], list[BatchSource]]:
    """The sources already complete in ``output`` (their skipped rows) and the rest."""
    from objecttracker.pipeline.headless import source_identity

    skipped: dict[str, SourceResult] = {}
    todo = []
    for source in sources:
        out = output / source.name
        if not force and is_complete(out, config.with_overrides(
                {"Source.Path": source.path, "Logger.Path": str(out)}, origin=PROG),
                source_identity(source.path)):
            skipped[source.name] = SourceResult(
                source.name, source.path, str(out), SKIPPED,
                "complete already (--force runs it again)")
        else:
            todo.append(source)
    return skipped, todo


def _plan_jobs(todo: list[BatchSource], config: Config, output: Path,
               options: BatchOptions) -> tuple[list[SourceJob], BatchOptions, str]:
    """One job per source; the options with workers and threads resolved; the backend's
    name for the report."""
    cores = usable_cores()
    workers = max(1, min(options.workers or cores, len(todo) or 1))
    on_ray = options.ray is not None or ray_initialised()
    threads = options.threads
    if threads is None:
        threads = 1 if on_ray else max(1, cores // workers)
    values = dict(config.flat())
    network = config.settings.network
    if not network.threads and (on_ray or workers > 1 or threads != cores):
        values["Network.Threads"] = threads  # one worker alone keeps the auto choice
        if not network.workers:
            values["Network.Workers"] = 1  # the pool shares the cores out already
    model = _read_model(network.model) if options.ship and todo else None
    jobs = [SourceJob(source, str(output / source.name), values, config.source, model,
                      options.ship) for source in todo]
    backend = f"ray ({options.ray or 'initialised'})" if on_ray else \
        f"process pool ({workers} worker{'s' if workers > 1 else ''})"
    return jobs, replace(options, workers=workers, threads=threads), backend


def run_batch(sources: Sequence[BatchSource], config: Config, output: Path,
              options: BatchOptions = BatchOptions(), *, signals: StopSignals | None = None,
              progress: bool = True, **changes: Any) -> BatchOutcome:
    """Run every source of ``sources`` into ``output/NAME``; write ``batch.yml`` and
    ``batch.csv``; a source's failure is its row, not an exception.  ``changes`` are
    fields of :class:`BatchOptions` (``run_batch(..., workers=2)``).

    ``output`` is claimed first, as a single run claims its folder
    (:class:`~objecttracker.logger.folder.OutputFolder`: created, locked, checked), and
    held until the report is written: a second batch into it raises the one-line
    :class:`UserError` "output folder ... is in use by another objecttracker run"
    before it looks at any source."""
    options = replace(options, **changes)
    claim = OutputFolder(output, frame_files=False)  # never begun: only the lock
    try:
        return _run_claimed(sources, config, output, options, signals, progress)
    finally:
        claim.release()  # a folder it created and left empty (bad input) is removed


def _run_claimed(sources: Sequence[BatchSource], config: Config, output: Path,
                 options: BatchOptions, signals: StopSignals | None,
                 progress: bool) -> BatchOutcome:
    """:func:`run_batch` once ``output`` is claimed."""
    results, todo = _not_complete(sources, config, output, options.force)
    jobs, options, backend = _plan_jobs(todo, config, output, options)
    bar = ProgressBar(len(sources), enabled=progress, desc="batch", unit="source")
    for skipped in results.values():
        bar.update(count=1)
        bar.note(f"objecttracker: {skipped.name}: {skipped.line}")
    frames = 0
    started = time.monotonic()
    interrupted = None
    try:
        for result in run_jobs(run_source, jobs, workers=options.workers, ray=options.ray,
                               threads=options.threads, signals=signals, on_error=_failed):
            _publish(result)
            results[result.name] = result
            frames += result.frames_out
            bar.update(count=1)
            bar.note(f"objecttracker: [{len(results)}/{len(sources)}] {result.name}: "
                     f"{result.line}", postfix=f"{frames} frames")
    except Interrupt as stop:
        interrupted = stop.cause
        for result in stop.results:
            if result.name not in results:
                _publish(result)
                results[result.name] = result
    finally:
        bar.close()
    rows = [results.get(source.name) or SourceResult(
        source.name, source.path, str(output / source.name), NOT_RUN,
        "interrupted before it ran") for source in sources]
    outcome = BatchOutcome(rows, time.monotonic() - started, backend, interrupted)
    write_report(outcome, output)
    return outcome


def _read_model(path: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise UserError(f"model not found or unreadable: {path} "
                        f"({exc.strerror or exc})") from None


def write_report(outcome: BatchOutcome, output: Path) -> None:
    """``batch.yml`` (totals and one entry per source) and ``batch.csv`` (the rows);
    a report that cannot be written is a :class:`UserError`."""
    try:
        _write_report(outcome, output)
    except OSError as exc:
        raise UserError(f"cannot write the batch report in {output}: "
                        f"{exc.strerror or exc}") from None


def _write_report(outcome: BatchOutcome, output: Path) -> None:
    rows = [{key: value for key, value in asdict(result).items() if key in COLUMNS}
            for result in outcome.results]
    write_yaml(output / "batch.yml", {
        "sources": len(rows), **outcome.counts(),
        "exit_status": outcome.status,
        "wall_seconds": round(outcome.seconds, 3),
        "backend": outcome.backend,
        "results": rows})
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(output / "batch.csv", text.getvalue())


# -- command line ----------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0],
                           epilog="Exit status: 0 every source succeeded (or was skipped), "
                                  "1 a source failed, 2 bad input or DIR in use, 130 / 143 "
                                  "/ 129 interrupted (Ctrl-C / SIGTERM / SIGHUP).")
    parser.add_argument("sources", nargs="+", metavar="SOURCE",
                        help="video, image folder, MOT sequence or dataset folder, folder "
                             "of videos, URL, device, or a .txt/.lst list of these")
    parser.add_argument("--output", required=True, metavar="DIR",
                        help="one folder per source below DIR, plus batch.yml and batch.csv")
    parser.add_argument("--config", metavar="FILE",
                        help=f"configuration file (default: {DEFAULT_CONFIG.name})")
    parser.add_argument("--set", metavar="Section.Key=VALUE", action="append", default=[],
                        dest="overrides", help="override a config key (repeatable)")
    parser.add_argument("--workers", type=_positive_int,
                        help="local worker processes (default: the usable cores)")
    parser.add_argument("--ray", metavar="auto|local|ADDRESS",
                        help="run on Ray instead: auto joins a running cluster, local "
                             "starts a private one, or ray://HOST:PORT")
    parser.add_argument("--threads", type=_positive_int,
                        help="Network.Threads of every run (default: cores / workers; 1 "
                             "on Ray)")
    parser.add_argument("--ship", action="store_true",
                        help="with --ray, for workers without the driver's file system: "
                             "send the model with each job and bring each output back")
    parser.add_argument("--force", action="store_true",
                        help="run sources whose folder holds a complete run again")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {shown(text)}")
    return value


def main(argv: Sequence[str], signals: StopSignals) -> int:
    """``objecttracker batch``; returns the exit status (``UserError`` for bad input)."""
    args = build_parser().parse_args(argv)
    if args.workers and args.ray:
        raise UserError("--workers and --ray exclude each other")
    if args.ship and not args.ray:
        raise UserError("--ship is for Ray workers (--ray): local workers share the files")
    config = load_with_overrides(args.config or None, args.overrides)
    sources = expand_sources(args.sources)
    if not sources:
        raise UserError("no sources: the lists and folders given hold none")
    signals.check()
    options = BatchOptions(workers=args.workers, ray=args.ray, threads=args.threads,
                           force=args.force, ship=args.ship)
    outcome = run_batch(sources, config, Path(args.output), options, signals=signals,
                        progress=not args.no_progress)
    counts = ", ".join(f"{n} {name}" for name, n in outcome.counts().items() if n)
    print(f"objecttracker: batch of {len(sources)} sources ({counts}) in "
          f"{outcome.seconds:.1f} s on {outcome.backend}"
          + ("; interrupted" if outcome.interrupted is not None else "")
          + f"; report in {Path(args.output) / 'batch.yml'}", file=sys.stderr)
    return outcome.status
