"""One way to build a run: the output folder claimed, the parts opened, the pipeline
built, the writer ready — or, on any failure, everything undone in reverse order.

:func:`open_run` is what the command line, every batch worker (both through
:func:`objecttracker.pipeline.headless.run_headless`) and the GUI
(:func:`objecttracker.gui.worker.open_run`) call, so a run is assembled the same way
wherever it starts.  The order is the output contract's: a second run into a folder is
refused before any work, the source and the model are loaded next, and only then is
the folder cleared of an earlier run (by the writer).
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass
from typing import Callable

from objecttracker.camera.sources import FrameSource
from objecttracker.logger.folder import OutputFolder
from objecttracker.logger.writers import RunWriter
from objecttracker.network.base import Detector
from objecttracker.pipeline.config import Config
from objecttracker.pipeline.runner import Pipeline, open_parts
from objecttracker.pipeline.signals import StopSignals


@dataclass
class OpenedRun:
    """A pipeline ready to run and its writer (``None`` with ``Logger.Status: false``)."""

    pipeline: Pipeline
    writer: RunWriter | None


@dataclass(frozen=True)
class PartWrappers:
    """How a caller adapts the parts (the GUI records what the camera and the network
    deliver): a detector factory (one network thread) and wrappers applied after the
    detector's probe."""

    detector_factory: Callable[[Config], Detector] | None = None
    source: Callable[[FrameSource], FrameSource] | None = None
    detector: Callable[[Detector], Detector] | None = None


def open_run(config: Config, *, realtime: bool = False, keep_images: bool = False,
             wrappers: PartWrappers = PartWrappers(),
             signals: StopSignals | None = None) -> OpenedRun:
    """Claim the output folder, open the source and the detectors
    (:func:`~objecttracker.pipeline.runner.open_parts`), build the pipeline and the
    writer.  Bad input raises :class:`~objecttracker.core.errors.UserError` and a stop
    signal (checked between the steps) :class:`~objecttracker.pipeline.signals.Interrupted`,
    with nothing left open or claimed."""
    logger = config.settings.logger
    with ExitStack() as undo:
        folder = OutputFolder(logger.path, logger.frame_files) if logger.status else None
        if folder is not None:
            undo.callback(folder.release)
        if signals is not None:
            signals.check()
        parts = open_parts(config, realtime=realtime, wrap_source=wrappers.source,
                           detector_factory=wrappers.detector_factory,
                           wrap_detector=wrappers.detector)
        # The pipeline owns the parts from here: it closes them if it cannot be built.
        pipeline = Pipeline(config, realtime=realtime, parts=parts, keep_images=keep_images)
        undo.callback(pipeline.close)
        if signals is not None:
            signals.check()
        writer = RunWriter(folder, logger.frame_files) if folder is not None else None
        undo.pop_all()
    return OpenedRun(pipeline, writer)
