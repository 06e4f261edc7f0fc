"""One headless run, start to end: the command line's run and every source of a batch.

:func:`run_headless` opens the run (:func:`objecttracker.pipeline.assembly.open_run`:
the output folder claimed, the pipeline and the writer built), writes the output and
returns the exit status with the one line that reports the run, so that the command
line (:mod:`objecttracker`) and the batch workers (:mod:`objecttracker.pipeline.batch`) cannot differ
in what they write or how they judge a run.
"""

from __future__ import annotations

from dataclasses import dataclass

from objecttracker.core.errors import UserError
from objecttracker.core.types import RunSummary
from objecttracker.logger.progress import ProgressBar
from objecttracker.pipeline.assembly import open_run
from objecttracker.pipeline.watchdog import StageStalled
from objecttracker.pipeline.config import Config
from objecttracker.pipeline.exits import EXIT_FAILED, EXIT_OK, EXIT_SIGINT
from objecttracker.pipeline.signals import Interrupted, StopSignals


@dataclass
class RunOutcome:
    """How a run ended: its exit status, its summary and the line that reports it."""

    status: int
    summary: RunSummary
    line: str  # without the "objecttracker: " prefix


def run_headless(config: Config, *, realtime: bool = False,
                 signals: StopSignals | None = None, progress: bool = True) -> RunOutcome:
    """Run ``config`` headless and write its output; bad input raises ``UserError``
    (nothing written), a stop signal during start-up raises ``Interrupted``."""
    signals = signals if signals is not None else StopSignals()
    logger = config.settings.logger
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
