"""What the window does, without the window: settings, transport and the run's state.

:class:`RunController` holds the settings the user chose, the running
:class:`~objecttracker.gui.worker.PipelineWorker` and the transport (pause, step,
step back through the kept frames, seek, speed, loop), and turns the worker's
snapshots into what the window shows.  No widget here: pytest drives it without a window,
and :mod:`objecttracker.gui.app` only connects widgets to it and draws what it says.

Settings apply from the next frame (:mod:`objecttracker.pipeline.continuation`): the
tracker, the interval, the confidence, the classes, the model keep the run, its tracks
and its output going.  Only another source or output folder starts a new run.  A
setting that cannot be used is refused before anything changes (:func:`check_settings`).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from objecttracker.core.errors import UserError
from objecttracker.core.types import FrameResult, RunSummary
from objecttracker.gui.recorder import OutputRecording
from objecttracker.gui.timeline import FrameLog
from objecttracker.gui.tracks import TrackHistory
from objecttracker.gui.worker import OpenedRun, PipelineWorker, Snapshot, Status
from objecttracker.network.base import Detector
from objecttracker.network.registry import check_detector_settings
from objecttracker.pipeline.config import Config, check_run_settings, detector_settings
from objecttracker.pipeline.continuation import needs_restart
from objecttracker.pipeline.runner import tracker_kind

#: Playback speeds of a file, times its frame rate; ``None``: as fast as the pipeline goes.
SPEEDS: tuple[float | None, ...] = (None, 0.25, 0.5, 1.0, 2.0, 4.0)
#: Bytes of output frames kept for *Step back* (the oldest are forgotten first).
HISTORY_BYTES = 256 * 1024 * 1024
#: Above this, a stage's rate says only that it had next to nothing to do.
MAX_SHOWN_FPS = 1000.0


class FrameHistory:
    """The newest output results with their frames, for *Step back* and *Go to frame*.

    A sink of the pipeline (worker thread); the GUI thread reads.  It holds references
    to frames the pipeline no longer uses, at most ``limit_bytes`` of them."""

    def __init__(self, limit_bytes: int = HISTORY_BYTES) -> None:
        self._lock = threading.Lock()
        self._results: deque[FrameResult] = deque()
        self._bytes = 0
        self._limit = limit_bytes

    def __call__(self, result: FrameResult) -> None:
        if result.image is None:
            return
        with self._lock:
            self._results.append(result)
            self._bytes += result.image.nbytes
            while self._bytes > self._limit and len(self._results) > 1:
                self._bytes -= self._results.popleft().image.nbytes  # type: ignore[union-attr]

    def clear(self) -> None:
        with self._lock:
            self._results.clear()
            self._bytes = 0

    def at(self, index: int) -> FrameResult | None:
        """The kept result of source frame ``index``."""
        with self._lock:
            return next((r for r in self._results if r.index == index), None)

    def before(self, index: int) -> FrameResult | None:
        """The newest kept result before frame ``index``."""
        with self._lock:
            return next((r for r in reversed(self._results) if r.index < index), None)

    def after(self, index: int) -> FrameResult | None:
        """The oldest kept result after frame ``index``."""
        with self._lock:
            return next((r for r in self._results if r.index > index), None)

    @property
    def span(self) -> tuple[int, int] | None:
        """The first and last frame kept."""
        with self._lock:
            return (self._results[0].index, self._results[-1].index) if self._results \
                else None


def check_settings(config: Config) -> None:
    """Everything a run checks before it loads a model, so that a setting the user
    typed is refused (``UserError``) before the running job is touched."""
    check_run_settings(config)
    tracker_kind(config)
    check_detector_settings(detector_settings(config, input_size=None, threads=0,
                                              spin_wait=False))


def _rate(fps: float) -> str:
    return f">{MAX_SHOWN_FPS:.0f}" if fps > MAX_SHOWN_FPS else f"{fps:.1f}"


def format_status(status: Status, *, frame: int | None = None, state: str | None = None) -> str:
    """The status line: FPS of network, tracker and pipeline, regime, buffer, drops,
    the frame shown (``frame``, default the newest result) and the state."""
    total = status.total if status.total else "?"
    state = state or status.state
    if state == "finished":
        state = f"finished ({status.end_reason})"
    return (f"network {_rate(status.fps_network)} FPS | tracker {_rate(status.fps_tracker)} FPS | "
            f"pipeline {_rate(status.fps_pipeline)} FPS | regime {status.regime} | "
            f"buffer {status.buffer_len} | dropped {status.dropped} | "
            f"detections {status.detections} | "
            f"frame {status.frame if frame is None else frame}/{total} | {state}")


def summary_line(summary: RunSummary, output: str | None) -> str:
    """The one line a headless run prints at its end."""
    return (f"objecttracker: {summary['frames_out']} frames "
            f"({summary['frames_dropped']} dropped, {summary['detections_run']} detections) "
            f"in {summary['wall_seconds']:.1f} s, {summary['fps_pipeline']:.1f} FPS; "
            f"end: {summary['end_reason']}" + (f"; output in {output}" if output else ""))


@dataclass(frozen=True)
class ControllerOptions:
    """How runs are made: ``realtime`` as ``--realtime``; ``continuous`` the initial
    *Run continuous*; ``detector_factory`` replaces the configured detector (tests);
    ``extra_sinks`` get every result in the worker thread."""

    realtime: bool = False
    continuous: bool = True
    detector_factory: Callable[[Config], Detector] | None = None
    extra_sinks: Sequence[Callable[[FrameResult], None]] = ()


@dataclass
class Poll:
    """What changed since the last :meth:`RunController.poll`."""

    snapshot: Snapshot | None
    new: bool  # the snapshot has news (or the window must redraw anyway)
    ended: bool = False  # the run ended now (reported once)
    # the next run has begun or waits for the ended one's threads (Loop, a restart):
    # the end is not the window's to report
    next_run: bool = False
    refused: str | None = None  # a settings change the pipeline could not apply
    started: bool = False  # a new run began (views, slider and timeline start over)
    settings_changed: bool = False  # the settings shown must be read again


@dataclass
class _Restart:
    config: Config
    start_frame: int
    paused: bool


@dataclass
class _State:
    """The transport as the user set it; survives restarts."""

    continuous: bool
    paused: bool = False
    speed: float | None = None
    loop: bool = False
    reviewing: FrameResult | None = None  # a kept frame shown instead of the newest
    notices_seen: int = 0
    reported: bool = False
    stopping_since: float | None = None
    sinks: list[Callable[[FrameResult], None]] = field(default_factory=list)


class RunController:
    """The window's logic: one run at a time, settings that continue it, transport."""

    def __init__(self, config: Config, *, opened: OpenedRun | None = None,
                 options: ControllerOptions = ControllerOptions()) -> None:
        self.config = config  # the settings chosen (the pipeline takes them a frame later)
        self.options = options
        self.frame_log = FrameLog()  # every result's kind, for the timeline
        self.recording = OutputRecording()  # the Record button's video
        self.history = FrameHistory()
        self.tracks = TrackHistory()
        self.worker: PipelineWorker | None = None
        self.runs_started = 0
        self.state = _State(options.continuous)
        self._pending: _Restart | None = None
        self._announced: PipelineWorker | None = None  # the run poll() said started
        self._start(_Restart(config, 1, False), opened)

    # -- the run ---------------------------------------------------------------------
    @property
    def alive(self) -> bool:
        """A run is going on (or stopping)."""
        return self.worker is not None and self.worker.alive

    @property
    def stopping(self) -> bool:
        """A new run waits for the old one to end."""
        return self._pending is not None

    def _start(self, restart: _Restart, opened: OpenedRun | None = None) -> None:
        self.state.reviewing = None
        self.state.reported = False
        self.state.stopping_since = None
        self.state.paused = restart.paused
        self.frame_log.drain()
        self.history.clear()
        self.tracks.clear()
        options = self.options
        self.worker = PipelineWorker(
            restart.config, realtime=options.realtime, continuous=self.state.continuous,
            opened=opened, detector_factory=options.detector_factory,
            extra_sinks=[self.frame_log, self.recording, self.history, self.tracks,
                         *options.extra_sinks],
            start_frame=restart.start_frame, speed=self.state.speed, paused=restart.paused)
        self.runs_started += 1
        self.worker.start()

    def restart(self, *, start_frame: int = 1, paused: bool | None = None) -> None:
        """Run the chosen settings from ``start_frame`` of the source once the running
        run has ended (never two pipelines at once; never waits here)."""
        if paused is None:
            paused = False
        self._pending = _Restart(self.config, start_frame, paused)
        if self.alive:
            assert self.worker is not None
            self.worker.stop("stopped")
            self.state.stopping_since = time.monotonic()
        else:
            self._start_pending()

    def _start_pending(self) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            self._start(pending)

    def stop(self, reason: str = "stopped") -> None:
        """End the run; its output is written and the window stays."""
        if self.alive:
            assert self.worker is not None
            self.worker.stop(reason)

    def close(self, reason: str = "stopped") -> None:
        """The window closes: a restart still waiting is dropped and the run ends
        (:meth:`poll` starts nothing after this)."""
        self._pending = None
        self.stop(reason)

    def join(self, timeout: float) -> bool:
        """Wait for the run's threads (closing only); ``True`` if they ended."""
        return self.worker.join(timeout) if self.worker is not None else True

    # -- settings --------------------------------------------------------------------
    def checked(self, overrides: Mapping[str, Any]) -> Config:
        """The settings with ``overrides``, checked as a run checks them before it loads a
        model (:func:`check_settings`); a value that cannot be used is a ``UserError``."""
        config = self.config.with_overrides(dict(overrides), origin="GUI")
        check_settings(config)
        return config

    def change(self, overrides: Mapping[str, Any]) -> str | None:
        """Apply setting changes: refused with the reason (nothing changes) when they
        cannot be used; another source or output restarts; anything else continues
        the running run from its next frame (a finished run keeps them for the next)."""
        try:
            config = self.checked(overrides)
        except UserError as exc:
            return str(exc)
        restart = needs_restart(self.config, config)
        self.config = config
        if restart:
            self.restart()
        elif self.alive and self._pending is None:
            assert self.worker is not None
            self.worker.change_settings(config)
        elif self._pending is not None:
            self._pending.config = config
        return None

    def open_source(self, source: str | int) -> str | None:
        """A source (the same one again too), from its first frame, with detection on;
        a source refused leaves everything as it was."""
        same = self.config.settings.source.path == source
        error = self.change({"Source.Path": source})
        if error is not None:
            return error
        self.set_continuous(True)
        if same:
            self.restart()
        return None

    # -- transport -------------------------------------------------------------------
    def set_paused(self, paused: bool) -> None:
        """Pause the source (the pipeline finishes the frames it holds) or play on;
        playing leaves the kept frames for the newest."""
        self.state.paused = paused
        if not paused:
            self.state.reviewing = None
        if self.worker is not None:
            self.worker.set_paused(paused)

    def toggle_pause(self) -> None:
        """Play or pause; a run that has ended plays again from the start."""
        if not self.alive:
            self.state.paused = False
            self.restart(paused=False)
            return
        self.set_paused(not self.state.paused)

    def step(self) -> None:
        """One frame on: the next kept frame while stepping back, else the next frame
        from the source (pausing first)."""
        reviewing = self.state.reviewing
        if reviewing is not None:
            following = self.history.after(reviewing.index)
            # The newest kept frame is the newest result: reviewing ends on it.
            last = following is None or self.history.after(following.index) is None
            self.state.reviewing = None if last else following
            if following is not None:
                return
        if not self.alive:
            return
        assert self.worker is not None
        if not self.state.paused:
            self.set_paused(True)
        self.worker.step()

    def step_back(self, shown: int | None) -> bool:
        """One frame back from frame ``shown`` among the kept frames (pausing first);
        ``False`` when none is kept before it."""
        if shown is None:
            return False
        earlier = self.history.before(shown)
        if earlier is None:
            return False
        if self.alive and not self.state.paused:
            self.set_paused(True)
        self.state.reviewing = earlier
        return True

    def go_to(self, frame: int) -> str | None:
        """Show source frame ``frame``: a kept frame at once, otherwise the run
        restarts there (files and image folders); the reason when it cannot."""
        kept = self.history.at(frame)
        if kept is not None:
            if self.alive and not self.state.paused:
                self.set_paused(True)
            self.state.reviewing = kept
            return None
        return self.seek(frame)

    def seek(self, frame: int) -> str | None:
        """Restart the run at source frame ``frame`` (a live source cannot seek)."""
        info = self.worker.opened_info() if self.worker is not None else None
        if info is not None and info.is_live:
            return f"cannot seek in a live source ({info.description})"
        if frame < 1:
            return f"frame numbers start at 1, got {frame}"
        last = info.first_index + info.frame_count - 1 if info is not None \
            and info.frame_count else None  # (counted from where the run began)
        if last is not None and frame > last:
            return f"frame {frame} is past the end of the source (its last is {last})"
        self.restart(start_frame=frame, paused=self.state.paused)  # a seek stays paused
        return None

    def set_speed(self, speed: float | None) -> None:
        """Files: ``speed`` times the source's frame rate, or (``None``) as fast as
        the pipeline goes."""
        self.state.speed = speed
        if self.worker is not None:
            self.worker.set_speed(speed)

    def set_loop(self, loop: bool) -> None:
        """At the end of a file, play it again from the first frame (a new run)."""
        self.state.loop = loop

    def set_continuous(self, enabled: bool) -> None:
        """*Run continuous*: scheduled detection on or off (tracking goes on)."""
        self.state.continuous = enabled
        if self.worker is not None:
            self.worker.set_continuous(enabled)

    def run_now(self) -> None:
        """*Run now*: one detection on the newest frame; returns at once."""
        if self.worker is not None:
            self.worker.request_detection()

    # -- what the window shows -------------------------------------------------------
    def poll(self) -> Poll:
        """Called by the window's timer: start a waiting run, note the end of one,
        pick up refused changes; never blocks."""
        worker = self.worker
        if worker is None:
            return Poll(None, False)
        if self._pending is not None and not worker.alive:
            ended = self._report_end()
            self._start_pending()
            return Poll(worker.mailbox.snapshot(), True, ended=ended, next_run=True)
        snapshot = worker.mailbox.snapshot()
        poll = Poll(snapshot, True, started=worker is not self._announced)
        self._announced = worker
        notice = snapshot.notice
        if notice is not None and notice[0] > self.state.notices_seen:
            self.state.notices_seen = notice[0]
            poll.refused = notice[1]
            if snapshot.config is not None:  # the run goes on with these
                self.config = snapshot.config
            poll.settings_changed = True
        if snapshot.status.state in ("finished", "failed"):
            poll.ended = self._report_end()
            looping = poll.ended and self.state.loop \
                and snapshot.status.end_reason == "end_of_stream"  # (never a live source)
            if looping:
                self.restart(paused=False)
            poll.next_run = looping or self._pending is not None  # a restart waits
        return poll

    def _report_end(self) -> bool:
        if self.state.reported:
            return False
        self.state.reported = True
        self.state.reviewing = None
        return True

    def shown_result(self, snapshot: Snapshot | None) -> FrameResult | None:
        """What the Output view shows: the kept frame stepped back to, or the newest."""
        if self.state.reviewing is not None:
            return self.state.reviewing
        return snapshot.latest if snapshot is not None else None

    def state_name(self, snapshot: Snapshot) -> str:
        """starting | running | paused | reviewing | stopping | finished | failed."""
        if self._pending is not None:
            return "stopping"
        state = snapshot.status.state
        if state == "running":
            if self.state.reviewing is not None:
                return "reviewing"
            if self.state.paused:
                return "paused"
        return state

    def status_text(self, snapshot: Snapshot) -> str:
        """The status line for ``snapshot``, naming the frame the Output view shows."""
        shown = self.shown_result(snapshot)
        return format_status(snapshot.status, frame=shown.index if shown else None,
                             state=self.state_name(snapshot))

