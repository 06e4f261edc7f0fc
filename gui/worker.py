"""The pipeline on a worker thread, and the keep-latest mailbox the GUI thread reads.

No Qt here.  :class:`PipelineWorker` owns one thread (``gui-pipeline``) that builds a
:class:`~objecttracker.pipeline.runner.Pipeline` (unless given one), calls ``Pipeline.run`` with the
run's writer and the :class:`Mailbox` as sinks, and closes the writer with the summary,
exactly as a headless run does.  Every :class:`~objecttracker.logger.writers.FrameResult` reaches the
writer, in that thread; the mailbox only keeps references to the *latest* results, so
the GUI, which drains it on a timer at screen pace, drops display frames and never
pipeline frames.  The GUI thread commands the pipeline only through the thread-safe
:meth:`PipelineWorker.request_detection`, :meth:`set_continuous` and :meth:`stop`.

Two wrappers feed the views that show what happens *before* the output:
:class:`RecordingSource` hands each frame the camera thread reads to the mailbox (the
Input view: the live input, which runs a buffer ahead of the output), and
:class:`RecordingDetector` each key frame with its raw detections (the Network view).
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence, cast

import numpy as np

from objecttracker.camera.sources import FrameSource, start_at
from objecttracker.core.errors import UserError
from objecttracker.core.types import Detection, FrameResult, RunSummary
from objecttracker.logger.writers import RunWriter
from objecttracker.network.base import Detector
from objecttracker.pipeline.config import Config
from objecttracker.pipeline.continuation import (Segment, continue_run, merged_summary,
                                                 segment_after)

#: Seconds of results the running FPS figures average over.
RATE_WINDOW = 2.0
#: Recent detections the running network FPS averages over.
NETWORK_WINDOW = 10
#: Names of the threads a worker starts (its own, then the pipeline's).
THREAD_NAME = "gui-pipeline"


@dataclass(frozen=True)
class NetworkOutput:
    """One detector run: the key frame (by reference, never modified) and its detections."""

    index: int | None
    image: np.ndarray
    detections: list[Detection]
    seconds: float


class RecordingDetector(Detector):
    """The configured detector, reporting each run's output to ``listener``."""

    def __init__(self, inner: Detector,
                 listener: Callable[[NetworkOutput], None] | None = None) -> None:
        self.inner = inner
        self.listener = listener

    @property
    def input_sizes(self) -> tuple[int, ...]:
        return self.inner.input_sizes

    @property
    def own_side(self) -> int | None:
        return self.inner.own_side

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        return self.detect_at(frame, frame_index, None)

    def detect_at(self, frame: np.ndarray, frame_index: int | None,
                  size: int | None) -> list[Detection]:
        started = time.perf_counter()
        detections = self.inner.detect_at(frame, frame_index, size)
        listener = self.listener
        if listener is not None:
            listener(NetworkOutput(frame_index, frame, list(detections),
                                   time.perf_counter() - started))
        return detections

    def warm_up(self, frame: np.ndarray) -> None:
        self.inner.warm_up(frame)  # (not reported: no source frame)

    def close(self) -> None:
        self.inner.close()


class RecordingSource(FrameSource):
    """A frame source that also hands every frame it delivers to ``listener``."""

    def __init__(self, inner: FrameSource,
                 listener: Callable[[int, np.ndarray], None] | None = None) -> None:
        self.inner = inner
        self.info = inner.info
        self.listener = listener
        self._count = inner.info.first_index - 1

    @property
    def reconnects(self) -> int:  # type: ignore[override]
        return self.inner.reconnects

    def read(self) -> np.ndarray | None:
        frame = self.inner.read()
        if frame is not None:
            self._count += 1  # the source position: the camera thread's frame index
            listener = self.listener
            if listener is not None:
                listener(self._count, frame)
        return frame

    def close(self) -> None:
        self.inner.close()


