"""The pipeline: builds the stages from a config and runs the Camera, Network and Tracker
threads around one :class:`~objecttracker.pipeline.buffer.DelayedRealTimeBuffer`.

The calling thread is the consumer: it receives every frame's result, in order, and
hands it to the sinks (writers, progress bar, later the GUI).  Each worker thread
keeps its own counters and exposes them only after it has been joined, so no mutable
state is shared outside the buffer.  An exception in any thread aborts the buffer,
which wakes every other stage; the run then ends with that error, after the results
already made were delivered.
"""

from __future__ import annotations

import functools
import os
import threading
import time
import traceback
from contextlib import ExitStack, nullcontext
from dataclasses import dataclass
from typing import Callable

import numpy as np

from objecttracker.camera.sources import (STREAM_TIMEOUT_MS, FrameSource, SourceReadError,
                                         open_source)
from objecttracker.core.errors import ConfigError, UserError
from objecttracker.core.types import Detection, FrameResult, RunSummary
from objecttracker.network.base import Detector, sanitize_detections
from objecttracker.network.common import NetworkDetector
from objecttracker.network.ladder import AUTO_SIZE, SizeLadder, default_ladder
from objecttracker.network.registry import create_detector
from objecttracker.pipeline.buffer import NOTHING_YET, DelayedRealTimeBuffer
from objecttracker.pipeline.watchdog import StageStalled
from objecttracker.pipeline.config import (Config, check_run_settings, detector_settings,
                                           tracker_settings)
from objecttracker.pipeline.policies import TRACK_LOST, TRACK_WEAK, thumbnail
from objecttracker.pipeline.scheduler import InputSizing
from objecttracker.pipeline.regime import Regime, RegimeController, regime_thresholds
from objecttracker.pipeline.schedulers import lookahead_frames, make_policy, scheduler_spec
from objecttracker.pipeline.signals import SIGNAL_POLL, Interrupted, StopSignals
from objecttracker.pipeline.slots import FrameSlot
from objecttracker.tracker.lookahead import LookaheadBridge
from objecttracker.tracker.multi import MOTION_ONLY, MultiObjectTracker, VisualFactory
from objecttracker.tracker.single import validate_tracker

ResultSink = Callable[[FrameResult], None]
#: ``Network.Workers: 0`` runs at most this many network threads.
MAX_AUTO_WORKERS = 4
#: The end reason of a run stopped by :meth:`Pipeline.hand_over`: its parts live on.
HANDOVER = "handover"
#: Seconds the stages get to finish their frame after the run ends or is stopped, after
#: a second stop signal, and after the watchdog fired; a stage still inside a library
#: call then is abandoned (``abandoned_stages`` in the summary).
STOP_GRACE, HURRIED_GRACE, STUCK_STAGE_GRACE = 10.0, 1.0, 2.0


def lookahead_horizon(config: Config) -> int:
    """Most results the look-ahead holds (:func:`lookahead_frames`)."""
    return lookahead_frames(config.settings)


def usable_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def network_workers(config: Config, *, live: bool) -> int:
    """``Network.Workers``, with 0 (auto) resolved.

    Auto runs one network thread per core (at most :data:`MAX_AUTO_WORKERS`) where
    throughput is all that counts: a batch run with ``every_frame`` and one input
    side. Each detects a different frame on one inference thread, which on 2 cores
    gave 1.3-1.6x the frames per second of one detector on both cores
    (docs/performance.md). Elsewhere one thread: a live run wants each frame's
    detection soon, not more of them; sparse schedulers keep the network mostly idle;
    ``InputSize: auto`` learns one set of costs.
    """
    workers = config.settings.network.workers
    if workers:
        return workers
    if live or not scheduler_spec(config.settings).every_frame \
            or config.settings.network.input_size == AUTO_SIZE:
        return 1
    return max(1, min(usable_cores(), MAX_AUTO_WORKERS))