@dataclass(frozen=True)
class CameraFrame:
    """The newest frame from the camera (by reference, never modified)."""

    index: int
    image: np.ndarray


@dataclass(frozen=True)
class Status:
    """The figures of the status line."""

    state: str  # starting | running | finished | failed
    frame: int  # index of the latest result (0: none yet)
    total: int | None
    frames_out: int
    dropped: int
    detections: int
    fps_network: float
    fps_tracker: float
    fps_pipeline: float
    regime: str
    buffer_len: int
    end_reason: str | None = None
    error: str | None = None


@dataclass(frozen=True)
class Snapshot:
    """What the GUI thread needs for one refresh; ``seq`` changes with every new result."""

    seq: int
    camera: CameraFrame | None  # newest input frame (Input view)
    latest: FrameResult | None  # newest result with an image (Output view)
    tracker: FrameResult | None  # newest result carried by the trackers (Tracker view)
    network: NetworkOutput | None  # newest detector output (Network view)
    status: Status
    summary: RunSummary | None = None
    config: Config | None = None  # the settings the pipeline runs with now
    notice: tuple[int, str] | None = None  # (number, text): a change that was refused


class Mailbox:
    """Latest results and running counters, written by the pipeline, read by the GUI.

    :meth:`result` is a sink of ``Pipeline.run`` (the worker thread), :meth:`camera`
    the source's listener (the camera thread) and :meth:`network` the detector's (the
    network thread); they only store references and count, under one lock, so they
    cost the pipeline next to nothing.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._seq = 0
        self._camera: CameraFrame | None = None
        self._latest: FrameResult | None = None
        self._tracker: FrameResult | None = None
        self._network: NetworkOutput | None = None
        self._last: FrameResult | None = None
        self._state = "starting"
        self._total: int | None = None
        self._frames_out = 0
        self._dropped = 0
        self._detections = 0
        self._detection_seconds: deque[float] = deque(maxlen=NETWORK_WINDOW)
        self._times: deque[tuple[float, bool]] = deque()  # (monotonic, processed)
        self._started_at = time.monotonic()
        self._summary: RunSummary | None = None
        self._error: str | None = None
        self._config: Config | None = None
        self._notice: tuple[int, str] | None = None

    # -- writers (pipeline side) -------------------------------------------------------
    def started(self, total: int | None) -> None:
        with self._lock:
            self._state, self._total = "running", total
            self._started_at = time.monotonic()
            self._seq += 1

    def result(self, result: FrameResult) -> None:
        """Sink: keep a reference to ``result`` (called for every frame, in order)."""
        now = time.monotonic()
        processed = result.source != "dropped"
        with self._lock:
            self._seq += 1
            self._frames_out += 1
            self._last = result
            if processed and result.image is not None:
                self._latest = result
                if result.source == "tracker":
                    self._tracker = result
            else:
                self._dropped += 1
            self._times.append((now, processed))
            while self._times and self._times[0][0] < now - RATE_WINDOW:
                self._times.popleft()

    def camera(self, index: int, image: np.ndarray) -> None:
        """Source listener: keep the newest input frame."""
        with self._lock:
            self._seq += 1
            self._camera = CameraFrame(index, image)

    def network(self, output: NetworkOutput) -> None:
        """Detector listener: keep the latest key frame and its detections."""
        with self._lock:
            self._seq += 1
            self._network = output
            self._detections += 1
            self._detection_seconds.append(output.seconds)

    def running_with(self, config: Config) -> None:
        """The pipeline runs with ``config`` from now on (a segment began)."""
        with self._lock:
            self._seq += 1
            self._config = config

    def refused(self, message: str) -> None:
        """A settings change could not be applied; the run goes on as it was."""
        with self._lock:
            self._seq += 1
            number = self._notice[0] + 1 if self._notice else 1
            self._notice = (number, message)

    def finished(self, summary: RunSummary | None, error: str | None) -> None:
        with self._lock:
            self._seq += 1
            self._state = "failed" if error else "finished"
            self._summary, self._error = summary, error

    # -- reader (GUI side) -------------------------------------------------------------
    @property
    def detections(self) -> int:
        """Detector runs so far."""
        with self._lock:
            return self._detections

    def snapshot(self) -> Snapshot:
        with self._lock:
            return Snapshot(self._seq, self._camera, self._latest, self._tracker,
                            self._network, self._status(), self._summary, self._config,
                            self._notice)

    def _status(self) -> Status:
        summary = self._summary
        last = self._last
        if summary is not None:  # the run's own figures once it has ended
            fps_network, fps_tracker = summary["fps_network"], summary["fps_tracker"]
            fps_pipeline = summary["fps_pipeline"]
        else:
            now = time.monotonic()
            span = min(RATE_WINDOW, max(1e-6, now - self._started_at))
            recent = [processed for t, processed in self._times if t >= now - RATE_WINDOW]
            fps_pipeline = len(recent) / span
            fps_tracker = sum(recent) / span
            busy = sum(self._detection_seconds)
            fps_network = len(self._detection_seconds) / busy if busy > 0 else 0.0
        return Status(
            state=self._state, frame=last.index if last else 0, total=self._total,
            frames_out=self._frames_out, dropped=self._dropped,
            detections=self._detections, fps_network=float(fps_network),
            fps_tracker=float(fps_tracker), fps_pipeline=float(fps_pipeline),
            regime=last.regime if last else "-", buffer_len=last.buffer_len if last else 0,
            end_reason=summary["end_reason"] if summary else None, error=self._error)


@dataclass
class OpenedRun:
    """A pipeline ready to run, its writer (``None`` with ``Logger.Status: false``) and
    the wrappers that report the camera's frames and the network's output."""

    pipeline: Any  # pipeline.runner.Pipeline
    writer: RunWriter | None
    source: RecordingSource
    recorder: RecordingDetector

    def attach(self, mailbox: Mailbox) -> None:
        self.source.listener = mailbox.camera
        self.recorder.listener = mailbox.network


def open_run(config: Config, *, realtime: bool = False,
             detector_factory: Callable[[Config], Detector] | None = None,
             start_frame: int = 1) -> OpenedRun:
    """Build a pipeline and its writer as a headless run does (bad input: ``UserError``);
    ``start_frame`` > 1 starts the source there (a seek).

    The GUI runs without the look-ahead: it would hold every frame after a key frame
    until the next detection, so a paused or stepped source would not show its newest
    frames (``Tracker.Lookahead: false`` is in the run's summary)."""
    from objecttracker.pipeline.assembly import PartWrappers
    from objecttracker.pipeline.assembly import open_run as open_pipeline_run
    from objecttracker.pipeline.runner import build_detector

    config = config.with_overrides({"Tracker.Lookahead": False}, origin="GUI")
    wrappers = PartWrappers(
        detector_factory=detector_factory or build_detector,  # one network thread
        source=lambda opened: RecordingSource(start_at(opened, start_frame)),
        detector=RecordingDetector)
    opened = open_pipeline_run(config, realtime=realtime, keep_images=True, wrappers=wrappers)
    pipeline = opened.pipeline
    return OpenedRun(pipeline, opened.writer, cast(RecordingSource, pipeline.source),
                     cast(RecordingDetector, pipeline.detector))


@dataclass
class _Controls:
    """The GUI's commands, kept until the pipeline exists and applied to it then."""

    continuous: bool
    paused: bool = False
    speed: float | None = None  # files: times the source's rate; None: as fast as possible
    steps: int = 0
    run_now: int = 0
    stop_reason: str | None = None
    next_config: Config | None = None  # settings to go on with from the next frame
    pipeline: Any = None

    def apply(self, pipeline: Any, *, first: bool = True) -> None:
        """Hand the commands to ``pipeline``, the run's first or a continuing one."""
        pipeline.set_detection_enabled(self.continuous)
        pipeline.set_playback(paused=self.paused, speed=self.speed)
        if self.paused and first:  # paused from the start: the first frame still shows
            self.steps = max(self.steps, 1)
        for _ in range(self.steps):
            pipeline.step()
        for _ in range(self.run_now):
            pipeline.request_detection()
        if self.stop_reason is not None:
            pipeline.stop(self.stop_reason)
        elif self.next_config is not None:
            pipeline.hand_over()
        self.steps = self.run_now = 0
        self.pipeline = pipeline


@dataclass(frozen=True)
class WorkerOptions:
    """How a :class:`PipelineWorker` runs: ``realtime`` as ``--realtime``; ``continuous``
    the initial *Run continuous*; ``detector_factory`` replaces
    :func:`objecttracker.pipeline.runner.build_detector`; ``extra_sinks`` get every
    result in the worker thread after the writer; ``start_frame`` > 1 seeks there;
    ``speed`` plays a file at that many times its frame rate (``None``: as fast as
    possible); ``paused`` starts paused."""

    realtime: bool = False
    continuous: bool = True
    detector_factory: Callable[[Config], Detector] | None = None
    extra_sinks: Sequence[Callable[[FrameResult], None]] = ()
    start_frame: int = 1
    speed: float | None = None
    paused: bool = False


@dataclass
class _Outcome:
    """How a run (or one of its segments) ended: its summary and its error
    (``user``: one the user can fix; ``write_failed``: the output cannot be kept)."""

    summary: RunSummary | None = None
    error: str | None = None
    user: bool = False
    write_failed: bool = False

    def failed(self, message: str, *, user: bool = False, replace: bool = False) -> None:
        """Record ``message`` as the error (the first one, unless ``replace``)."""
        if self.error is None or replace:
            self.error, self.user = message, user


class PipelineWorker:
    """One run of the pipeline on its own thread, commanded from the GUI thread.

    ``opened`` is a run already built by :func:`open_run` (the command line builds the
    first run before the window opens, so bad input exits with status 2 as headless);
    otherwise the worker thread builds one from ``config`` and reports a failure in
    the mailbox.  ``extra_sinks`` are called with every result after the writer, in the
    worker thread (tests record results with it).
    """

    def __init__(self, config: Config, *, opened: OpenedRun | None = None,
                 options: WorkerOptions = WorkerOptions(), **changes: Any) -> None:
        """``options`` with ``changes`` to its fields."""
        options = replace(options, **changes)
        self.config = config
        self.realtime = options.realtime
        self.start_frame = options.start_frame
        self.mailbox = Mailbox()
        self.summary: RunSummary | None = None
        self.error: str | None = None
        self.error_is_user = False
        self._opened = opened
        self._detector_factory = options.detector_factory
        self._extra_sinks = list(options.extra_sinks)
        self._lock = threading.Lock()
        self._controls = _Controls(options.continuous, paused=options.paused,
                                   speed=options.speed)
        self._thread = threading.Thread(target=self._body, name=THREAD_NAME, daemon=True)

    # -- commands (any thread) ---------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def request_detection(self) -> None:
        """*Run now*: one detection on the newest untracked frame; never blocks."""
        with self._lock:
            if self._controls.pipeline is not None:
                self._controls.pipeline.request_detection()
            else:
                self._controls.run_now += 1

    def set_continuous(self, enabled: bool) -> None:
        """*Run continuous*: scheduled detection on or off (tracking goes on)."""
        with self._lock:
            self._controls.continuous = enabled
            if self._controls.pipeline is not None:
                self._controls.pipeline.set_detection_enabled(enabled)

    @property
    def continuous(self) -> bool:
        with self._lock:
            return self._controls.continuous

    def set_paused(self, paused: bool) -> None:
        """Pause the source (the pipeline finishes the frames it holds) or play on."""
        self._set_playback(paused=paused)

    def set_speed(self, speed: float | None) -> None:
        """Files: deliver frames at ``speed`` times the source's rate, or (``None``) as
        fast as possible."""
        self._set_playback(speed=speed)

    def _set_playback(self, **changes: Any) -> None:
        """Record a playback setting and hand both to the pipeline once it exists."""
        with self._lock:
            controls = self._controls
            for name, value in changes.items():
                setattr(controls, name, value)
            if controls.pipeline is not None:
                controls.pipeline.set_playback(paused=controls.paused, speed=controls.speed)

    @property
    def speed(self) -> float | None:
        """The speed asked for (times the source's rate; ``None``: the fastest)."""
        with self._lock:
            return self._controls.speed

    @property
    def read_period(self) -> float | None:
        """Seconds between the running pipeline's reads of the source (``None``: not
        paced, or no pipeline yet)."""
        with self._lock:
            pipeline = self._controls.pipeline
        return pipeline.read_period if pipeline is not None else None

    def opened_info(self) -> Any:
        """The opened source's :class:`~objecttracker.camera.sources.SourceInfo` (size,
        frame rate), or ``None`` before the source is open."""
        with self._lock:
            pipeline = self._controls.pipeline
        return pipeline.source.info if pipeline is not None else None

    @property
    def paused(self) -> bool:
        with self._lock:
            return self._controls.paused

    def change_settings(self, config: Config) -> None:
        """Go on with ``config`` from the next frame: the running pipeline ends on a
        frame boundary and the next one continues its source, tracks and output
        (:mod:`objecttracker.pipeline.continuation`); never blocks.  A change that
        cannot be applied is reported by :meth:`Mailbox.refused` and the run goes on."""
        with self._lock:
            self._controls.next_config = config
            if self._controls.pipeline is not None and self._controls.stop_reason is None:
                self._controls.pipeline.hand_over()

    def step(self) -> None:
        """While paused: one more frame from the source."""
        with self._lock:
            if self._controls.pipeline is not None:
                self._controls.pipeline.step()
            else:
                self._controls.steps += 1

    def stop(self, reason: str = "stopped") -> None:
        """End the run: ``stopped`` (window closed, restart), ``interrupted`` or
        ``terminated`` (signals); the reason becomes the summary's ``end_reason``."""
        with self._lock:
            if self._controls.stop_reason is None:
                self._controls.stop_reason = reason
            pipeline = self._controls.pipeline
            if pipeline is not None:
                pipeline.stop(self._controls.stop_reason)
        if not self._thread.is_alive() and self._thread.ident is None \
                and self._opened is not None:  # never started: release what it holds
            opened, self._opened = self._opened, None
            opened.pipeline.close()
            if opened.writer is not None:
                opened.writer.abandon()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the thread (the pipeline's threads end before it); True if it ended."""
        if self._thread.ident is not None:
            self._thread.join(timeout)
        return not self._thread.is_alive()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # -- the worker thread -------------------------------------------------------------
    def _body(self) -> None:
        """Open and run; whatever goes wrong, the mailbox ends ``finished`` or ``failed``."""
        try:
            self._run()
        except BaseException:  # noqa: BLE001 - a bug on the finish path: shown as failed
            self._fail(traceback.format_exc())

    def _run(self) -> None:
        try:
            opened = self._opened or open_run(self.config, realtime=self.realtime,
                                              detector_factory=self._detector_factory,
                                              start_frame=self.start_frame)
        except UserError as exc:
            self._fail(str(exc), user=True)
            return
        except Exception:  # noqa: BLE001 - a bug: shown with its traceback
            self._fail(traceback.format_exc())
            return
        self._opened = None
        pipeline, writer = opened.pipeline, opened.writer
        opened.attach(self.mailbox)
        self.mailbox.running_with(pipeline.config)
        with self._lock:
            self._controls.apply(pipeline)
        total = pipeline.total_frames  # counted from the first frame read: a seek's
        first = opened.source.info.first_index
        self.mailbox.started(first - 1 + total if total is not None else None)
        sinks = ([writer.write_frame] if writer else []) + [self.mailbox.result,
                                                            *self._extra_sinks]
        outcome = self._run_segments(pipeline, sinks)
        if writer is not None:
            self._close_writer(writer, outcome)
        self.summary, self.error, self.error_is_user = \
            outcome.summary, outcome.error, outcome.user
        self.mailbox.finished(outcome.summary, outcome.error)

    def _run_segments(self, pipeline: Any, sinks: list[Callable[[FrameResult], None]]
                      ) -> _Outcome:
        """Run ``pipeline`` and every one that continues it after a settings change."""
        segments: list[Segment] = []
        segment = Segment(pipeline.source.info.first_index, {}, {})
        while True:
            outcome = self._run_one(pipeline, sinks)
            segments.append(replace(segment, summary=outcome.summary))
            outcome.summary = merged_summary(segments)
            if outcome.error is not None or not pipeline.handed_over:
                return outcome
            with self._lock:
                config, self._controls.next_config = self._controls.next_config, None
            following = self._next_pipeline(pipeline, config or pipeline.config, outcome)
            if following is None:
                pipeline.close()
                return outcome
            segment = segment_after(pipeline, following, {})
            pipeline = following

    def _run_one(self, pipeline: Any, sinks: list[Callable[[FrameResult], None]]) -> _Outcome:
        """One segment: its summary, and what went wrong."""
        outcome = _Outcome()
        try:
            outcome.summary = pipeline.run(sinks)
        except OSError as exc:  # a writer failed (disk full, folder removed)
            outcome.failed(self._cannot_write(exc), user=True)
            outcome.write_failed = True
        except UserError as exc:
            outcome.failed(str(exc), user=True)
        except BaseException as exc:  # noqa: BLE001 - reported in the window and on exit
            outcome.failed(f"{type(exc).__name__}: {exc}")
        if outcome.summary is None:
            outcome.summary = pipeline.summary()
        return outcome

    def _next_pipeline(self, previous: Any, config: Config, outcome: _Outcome) -> Any | None:
        """The pipeline that continues ``previous`` with ``config`` — or, when that
        cannot be built, with ``previous``'s own settings (the refusal is in the
        mailbox); ``None``, with ``outcome`` failed, if not even that can be built."""
        config = config.with_overrides({"Tracker.Lookahead": False}, origin="GUI")
        for attempt in (config, previous.config):
            try:
                following = continue_run(previous, attempt,
                                         detector_factory=self._detector_factory,
                                         wrap_detector=RecordingDetector)
            except UserError as exc:
                self.mailbox.refused(str(exc))
                continue
            except Exception:  # noqa: BLE001 - a bug: the run fails, with its traceback
                outcome.failed(traceback.format_exc())
                return None
            cast(RecordingDetector, following.detector).listener = self.mailbox.network
            self.mailbox.running_with(following.config)
            with self._lock:
                self._controls.apply(following, first=False)
            return following
        outcome.failed("the run cannot go on with its own settings", user=True)
        return None

    def _cannot_write(self, exc: OSError) -> str:
        return f"cannot write output in {self.config.settings.logger.path}: " \
               f"{exc.strerror or exc}"

    def _close_writer(self, writer: RunWriter, outcome: _Outcome) -> None:
        """Finish the output with the run's summary (or throw it away when writing
        failed); a failure here is the run's error."""
        if outcome.write_failed:
            writer.abandon()
            return
        try:
            writer.close(outcome.summary)
        except OSError as exc:
            outcome.failed(self._cannot_write(exc), user=True, replace=True)
        except Exception as exc:  # noqa: BLE001 - a bug: the run failed, say so
            outcome.failed(f"cannot finish the output: {type(exc).__name__}: {exc}",
                           replace=True)

    def _fail(self, message: str, user: bool = False) -> None:
        self.error, self.error_is_user = message, user
        self.mailbox.finished(self.summary, message)