def inference_threads(config: Config, workers: int = 1) -> int:
    """``Network.Threads``, with 0 (auto) resolved, for each of ``workers`` network threads.

    With ``every_frame`` the detector is the bottleneck, so one network thread gets the
    backend's default (every core) and several share the cores; with a detection
    every few frames it gets one core fewer than the process has, so the camera and
    the visual trackers keep one while it runs (on 2 cores interval 4 MOSSE ran about
    1.25x faster than on both cores spinning, and within noise of both without
    spinning: docs/performance.md, the suite's overlap table).
    """
    threads = config.settings.network.threads
    if threads:
        return threads
    if workers > 1:
        return max(1, usable_cores() // workers)
    if scheduler_spec(config.settings).every_frame:
        return 0
    return max(1, usable_cores() - 1)


def spin_wait(config: Config) -> bool:
    """``Network.SpinWait``, with ``auto`` resolved: spin only when the detector runs on
    every frame, back to back, and never waits for the other stages."""
    value = config.settings.network.spin_wait
    return scheduler_spec(config.settings).every_frame if value == "auto" else bool(value)


def build_detector(config: Config, workers: int = 1) -> Detector:
    """The detector the config asks for (errors are :class:`UserError`), for one of
    ``workers`` network threads; with ``Network.InputSize: auto``, a
    :class:`~objecttracker.network.ladder.SizeLadder`."""
    def build_at(side: int | None) -> Detector:
        return create_detector(detector_settings(
            config, input_size=side, threads=inference_threads(config, workers),
            spin_wait=spin_wait(config)))

    network = config.settings.network
    if network.input_size != AUTO_SIZE:
        return build_at(network.input_size)  # type: ignore[arg-type]
    own = build_at(None)
    own_side = own.input_size if isinstance(own, NetworkDetector) else None
    if own_side is None:  # a detections file: nothing to resize
        return own
    sizes = tuple(network.input_sizes or default_ladder(own_side))
    try:
        ladder = SizeLadder.build(sizes, own_side,
                                  lambda side: own if side == own_side else build_at(side))
    except BaseException:
        own.close()  # not a rung yet when a smaller side failed to build
        raise
    if own_side not in sizes:
        own.close()
    return ladder


def probe_detector(detector: Detector, size: tuple[int, int] | None, model: str) -> None:
    """Run ``detector`` once on a blank frame of the source's ``(width, height)`` (at
    every input side it has), so a model that cannot run on these frames (wrong input
    channels or type, a second input) is one :class:`UserError` before the run, not an
    error on every key frame."""
    width, height = size or (640, 480)
    try:
        for side in detector.input_sizes or (None,):
            detector.detect_at(np.zeros((height, width, 3), np.uint8), 0, side)
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - runtimes raise their own types
        reason = " ".join(str(exc).split())
        raise UserError(f"model {model} cannot run on this source's {width}x{height} "
                        f"frames: {type(exc).__name__}: {reason[:300]}") from None


def build_tracker(config: Config, lib: str, kind: str,
                  visual_factory: VisualFactory | None = None) -> MultiObjectTracker:
    """The multi-object tracker the config asks for (lib/kind already validated)."""
    return MultiObjectTracker(tracker_settings(config), visual_factory=visual_factory,
                              lib=lib, kind=kind)


class _Stage(threading.Thread):
    """A pipeline thread that turns any exception into an abort of the whole run."""

    def __init__(self, name: str, buffer: DelayedRealTimeBuffer,
                 body: Callable[[], None], finish: Callable[[], None] | None = None) -> None:
        super().__init__(name=name, daemon=True)
        self._buffer, self._body, self._finish = buffer, body, finish
        self.error: BaseException | None = None
        self.error_traceback = ""

    def run(self) -> None:
        try:
            self._body()
        except BaseException as exc:  # noqa: BLE001 - reported by the consumer
            self.error = exc
            self.error_traceback = traceback.format_exc()
            self._buffer.abort(f"error in {self.name} thread: {exc}")
        finally:
            if self._finish is not None:
                self._finish()


@dataclass
class _Counters:
    frames: int = 0
    busy_seconds: float = 0.0


@dataclass
class _NetworkWorker:
    """What one network thread owns: its detector and its counters."""

    detector: Detector
    counters: _Counters


def tracker_kind(config: Config) -> tuple[str, str]:
    """``(lib, kind)`` of the configured visual tracker, validated (``UserError``)."""
    tracker = config.settings.tracker
    if tracker.type.upper() == MOTION_ONLY:
        return tracker.lib.lower(), MOTION_ONLY
    return validate_tracker(tracker.lib, tracker.type)


@dataclass
class RunParts:
    """What a run is built from: its frame source and one detector per network thread;
    a run that goes on from one :meth:`Pipeline.hand_over` ended also has its tracker
    (the tracks and their IDs) and, with the same detectors, the input sides' measured
    costs (not measured again)."""

    source: FrameSource
    detectors: list[Detector]
    tracker: MultiObjectTracker | None = None
    input_costs: dict[int, float] | None = None


def open_parts(config: Config, *, realtime: bool = False, source: FrameSource | None = None,
               detector: Detector | None = None,
               wrap_source: Callable[[FrameSource], FrameSource] | None = None,
               detector_factory: Callable[[Config], Detector] | None = None,
               wrap_detector: Callable[[Detector], Detector] | None = None) -> RunParts:
    """The settings checked, the source opened and the detectors built and probed, in
    that order; whatever was opened is closed again when a later step fails.

    ``source`` and ``detector`` are used as given (a given detector, or one from
    ``detector_factory``, runs on one network thread whatever ``Network.Workers`` says:
    a detector object is not safe to share between threads); otherwise the configured
    ones are built, one per network thread (:func:`network_workers`).  ``wrap_source``
    and ``wrap_detector`` wrap them after the probe (the GUI's recorders).
    """
    check_run_settings(config)
    tracker_kind(config)
    settings = config.settings
    with ExitStack() as undo:
        if source is None:
            source = open_source(settings.source.path, fps=settings.source.fps,
                                 reconnect=settings.source.reconnect)
        undo.callback(source.close)
        if wrap_source is not None:
            source = wrap_source(source)
        if detector is not None:
            detectors = [detector]
            undo.callback(detector.close)
        else:
            detectors = open_detectors(config, live=source.info.is_live or realtime,
                                       size=source.info.size,
                                       detector_factory=detector_factory)
            for built in detectors:
                undo.callback(built.close)
        if wrap_detector is not None:
            detectors = [wrap_detector(d) for d in detectors]
        undo.pop_all()
    return RunParts(source, detectors)


def open_detectors(config: Config, *, live: bool, size: tuple[int, int] | None,
                   detector_factory: Callable[[Config], Detector] | None = None
                   ) -> list[Detector]:
    """The run's detectors, one per network thread (one from ``detector_factory``),
    the first probed on frames of ``size``; on failure those built are closed again."""
    count = 1 if detector_factory else network_workers(config, live=live)
    with ExitStack() as undo:
        detectors: list[Detector] = []
        for _ in range(count):
            built = detector_factory(config) if detector_factory \
                else build_detector(config, count)
            undo.callback(built.close)
            detectors.append(built)
        probe_detector(detectors[0], size, config.settings.network.model)
        undo.pop_all()
    return detectors


class Pipeline:
    """One run of the tracking pipeline over one source.

    ``realtime`` replays a file at its frame rate as a live camera would deliver it.
    ``parts`` are the source and detectors to run (:func:`open_parts`, which
    :func:`objecttracker.pipeline.assembly.open_run` calls); without them the pipeline
    opens its own, with ``source`` and ``detector`` as given (tests wrap the real
    detector this way).
    ``keep_images``: results carry their frame (``FrameResult.image``) for display
    sinks; without it a frame's image is released as soon as the tracker is done.
    Without a tracker in ``parts`` the configured one is built.
    """

    def __init__(self, config: Config, *, realtime: bool = False,
                 detector: Detector | None = None, source: FrameSource | None = None,
                 parts: RunParts | None = None, visual_factory: VisualFactory | None = None,
                 keep_images: bool = False) -> None:
        if parts is None:
            parts = open_parts(config, realtime=realtime, source=source, detector=detector)
        self.config = config
        settings = self.settings = config.settings
        self.visual_factory = visual_factory
        self.keep_images = keep_images
        self.tracker = parts.tracker  # built by the tracker thread when not given
        self.realtime = realtime
        # From here on the pipeline owns the parts: close() releases them.
        self.source: FrameSource = parts.source
        self._workers = [_NetworkWorker(d, _Counters()) for d in parts.detectors]
        self.detector = self._workers[0].detector
        try:
            self.tracker_lib, self.tracker_type = tracker_kind(config)
            info = self.source.info
            self.live = info.is_live or realtime
            self.pace_source = realtime and not info.is_live
            enabled = settings.tracker.regime.enabled
            self.regime_enabled = self.live if enabled == "auto" else bool(enabled)
            self.regime_fps = self._regime_thresholds(info.fps)
            self.policy = make_policy(settings, live=self.live, source_fps=info.fps)
            # Seconds between a live source's frames (0 when unknown): a read may take that
            # long on top of the watchdog, and the look-ahead releases a frame one period on.
            self.frame_period = 1.0 / info.fps if self.live and info.fps else 0.0
            sizing = self._input_sizing(parts.input_costs)
            self.input_costs = dict(sizing.calibrated_ms) if sizing is not None else None
            # A stream opened again (Source.Reconnect) may take that long in one read,
            # plus the read that found it gone and the open that brings it back.
            reconnect = settings.source.reconnect + 2 * STREAM_TIMEOUT_MS / 1000.0 \
                if info.kind == "stream" else 0.0
            self.buffer = DelayedRealTimeBuffer(settings.source.buffer_size, self.policy,
                                                live=self.live,
                                                read_slack=self.frame_period + reconnect,
                                                network_workers=len(self._workers),
                                                sizing=sizing)
        except BaseException:
            self.close()
            raise
        #: Seconds between the camera's reads of a file (``None``: unpaced); see
        #: :meth:`set_playback`.
        self.read_period: float | None = None
        self.set_playback(paused=False)
        self.max_frames: int | None = settings.source.max_frames
        self._camera = _Counters()
        self._tracker = _Counters()
        self._dropped = 0
        self._detection_errors = 0
        self._first_detection_error: str | None = None
        self.abandoned: list[str] = []  # stages that did not stop within the grace
        self._frames_out = 0
        self._wall = 0.0
        self.warmup_seconds = 0.0  # what :meth:`warm_up` took (a live run's, before it)

    @property
    def total_frames(self) -> int | None:
        """Frames the run will see, when the source knows (for progress bars)."""
        count = self.source.info.frame_count
        if self.max_frames is not None:
            return min(count, self.max_frames) if count else self.max_frames
        return count

    # -- the three stages ------------------------------------------------------------
    def _camera_body(self) -> None:
        fps = self.source.info.fps
        start = time.monotonic()
        # Frames are numbered by their place in the source (a seek starts past 1).
        first = self.source.info.first_index
        index = first - 1
        reason = "end_of_stream"
        while self.max_frames is None or index - first + 1 < self.max_frames:
            if not self.buffer.wait_for_turn():  # paused, paced or aborted
                break
            self.buffer.reading(index + 1)
            try:
                frame = self.source.read()
            except Exception as exc:  # noqa: BLE001 - a broken source ends the run, with why
                detail = str(exc) if isinstance(exc, SourceReadError) \
                    else f"{type(exc).__name__}: {exc}"
                reason = f"source_error: {detail}"
                break
            if frame is None:
                break
            index += 1
            self.buffer.reading(None)
            timestamp = (index - 1) / fps if fps and not self.source.info.is_live \
                else time.monotonic() - start
            thumb = thumbnail(frame) if self.policy.needs_change else None
            if not self.buffer.put(index, timestamp, frame, thumb):
                break  # aborted
        self._camera.frames = index - first + 1
        self.buffer.finish(reason)

    # -- warm start ------------------------------------------------------------------
    def warm_up(self) -> float:
        """Do what is slow the first time before the camera reads a frame, so a live
        run's first frames come out as soon as the later ones: every detector once at
        each input side, and a scratch tracker of the run's kind through three frames
        (its first visual-tracker inits and updates, its first association, which
        imports ``scipy.optimize``: half a second).  On a textured frame of the
        source's size (a blank one gives a visual tracker nothing to hold); returns
        the seconds it took (:attr:`warmup_seconds`, the summary's ``warmup_seconds``)."""
        started = time.perf_counter()
        width, height = self.source.info.size or (640, 480)
        frame = np.random.default_rng(0).integers(0, 256, (height, width, 3), np.uint8)
        for worker in self._workers:
            try:
                worker.detector.warm_up(frame)
            except Exception:  # noqa: BLE001 - shown again on the key frames, and counted
                pass
        boxes = [(width * x, height * 0.3, width * 0.1, height * 0.3) for x in (0.2, 0.6)]
        detections = [Detection(box, 0.9, 0, "person") for box in boxes]
        scratch = build_tracker(self.config, self.tracker_lib, self.tracker_type,
                                self.visual_factory)
        try:
            for found in (detections, detections, []):
                scratch.update(frame, found)
        finally:
            scratch.close()
        self.warmup_seconds = time.perf_counter() - started
        return self.warmup_seconds

    def _regime_thresholds(self, source_fps: float | None) -> tuple[float, float]:
        """The regime's (slow, fast) FPS: ``auto`` is relative to a live source's rate,
        else to ``Tracker.TargetFps`` (:func:`regime_thresholds`)."""
        regime, target = self.settings.tracker.regime, self.settings.tracker.target_fps
        reference = source_fps if self.live and source_fps else target
        try:
            return regime_thresholds(regime.slow_fps, regime.fast_fps, reference)
        except ValueError as exc:
            rate = f"{reference:g} FPS" if reference else "no reference rate"
            raise ConfigError(f"{self.config.source}: {exc} (auto, at {rate})") from None

    # -- input size (Network.InputSize: auto) ----------------------------------------
    def _input_sizing(self, costs: dict[int, float] | None) -> InputSizing | None:
        """The detector's input sides, the budget's frame period (a live source's, else
        ``1 / Tracker.TargetFps``; neither: no budget), a live run's latency cap and
        each side's measured cost (``costs``, else measured now); ``None`` for a
        detector with one side."""
        detector = self._workers[0].detector
        sides = tuple(detector.input_sizes)
        if not sides:
            return None
        target = self.settings.tracker.target_fps
        period = self.frame_period * 1000.0 if self.live and self.frame_period \
            else 1000.0 / target if target else None
        return InputSizing(
            sides, detector.own_side or sides[0],
            None if period is None else round(period, 3),
            float(self.settings.live.max_latency) if self.live else None,
            costs if costs is not None else self._calibrate_sizes(detector))

    def _calibrate_sizes(self, detector: Detector) -> dict[int, float]:
        """Each input side's cost in ms (a blank frame of the source's size, the
        second of two runs), the running means' starting points."""
        width, height = self.source.info.size or (640, 480)
        blank = np.zeros((height, width, 3), np.uint8)
        costs = {}
        for side in detector.input_sizes:
            for _ in range(2):
                started = time.perf_counter()
                detector.detect_at(blank, 0, side)
            costs[side] = round((time.perf_counter() - started) * 1000.0, 3)
        return costs

    def _network_body(self, worker: _NetworkWorker) -> None:
        """One network thread: detect the key frames the buffer hands it, with its own
        detector, until there are none."""
        while (slot := self.buffer.next_detection_job()) is not None:
            started = time.perf_counter()
            try:
                height, width = slot.image.shape[:2]
                detections = sanitize_detections(
                    worker.detector.detect_at(slot.image, slot.index, slot.input_side),
                    width, height)
                error = None
            except Exception as exc:  # noqa: BLE001 - one frame's failure, logged with it
                detections, error = None, f"{type(exc).__name__}: {exc}"
            seconds = time.perf_counter() - started
            worker.counters.frames += 1
            worker.counters.busy_seconds += seconds
            self.buffer.post_detections(slot, detections, error, seconds)

    def _tracker_body(self) -> None:
        if self.tracker is None:
            self.tracker = build_tracker(self.config, self.tracker_lib, self.tracker_type,
                                         self.visual_factory)
        self._track_frames(self.tracker)

    def _track_frames(self, mot: MultiObjectTracker) -> None:
        regime_settings = self.settings.tracker.regime
        controller = RegimeController(
            regime_settings.fps_buffer, *self.regime_fps,
            regime_settings.slow_count, regime_settings.sample_period) \
            if self.regime_enabled else None
        bridge = self._lookahead_bridge()
        frame_size: tuple[int, int] | None = None
        while True:
            asked = time.monotonic()
            slot, waited, backlog = self.buffer.next_frame()
            if slot is None:
                break
            began = asked + waited
            regime = controller.regime if controller else Regime.NORMAL
            size = None if slot.image is None else (slot.image.shape[1], slot.image.shape[0])
            if bridge is not None and size is not None and size != frame_size:
                # Boxes of frames of another size cannot be interpolated into these.
                for out in bridge.flush(forget=True):
                    if not self._emit(out):
                        return
                frame_size = size
            work_started = time.monotonic()
            result = self._process(mot, slot, regime, backlog)
            self.buffer.release(slot)
            if slot.key and size is not None and self.policy.plans:
                self.buffer.report_key_frame(slot, mot.motion(), size)  # plan from the tracks
            # Copied once its plan is made: the plan is recorded with its key frame.
            result.decisions = list(slot.decisions)
            now = time.monotonic()
            if result.source != "dropped":  # only real work measures the capacity
                self._tracker.frames += 1
                self._tracker.busy_seconds += now - began
                if controller is not None:
                    regime = controller.record(now, now - began)
                alarm = TRACK_LOST if mot.lost_in_last_frame \
                    else TRACK_WEAK if mot.weak_in_last_frame else None
                self.buffer.report_tracking(now - work_started, regime.value, alarm)
            ready = [result] if bridge is None else bridge.push(
                result, mot.detected if result.source == "network" else None, now)
            for out in ready:
                if not self._emit(out):
                    return
        for out in bridge.flush() if bridge is not None else ():
            if not self._emit(out):
                return

    def _lookahead_bridge(self) -> LookaheadBridge | None:
        """The look-ahead for this run: batch runs hold up to the horizon; live runs
        only as long as ``Live.MaxLatency`` allows."""
        tracker = self.settings.tracker
        if not tracker.lookahead:
            return None
        return LookaheadBridge(
            tracker.max_age, lookahead_horizon(self.config),
            max_wait=self.settings.live.max_latency / 1000.0 if self.live else None,
            frame_period=self.frame_period, recovery=tracker.recovery_frames)

    def _emit(self, result: FrameResult) -> bool:
        """Hand one result to the consumers; ``False`` once the run is aborted."""
        result.latency_ms = (time.monotonic() - result.captured_at) * 1000.0
        return self.buffer.emit(result)

    def _process(self, mot: MultiObjectTracker, slot: FrameSlot, regime: Regime,
                 backlog: int) -> FrameResult:
        """Turn one frame into its result: detections folded in, tracked, or dropped."""
        result = FrameResult(slot.index, slot.timestamp, "tracker", regime.value,
                             backlog, 0.0, schedule=slot.schedule_reason,
                             captured_at=slot.captured_at)
        if slot.image is None:
            result.source, result.drop_reason = "dropped", slot.drop_reason
        elif slot.key and slot.detections is not None:
            result.source = "network"
            # A detection the user asked for (Run now) shows its objects on its frame.
            result.objects = mot.update(slot.image, slot.detections,
                                        confirm_new=slot.requested)
        elif not slot.key and regime is Regime.SLOW and backlog > 0:
            # Slow: skip frames while newer ones wait, so the output catches up.
            result.source, result.drop_reason = "dropped", "slow_regime"
        else:
            result.error = slot.detection_error  # a failed detection: track without refresh
            result.objects = mot.track(slot.image)
        if result.source == "dropped":
            self._dropped += 1
        if slot.detection_error:
            self._detection_errors += 1
            self._first_detection_error = self._first_detection_error or slot.detection_error
        if self.keep_images:
            result.image = slot.image
        return result

    # -- running -------------------------------------------------------------------
    def run(self, sinks: list[ResultSink] | None = None,
            signals: StopSignals | None = None) -> RunSummary:
        """Run to the end of the source (or an interrupt); return the summary.

        An interrupt (``KeyboardInterrupt``, or :class:`~objecttracker.pipeline.signals.Interrupted`
        from ``signals``, checked between two frames) stops every stage;
        the results the sinks already received stay written, results still queued are
        discarded, and the interrupt is re-raised after the stages have ended.  Joins
        are bounded (:data:`STOP_GRACE`, :data:`HURRIED_GRACE` after a second signal):
        a stage still inside a library call is left behind and named in
        :attr:`abandoned`; the caller must then not rely on the interpreter's exit.
        """
        sinks = sinks or []
        if self.live:  # (a batch run's first frames wait for nobody)
            try:
                self.warm_up()
            except BaseException:
                self.close()
                raise
        stages = [
            _Stage("camera", self.buffer, self._camera_body),
            *(_Stage("network" if number == 1 else f"network-{number}", self.buffer,
                     functools.partial(self._network_body, worker))
              for number, worker in enumerate(self._workers, start=1)),
            _Stage("tracker", self.buffer, self._tracker_body, self.buffer.close_output),
        ]
        started = time.monotonic()
        interrupted: BaseException | None = None
        watchdog = self.settings.watchdog.seconds or None
        try:
            for stage in stages:
                stage.start()
            with self.buffer.stop_ticker() if watchdog is not None else nullcontext():
                self._consume(sinks, signals, watchdog)
        except BaseException as exc:
            interrupted = exc
            self.buffer.abort(str(exc) if isinstance(exc, (StageStalled, Interrupted))
                              else "interrupted" if isinstance(exc, KeyboardInterrupt)
                              else f"error: {exc}")
        finally:
            self._join(stages, signals, stalled=isinstance(interrupted, StageStalled))
            self._wall = time.monotonic() - started
            if not self.abandoned and not (interrupted is None and self.handed_over):
                self.close()
        if interrupted is not None:
            raise interrupted
        for stage in stages:
            if stage.error is not None:
                if isinstance(stage.error, UserError):
                    raise stage.error
                raise RuntimeError(
                    f"{stage.name} thread failed: {stage.error}\n{stage.error_traceback}")
        return self.summary()

    def _consume(self, sinks: list[ResultSink], signals: StopSignals | None,
                 watchdog: float | None) -> None:
        """Hand every result, in order, to every sink (the consumer's loop)."""
        while True:
            # A stop signal is acted on here, between two frames (polled while the wait
            # lasts), so a frame is either in every sink and counted, or in none.
            if signals is not None:
                signals.check()
            result = self.buffer.next_result(watchdog,
                                             SIGNAL_POLL if signals is not None else None)
            if result is NOTHING_YET:
                continue
            if result is None:
                return
            for sink in sinks:
                sink(result)
            self._frames_out += 1  # counted once every sink has it

    def _join(self, stages: list[_Stage], signals: StopSignals | None, stalled: bool) -> None:
        """Wait for the stages within the grace; name the ones left behind.

        A signal during the wait (``KeyboardInterrupt`` without ``signals``) must not
        break it: it only shortens the grace."""
        began = time.monotonic()
        hurried = False
        for stage in stages:
            while stage.is_alive():
                hurried = hurried or (signals is not None and signals.hurried)
                grace = STUCK_STAGE_GRACE if stalled else HURRIED_GRACE if hurried \
                    else STOP_GRACE
                remaining = began + grace - time.monotonic()
                if remaining <= 0:
                    break
                try:
                    stage.join(min(remaining, 0.1))
                except BaseException:  # noqa: BLE001 - a second Ctrl-C: hurry, stay clean
                    hurried = True
        self.abandoned = [stage.name for stage in stages if stage.is_alive()]

    def request_detection(self) -> None:
        """Run one detection as soon as possible and re-seed the tracks from it; the
        objects it finds are in that frame's result (new tracks start confirmed)."""
        self.buffer.request_detection()

    def set_detection_enabled(self, enabled: bool) -> None:
        """Pause or resume scheduled detection; tracking goes on either way: a track
        lives as long as its visual tracker holds it (``Tracker.MaxAge`` counts frames
        neither the detector nor the visual tracker placed it)."""
        self.buffer.set_detection_enabled(enabled)

    def set_playback(self, *, paused: bool, speed: float | None = None) -> None:
        """The GUI's transport: pause the source or play it, a file at ``speed`` times
        its own frame rate or (``None``) at its own rate when replayed in real time,
        else as fast as the stages go; from any thread."""
        self.read_period = self._read_period(speed)
        # A real-time replay stands in for a camera: frames a slow stage held up are
        # read at once (and a live buffer drops them), as a camera's would be waiting.
        self.buffer.set_playback(paused=paused, frame_period=self.read_period,
                                 catch_up=self.pace_source)

    def _read_period(self, speed: float | None) -> float | None:
        """Seconds between the camera's reads of a file (``None``: no pace; a live
        source paces itself).  One pace for the real-time replay and the GUI's speed,
        so a pause or a speed change restarts it from then."""
        info = self.source.info
        if info.is_live or not info.fps:
            return None
        if speed:
            return 1.0 / (info.fps * speed)
        return 1.0 / info.fps if self.pace_source else None

    def step(self) -> None:
        """While paused: one more frame from the source."""
        self.buffer.step()

    def hand_over(self) -> None:
        """End the run on a frame boundary and keep its parts for the next one (from
        any thread): the camera reads no more, the frames it read are detected and
        tracked as usual, and :meth:`run` returns without closing the source, the
        detectors or the tracker (:attr:`handed_over`); the caller then owns them."""
        self.buffer.end_input(HANDOVER)

    @property
    def handed_over(self) -> bool:
        """The run ended by :meth:`hand_over`: its parts are open and the caller's."""
        return self.buffer.end_reason == HANDOVER

    @property
    def parts(self) -> RunParts:
        """The source, the detectors and the tracker of the run."""
        return RunParts(self.source, [worker.detector for worker in self._workers],
                        self.tracker, self.input_costs)

    @property
    def frames_read(self) -> int:
        """Frames the camera has read from the source (the next one is
        ``source.info.first_index + frames_read``)."""
        return self._camera.frames

    def stop(self, reason: str = "stopped") -> None:
        """Ask a running pipeline to stop (from any thread, e.g. the GUI's); ``reason``
        becomes the summary's ``end_reason``."""
        self.buffer.abort(reason)

    def close(self) -> None:
        """Release the source, the detectors and the tracker (also for a pipeline that
        never ran)."""
        self.source.close()
        for worker in self._workers:
            worker.detector.close()
        if self.tracker is not None:
            self.tracker.close()

    def summary(self) -> RunSummary:
        """Counters and rates of the run so far, plus the effective configuration."""
        def rate(counter: _Counters) -> float:
            return round(counter.frames / counter.busy_seconds, 2) if counter.busy_seconds else 0.0
        paused = min(self.buffer.paused_seconds(), self._wall)  # the GUI's pause
        active = self._wall - paused
        network = _Counters(sum(w.counters.frames for w in self._workers),
                            sum(w.counters.busy_seconds for w in self._workers))
        return {
            "first_frame": self.source.info.first_index,
            "frames_in": self._camera.frames,
            "frames_out": self._frames_out,
            "frames_dropped": self._dropped,
            "detections_run": network.frames,
            "network_workers": len(self._workers),
            "detection_errors": self._detection_errors,
            "first_detection_error": self._first_detection_error,
            "fps_network": rate(network),
            "fps_tracker": rate(self._tracker),
            "fps_pipeline": round(self._frames_out / active, 2) if active > 0 else 0.0,
            "wall_seconds": round(self._wall, 3),
            "paused_seconds": round(paused, 3),
            "warmup_seconds": round(self.warmup_seconds, 3),
            "end_reason": self.buffer.end_reason,
            "live": self.live,
            "source_fps": self.source.info.fps,
            "reconnects": self.source.reconnects,
            "policy": self.policy.name + (" (latency first)" if self.live else ""),
            "regime_enabled": self.regime_enabled,
            "regime_fps": list(self.regime_fps),
            "source": self.source.info.description,
            "config": self.config.as_dict(),
        } | ({"abandoned_stages": list(self.abandoned)} if self.abandoned else {})
