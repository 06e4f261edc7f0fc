"""The main window (thesis Figure 4.4) and :func:`run_gui`, the command line's GUI mode.

Threads: the pipeline runs in a :class:`~objecttracker.gui.worker.PipelineWorker` (its own thread plus
the Camera, Network and Tracker threads); this module runs in the GUI thread only.  A
``QTimer`` at the screen's refresh rate takes the latest
:class:`~objecttracker.gui.worker.Snapshot` from the worker's mailbox and, when it is new, redraws
the views: each frame is scaled to its view, the overlays are drawn on that copy, and
the QImage is built from it with its row stride and deep-copied
(:func:`objecttracker.gui.views.bgr_to_qimage`).  Frames the timer does not get to are simply not
shown; the pipeline and its writer never wait for the display.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from PyQt5.QtCore import Qt, QTimer, QUrl
from PyQt5.QtGui import QDesktopServices, QFontMetrics, QGuiApplication, QKeySequence
from PyQt5.QtWidgets import (QAction, QApplication, QComboBox, QDockWidget, QDoubleSpinBox,
                             QFileDialog, QFormLayout, QGridLayout, QHBoxLayout, QLabel, QLineEdit,
                             QMainWindow, QPushButton, QSlider, QSpinBox, QVBoxLayout, QWidget)

from objecttracker.core.errors import UserError
from objecttracker.core.types import FrameResult, RunSummary
from objecttracker.gui.recorder import OutputRecording, annotate, save_snapshot
from objecttracker.gui.render import draw_caption, draw_detections, draw_tracks, fit, scaled
from objecttracker.gui.timeline import FrameLog, TimelineRecord, TimelineWidget
from objecttracker.gui.views import FrameView, bgr_to_qimage
from objecttracker.gui.worker import OpenedRun, PipelineWorker, Snapshot, Status, open_run
from objecttracker.logger.folder import RECORDING, SNAPSHOTS
from objecttracker.network.backends import BACKENDS
from objecttracker.network.base import Detector
from objecttracker.pipeline.config import KEYS, Config, score_thresholds
from objecttracker.pipeline.exits import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK
from objecttracker.pipeline.signals import STOP_SIGNALS
from objecttracker.pipeline.schedulers import scheduler_names

#: Seconds to wait for a stopped pipeline's threads (a stream read may block for 5 s).
STOP_TIMEOUT = 30.0
#: Most redraws per second: the screen's refresh rate, capped here.  Video sources run
#: at 7-30 FPS; a batch run may output 100 FPS, and every redraw takes CPU from the
#: pipeline (on 2 cores; bench.gui_fps measures the cost).
MAX_DISPLAY_FPS = 20.0
#: Most redraws per second of the Input, Network and Tracker views (the Output view
#: follows the display timer): they are there to compare, not to watch, and each
#: redraw scales another frame (bench.gui_fps).  A view skipped for the rate is drawn
#: on a later tick even when no new result comes (a paused run shows its last frame).
SECONDARY_DISPLAY_FPS = 10.0
#: Scaled frames kept for the next ticks (the input runs a few frames ahead).
RESIZED_KEPT = 8
STOPPING_TEXT = "stopping the running pipeline (the new run starts when it has ended)"
#: Seconds between updates of the status line (its figures are 2-s averages anyway).
STATUS_PERIOD = 0.25
#: Frames the timeline follows (the user may pan back to older ones).
TIMELINE_WINDOW = 600
#: Timeline redraws per second: pyqtgraph draws in Python, under the GIL the pipeline's
#: threads need (bench.gui_fps: at 20 Hz a run lost a third of its FPS).
TIMELINE_RATE = 4.0
VIDEO_FILTER = ("Videos and images (*.avi *.mp4 *.mkv *.mov *.mpg *.mpeg *.webm *.jpg "
                "*.jpeg *.png *.bmp *.tif *.tiff *.webp);;All files (*)")
MODEL_FILTER = "ONNX models (*.onnx);;All files (*)"
#: Above this, a stage's rate says only that it had next to nothing to do.
MAX_SHOWN_FPS = 1000.0
#: On and off look different: detection on is green.
#: A recording of a source without a frame rate (an image folder) plays at this rate.
DEFAULT_RECORDING_FPS = 10.0
DETECTION_BUTTON_STYLE = ("QPushButton#continuous:checked { background: #2e7d32; color: white; "
                          "font-weight: bold; } QPushButton#continuous { color: #555; }")


def setting_tooltip(name: str) -> str:
    """The config reference's text for key ``name`` (docs/configuration.md says the same)."""
    key = KEYS[name]
    return f"{name}: {key.help}"


def tracker_choices() -> list[tuple[str, str, str]]:
    """(label, Tracker.Lib, Tracker.Type) for every tracker the registry offers."""
    from objecttracker.tracker.multi import MOTION_ONLY
    from objecttracker.tracker.single import TRACKER_TYPES

    choices = [(f"{kind} ({lib})", lib, kind)
               for lib, kinds in TRACKER_TYPES.items() for kind in kinds]
    choices.append(("NONE (motion model only)", "opencv", MOTION_ONLY))
    return choices


def _rate(fps: float) -> str:
    return f">{MAX_SHOWN_FPS:.0f}" if fps > MAX_SHOWN_FPS else f"{fps:.1f}"


def format_status(status: Status) -> str:
    """The status line: FPS of network, tracker and pipeline, regime, buffer, drops, frame."""
    total = status.total if status.total else "?"
    state = status.state
    if state == "finished":
        state = f"finished ({status.end_reason})"
    elif state == "failed":
        state = "failed"
    return (f"network {_rate(status.fps_network)} FPS | tracker {_rate(status.fps_tracker)} FPS | "
            f"pipeline {_rate(status.fps_pipeline)} FPS | regime {status.regime} | "
            f"buffer {status.buffer_len} | dropped {status.dropped} | "
            f"detections {status.detections} | frame {status.frame}/{total} | {state}")


def summary_line(summary: RunSummary, output: str | None) -> str:
    """The one line a headless run prints at its end."""
    return (f"objecttracker: {summary['frames_out']} frames "
            f"({summary['frames_dropped']} dropped, {summary['detections_run']} detections) "
            f"in {summary['wall_seconds']:.1f} s, {summary['fps_pipeline']:.1f} FPS; "
            f"end: {summary['end_reason']}" + (f"; output in {output}" if output else ""))


@dataclass(frozen=True)
class WindowOptions:
    """How a :class:`MainWindow` starts: ``realtime`` as ``--realtime``; ``continuous``
    the initial *Run continuous*; ``detector_factory`` replaces
    :func:`objecttracker.pipeline.runner.build_detector`; ``extra_sinks`` get every
    result in the worker thread (tests); ``display_fps`` caps the views' redraws
    (default: the screen's rate); ``screenshot`` is a PNG written when the window
    closes; ``verbose`` prints each run's summary line on stderr."""

    realtime: bool = False
    continuous: bool = True
    detector_factory: Callable[[Config], Detector] | None = None
    extra_sinks: Sequence[Callable[[FrameResult], None]] = ()
    display_fps: float | None = None
    screenshot: str | Path | None = None
    verbose: bool = False


class MainWindow(QMainWindow):
    """Input, Output, Network and Tracker views, the two run buttons and the settings.

    ``opened`` is a first run already built (:func:`objecttracker.gui.worker.open_run`); without it
    the window builds one from ``config``; :class:`WindowOptions` says how it starts.
    """

    def __init__(self, config: Config, *, opened: OpenedRun | None = None,
                 options: WindowOptions = WindowOptions(), **changes: Any) -> None:
        """``options`` with ``changes`` to its fields."""
        super().__init__()
        options = replace(options, **changes)
        screenshot, display_fps = options.screenshot, options.display_fps
        self.config = config
        self.realtime = options.realtime
        self.exit_status = EXIT_OK  # final once the window has closed
        self.crashed = False  # an exception escaped a slot (set by run_gui's hook)
        self._signal_status: int | None = None
        self.screenshot_path = Path(screenshot) if screenshot else None
        self.verbose = options.verbose  # print each run's summary line on stderr (command line)
        self.stop_reason = "stopped"
        self.runs_started = 0
        self._detector_factory = options.detector_factory
        self._extra_sinks = list(options.extra_sinks)
        self._closed = False
        self._seq = -1
        self._views_behind = False  # a view skipped for its rate waits for a tick
        self._reported = False
        self._status_shown_at = 0.0
        self.pending_signal: int | None = None  # set by a signal handler, acted on by the timer
        self.worker: PipelineWorker | None = None
        self.playback_realtime = False  # files: as fast as possible (the speed choice)
        self._pending: tuple[Config, int, bool] | None = None  # a restart waiting for the old run
        self.frame_log = FrameLog()  # every result's kind, for the timeline (worker thread)
        self.recording = OutputRecording()  # the Record button's video (worker thread)
        self.timeline_enabled = True
        self._timeline_drawn_at = 0.0
        # Frames scaled to their views, kept across ticks: the Input view's frame comes
        # back in the Output and Tracker views a tick or two later.
        self._resized: dict[tuple[int, tuple[int, int]], tuple[Any, Any]] = {}
        self.last_recording: Any = None  # the RecordingInfo of the last recording
        self._stopping_since: float | None = None

        self.setWindowTitle("objecttracker")
        self._build_widgets(options.continuous)
        self._build_menu()
        self.resize(1280, 900)

        refresh = QGuiApplication.primaryScreen().refreshRate() or MAX_DISPLAY_FPS
        self.display_fps = max(1.0, float(display_fps or min(refresh, MAX_DISPLAY_FPS)))
        self._timer = QTimer(self)
        self._timer.setTimerType(Qt.PreciseTimer)
        self._timer.setInterval(max(1, round(1000.0 / self.display_fps)))
        self._timer.timeout.connect(self._tick)
        self._start_worker(config, opened)
        self._timer.start()
        app = QApplication.instance()
        if app is not None:  # however the event loop ends, the pipeline stops with it
            app.aboutToQuit.connect(self.close)

    # -- layout --------------------------------------------------------------------------
    def _build_widgets(self, continuous: bool) -> None:
        self.run_now_button = QPushButton("Run now")
        self.run_now_button.setToolTip("one detection on the newest frame; its objects "
                                       "show at once and are tracked from there (R)")
        self.run_now_button.clicked.connect(self.run_now)
        self.continuous_button = QPushButton()
        self.continuous_button.setCheckable(True)
        self.continuous_button.setObjectName("continuous")
        self.continuous_button.setStyleSheet(DETECTION_BUTTON_STYLE)
        self.continuous_button.setChecked(continuous)
        self.continuous_button.setToolTip("scheduled detection on or off; off, the visual "
                                          "trackers keep every object they hold (D)")
        self.continuous_button.toggled.connect(self.set_continuous)
        self._label_continuous(continuous)
        bold = self.continuous_button.font()
        bold.setBold(True)  # the checked style: sized for its widest text
        self.continuous_button.setMinimumWidth(
            QFontMetrics(bold).horizontalAdvance("Detection: off") + 24)

        self.play_button = QPushButton("Pause")
        self.play_button.setToolTip("pause or play the source (Space)")
        self.play_button.clicked.connect(self.toggle_pause)
        self.step_button = QPushButton("Step")
        self.step_button.setToolTip("one more frame from the source while paused (Right)")
        self.step_button.clicked.connect(self.step)
        self.stop_button = QPushButton("Stop")
        self.stop_button.setToolTip("end the run: the output files are written (Esc)")
        self.stop_button.clicked.connect(self.stop_run)
        self.frame_slider = QSlider(Qt.Horizontal)
        self.frame_slider.setToolTip("the source's frame; drag to seek (files and image "
                                     "folders: the run restarts there)")
        self.frame_slider.setMinimum(1)
        self.frame_slider.setMinimumWidth(120)
        self.frame_slider.sliderReleased.connect(self._slider_released)
        self.frame_label = QLabel("frame 0")
        self.frame_label.setMinimumWidth(80)
        self.speed_combo = QComboBox()
        self.speed_combo.addItem("fastest", False)
        self.speed_combo.addItem("real time", True)
        self.speed_combo.setToolTip("files: as fast as the pipeline goes, or at the "
                                    "source's frame rate")
        self.speed_combo.setCurrentIndex(1 if self.playback_realtime else 0)
        self.speed_combo.activated.connect(self._speed_chosen)

        transport = QHBoxLayout()
        for widget in (self.play_button, self.step_button, self.stop_button):
            transport.addWidget(widget)
        transport.addWidget(self.frame_slider, 1)
        transport.addWidget(self.frame_label)
        transport.addWidget(QLabel("Speed:"))
        transport.addWidget(self.speed_combo)
        actions = QHBoxLayout()
        actions.addWidget(self.run_now_button)
        actions.addWidget(self.continuous_button)
        self.record_button = QPushButton("Record")
        self.record_button.setCheckable(True)
        self.record_button.setToolTip("save the annotated Output view, every frame, as "
                                      f"OUTPUT/{RECORDING} (Ctrl+Shift+R)")
        self.record_button.toggled.connect(self.set_recording)
        self.snapshot_button = QPushButton("Snapshot")
        self.snapshot_button.setToolTip("save the Output view's frame as a PNG in "
                                        "OUTPUT/snapshots/ (S)")
        self.snapshot_button.clicked.connect(self.save_snapshot_now)
        actions.addSpacing(12)
        actions.addWidget(self.record_button)
        actions.addWidget(self.snapshot_button)
        actions.addStretch(1)

        self.input_view = FrameView("Input")
        self.output_view = FrameView("Output")
        self.network_view = FrameView("Network")
        self.tracker_view = FrameView("Tracker")
        grid = QGridLayout()
        grid.setSpacing(4)
        grid.addWidget(self.input_view, 0, 0)
        grid.addWidget(self.output_view, 0, 1)
        grid.addWidget(self.network_view, 1, 0)
        grid.addWidget(self.tracker_view, 1, 1)
        for i in range(2):
            grid.setRowStretch(i, 1)
            grid.setColumnStretch(i, 1)

        self.status_label = QLabel("starting")
        self.status_label.setObjectName("status")
        self.status_label.setWordWrap(True)  # the whole line stays readable when narrow
        self.status_label.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.error_label = QLabel("")
        self.error_label.setStyleSheet("color: #c00000")
        self.error_label.setWordWrap(True)
        self.error_label.hide()

        self.timeline = TimelineWidget(window=TIMELINE_WINDOW, max_rate=TIMELINE_RATE)
        self.timeline.setToolTip("per frame: detected / tracked / dropped, and the network, "
                                 "tracker and pipeline FPS")
        self.timeline.setFixedHeight(130)

        central = QWidget()
        layout = QVBoxLayout(central)
        layout.setContentsMargins(6, 6, 6, 2)
        layout.addLayout(transport)
        layout.addLayout(actions)
        layout.addLayout(grid, 1)
        layout.addWidget(self.timeline)
        layout.addWidget(self.status_label)
        layout.addWidget(self.error_label)
        self.setCentralWidget(central)
        self._build_settings()

    def _build_settings(self) -> None:
        """The settings panel (a dock): every value shown is the running config's."""
        self.model_label = QLabel()
        self.model_label.setWordWrap(True)
        self.model_button = QPushButton("Model…")
        self.model_button.clicked.connect(self.open_model)
        self.backend_combo = self._choice_setting("Network.Backend", BACKENDS)
        self.classes_edit = QLineEdit()
        self.classes_edit.setPlaceholderText("all classes")
        self.classes_edit.editingFinished.connect(self._classes_edited)
        self.confidence_spin = QDoubleSpinBox()
        self.confidence_spin.setRange(0.01, 1.0)
        self.confidence_spin.setSingleStep(0.05)
        self.confidence_spin.setDecimals(2)
        self.confidence_spin.editingFinished.connect(
            lambda: self._setting("Network.Confidence", round(self.confidence_spin.value(), 2)))
        self.scheduler_combo = self._choice_setting("Tracker.Scheduler", scheduler_names())
        self.interval_spin = QSpinBox()
        self.interval_spin.setRange(1, 1000)
        self.interval_spin.editingFinished.connect(
            lambda: self._setting("Tracker.Interval", int(self.interval_spin.value())))
        self.tracker_combo = QComboBox()
        for label, lib, kind in tracker_choices():
            self.tracker_combo.addItem(label, (lib, kind))
        self.tracker_combo.activated.connect(self._tracker_chosen)
        self.device_spin = QSpinBox()
        self.device_spin.setRange(0, 63)
        self.camera_button = QPushButton("Open camera")
        self.camera_button.clicked.connect(self.open_camera)
        self.output_label = QLabel()
        self.output_label.setWordWrap(True)
        self.output_label.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.open_output_button = QPushButton("Open output folder")
        self.open_output_button.clicked.connect(self.open_output_folder)

        for widget, key in ((self.model_label, "Network.Model"),
                            (self.model_button, "Network.Model"),
                            (self.backend_combo, "Network.Backend"),
                            (self.classes_edit, "Network.Classes"),
                            (self.confidence_spin, "Network.Confidence"),
                            (self.scheduler_combo, "Tracker.Scheduler"),
                            (self.interval_spin, "Tracker.Interval"),
                            (self.tracker_combo, "Tracker.Type"),
                            (self.device_spin, "Source.Path"),
                            (self.output_label, "Logger.Path")):
            widget.setToolTip(setting_tooltip(key))
        model_row = QHBoxLayout()
        model_row.addWidget(self.model_label, 1)
        model_row.addWidget(self.model_button)
        camera_row = QHBoxLayout()
        camera_row.addWidget(self.device_spin)
        camera_row.addWidget(self.camera_button)
        form = QFormLayout()
        form.addRow("Model:", model_row)
        form.addRow("Backend:", self.backend_combo)
        form.addRow("Classes:", self.classes_edit)
        form.addRow("Confidence:", self.confidence_spin)
        form.addRow("Scheduler:", self.scheduler_combo)
        form.addRow("Interval:", self.interval_spin)
        form.addRow("Tracker:", self.tracker_combo)
        form.addRow("Camera:", camera_row)
        form.addRow("Output:", self.output_label)
        form.addRow("", self.open_output_button)
        panel = QWidget()
        panel.setLayout(form)
        panel.setMinimumWidth(270)
        self.settings_dock = QDockWidget("Settings", self)
        self.settings_dock.setObjectName("settings")
        self.settings_dock.setFeatures(QDockWidget.DockWidgetMovable
                                       | QDockWidget.DockWidgetClosable)
        self.settings_dock.setWidget(panel)
        self.addDockWidget(Qt.RightDockWidgetArea, self.settings_dock)
        self._sync_choices()

    @property
    def views(self) -> dict[str, FrameView]:
        return {"input": self.input_view, "output": self.output_view,
                "network": self.network_view, "tracker": self.tracker_view}

    def _build_menu(self) -> None:
        menus = {name: self.menuBar().addMenu(name) for name in ("&File", "&Run", "&View")}
        entries = (
            ("&File", "Open &video or image…", self.open_video, QKeySequence.Open),
            ("&File", "Open &folder (images or MOT sequence)…", self.open_folder, "Ctrl+Shift+O"),
            ("&File", "Open &camera (device index)", self.open_camera, None),
            ("&File", "Open &model…", self.open_model, "Ctrl+M"),
            ("&File", "Open &output folder", self.open_output_folder, None),
            ("&File", None, None, None),
            ("&File", "&Quit", self.close, QKeySequence.Quit),
            ("&Run", "&Play / pause", self.toggle_pause, "Space"),
            ("&Run", "&Step one frame", self.step, "Right"),
            ("&Run", "S&top", self.stop_run, "Esc"),
            ("&Run", "&Restart", self.restart_run, "Ctrl+R"),
            ("&Run", "Run &now", self.run_now, "R"),
            ("&Run", "&Detection on/off", self.continuous_button.toggle, "D"),
            ("&Run", "Re&cord the output", self.record_button.toggle, "Ctrl+Shift+R"),
            ("&Run", "Snapshot", self.save_snapshot_now, "S"),
            ("&View", "&Settings", self.settings_dock.toggleViewAction().trigger, "Ctrl+,"),
            ("&View", "&Timeline", lambda: self.set_timeline_visible(not self.timeline_enabled),
             "Ctrl+T"),
        )
        self.actions: dict[str, QAction] = {}
        for menu, text, slot, key in entries:
            if text is None:
                menus[menu].addSeparator()
                continue
            action = QAction(text, self)
            if key is not None:
                action.setShortcut(QKeySequence(key))
            action.triggered.connect(slot)
            menus[menu].addAction(action)
            self.actions[text.replace("&", "")] = action

    def _sync_choices(self) -> None:
        """Show the running config's values in the settings, the title and the buttons."""
        config, settings = self.config, self.config.settings
        wanted = (settings.tracker.lib.lower(), settings.tracker.type.upper())
        for i in range(self.tracker_combo.count()):
            lib, kind = self.tracker_combo.itemData(i)
            if (lib, kind) == wanted or (kind == wanted[1] == "NONE"):
                self.tracker_combo.setCurrentIndex(i)
                break
        self.backend_combo.setCurrentIndex(
            max(0, self.backend_combo.findData(settings.network.backend)))
        self.scheduler_combo.setCurrentIndex(
            max(0, self.scheduler_combo.findData(settings.tracker.scheduler)))
        self.interval_spin.setValue(int(settings.tracker.interval))
        self.interval_spin.setEnabled(settings.tracker.scheduler == "interval")
        self.confidence_spin.setValue(score_thresholds(config)[0])  # auto: the model's
        self.classes_edit.setText(", ".join(settings.network.classes))
        self.model_label.setText(os.path.basename(settings.network.model))
        output = settings.logger.path if settings.logger.status else None
        self.output_label.setText(output or "(not written: Logger.Status is false)")
        self.open_output_button.setEnabled(output is not None)
        source = settings.source.path
        if isinstance(source, int):
            self.device_spin.setValue(source)
            name = f"camera {source}"
        else:
            name = os.path.basename(os.path.normpath(str(source)))
        self.setWindowTitle(f"{name} — objecttracker")

    def _label_continuous(self, enabled: bool) -> None:
        self.continuous_button.setText("Detection: on" if enabled else "Detection: off")

    # -- commands ------------------------------------------------------------------------
    def run_now(self) -> None:
        """*Run now*: ask for one detection; returns at once."""
        if self.worker is not None:
            self.worker.request_detection()

    def set_continuous(self, enabled: bool) -> None:
        self._label_continuous(bool(enabled))
        if self.worker is not None:
            self.worker.set_continuous(bool(enabled))

    def toggle_pause(self) -> None:
        """Pause the source (the pipeline finishes the frames it holds) or play on."""
        if self.worker is None or not self.worker.alive:
            self.restart_run()
            return
        paused = not self.worker.paused
        self.worker.set_paused(paused)
        self.play_button.setText("Play" if paused else "Pause")

    def step(self) -> None:
        """One more frame from the source; pauses first when playing."""
        if self.worker is None or not self.worker.alive:
            return
        if not self.worker.paused:
            self.worker.set_paused(True)
            self.play_button.setText("Play")
        self.worker.step()

    def stop_run(self) -> None:
        """End the run as the window's closing would: output written, window stays."""
        if self.worker is not None and self.worker.alive:
            self.worker.stop("stopped")

    def restart_run(self) -> None:
        """Run the current settings again from the start of the source."""
        self.restart({})

    def output_folder(self) -> Path:
        """Where recordings and snapshots go: the run's output folder (or here)."""
        logger = self.config.settings.logger
        return Path(logger.path) if logger.status else Path.cwd()

    def set_recording(self, enabled: bool) -> None:
        """Start or stop saving every annotated output frame to ``annotated.mp4``."""
        if enabled == self.recording.recording:
            return
        if enabled:
            info = self.worker.opened_info() if self.worker is not None else None
            if info is None or info.size is None:
                self._show_error("nothing to record yet: the source is not open")
                self.record_button.setChecked(False)
                return
            try:
                self.recording.start(self.output_folder() / RECORDING,
                                     info.fps or DEFAULT_RECORDING_FPS, info.size)
            except UserError as exc:
                self._show_error(str(exc))
                self.record_button.setChecked(False)
                return
            self.record_button.setText("Recording…")
        else:
            self._finish_recording()

    def _finish_recording(self) -> None:
        try:
            info = self.recording.stop()
        except UserError as exc:
            self._show_error(str(exc))
            info = None
        self.record_button.setText("Record")
        if self.record_button.isChecked():
            self.record_button.setChecked(False)
        if info is not None:
            self.last_recording = info
            self.statusBar().showMessage(f"recorded {info.frames} frames to {info.path}", 10_000)

    def save_snapshot_now(self) -> Path | None:
        """The Output view's newest frame, annotated, as ``snapshots/frame_NNNNNN.png``."""
        latest = self.output_view.source
        if latest is None:
            return None
        path = self.output_folder() / SNAPSHOTS / f"frame_{latest.index:06d}.png"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            saved = save_snapshot(path, annotate(latest))
        except (OSError, UserError) as exc:
            self._show_error(str(exc))
            return None
        self.statusBar().showMessage(f"snapshot saved to {saved}", 10_000)
        return saved

    def set_timeline_visible(self, visible: bool) -> None:
        """Show or hide the timeline; hidden, it is not drawn (its data still grows)."""
        self.timeline_enabled = visible
        self.timeline.setVisible(visible)

    def _speed_chosen(self, index: int) -> None:
        self.playback_realtime = bool(self.speed_combo.itemData(index))
        if self.worker is not None:
            self.worker.set_realtime_playback(self.playback_realtime)

    def _slider_released(self) -> None:
        self.seek(int(self.frame_slider.value()))

    def seek(self, frame: int) -> bool:
        """Restart the run at source frame ``frame`` (files and image folders)."""
        return self.restart({}, start_frame=frame)

    def _choice_setting(self, name: str, choices: Sequence[str]) -> QComboBox:
        """A list of ``choices`` for setting ``name``; picking one restarts the run."""
        combo = QComboBox()
        for choice in choices:
            combo.addItem(choice, choice)
        combo.activated.connect(lambda _: self._setting(name, combo.currentData()))
        return combo

    def _setting(self, name: str, value: Any) -> None:
        if self.config[name] != value:
            self.restart({name: value})

    def _classes_edited(self) -> None:
        names = [part.strip() for part in self.classes_edit.text().split(",") if part.strip()]
        self._setting("Network.Classes", names)

    def open_video(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open video or image",
                                              self._dialog_dir(), VIDEO_FILTER)
        if path:
            self.open_source(path)

    def open_folder(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "Open image folder or MOT sequence",
                                                self._dialog_dir())
        if path:
            self.open_source(path)

    def open_camera(self) -> None:
        self.open_source(int(self.device_spin.value()))

    def open_source(self, source: str | int) -> bool:
        """A new source starts with detection on, whatever the last one was left at."""
        self.continuous_button.setChecked(True)
        return self.restart({"Source.Path": source})

    def open_model(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open ONNX model",
                                              os.path.dirname(self.config.settings.network.model),
                                              MODEL_FILTER)
        if path:  # the architecture is read from the model's outputs, as `auto` does
            self.restart({"Network.Model": path, "Network.Architecture": "auto"})

    def open_output_folder(self) -> None:
        if self.config.settings.logger.status:
            QDesktopServices.openUrl(QUrl.fromLocalFile(str(self.config.settings.logger.path)))

    def _dialog_dir(self) -> str:
        source = self.config.settings.source.path
        if isinstance(source, str) and os.path.exists(source):
            return os.path.dirname(os.path.normpath(source))
        return os.getcwd()

    def _tracker_chosen(self, index: int) -> None:
        lib, kind = self.tracker_combo.itemData(index)
        if (lib, kind) != (self.config.settings.tracker.lib.lower(),
                           self.config.settings.tracker.type.upper()):
            self.restart({"Tracker.Lib": lib, "Tracker.Type": kind})

    def restart(self, overrides: Mapping[str, Any], *, start_frame: int = 1) -> bool:
        """Start a new run with ``overrides`` applied, once the running one has ended
        (its threads joined, its logs written): never two pipelines at once, and the Qt
        thread never waits for one.  A bad setting is shown and changes nothing."""
        try:
            config = self.config.with_overrides(dict(overrides), origin="GUI")
        except UserError as exc:
            self._show_error(str(exc))
            self._sync_choices()
            return False
        self.config = config
        self._sync_choices()
        paused = bool(self.worker and self.worker.alive and self.worker.paused)
        self._pending = (config, start_frame, paused and start_frame > 1)  # a seek stays paused
        if self.worker is not None and self.worker.alive:
            self.worker.stop("stopped")
            self._stopping_since = time.monotonic()
            self.status_label.setText(STOPPING_TEXT)
        else:
            self._start_pending()
        return True

    # -- the worker ----------------------------------------------------------------------
    def _start_pending(self) -> None:
        pending, self._pending = self._pending, None
        if pending is None:
            return
        config, start_frame, paused = pending
        self._start_worker(config, start_frame=start_frame, paused=paused)

    def _start_worker(self, config: Config, opened: OpenedRun | None = None, *,
                      start_frame: int = 1, paused: bool = False) -> None:
        for view in self.views.values():
            view.clear()
        self._show_error(None)
        self._seq = -1
        self._reported = False
        self._stopping_since = None
        if self.recording.recording:
            self._finish_recording()  # a recording is of one run
        self.frame_log.drain()
        self.timeline.clear()
        self.worker = PipelineWorker(config, realtime=self.realtime,
                                     continuous=self.continuous_button.isChecked(),
                                     opened=opened, detector_factory=self._detector_factory,
                                     extra_sinks=[self.frame_log, self.recording,
                                                  *self._extra_sinks],
                                     start_frame=start_frame,
                                     realtime_playback=self.playback_realtime,
                                     paused=paused)
        self.runs_started += 1
        self.play_button.setText("Play" if paused else "Pause")
        for widget in (self.run_now_button, self.continuous_button, self.step_button,
                       self.stop_button):
            widget.setEnabled(True)
        self.worker.start()

    def _stop_worker(self, reason: str) -> None:
        """Stop the worker and wait for it (closing only: restarts never wait)."""
        worker = self.worker
        if worker is None:
            return
        worker.stop(reason)
        if not worker.join(STOP_TIMEOUT):
            print(f"objecttracker: the pipeline did not stop within {STOP_TIMEOUT:.0f} s",
                  file=sys.stderr)
            return
        self._tick()  # show and report its end

    # -- display -------------------------------------------------------------------------
    def _tick(self, force_status: bool = False) -> None:
        """Timer slot: act on signals, then show the newest snapshot if it is new."""
        if self.pending_signal is not None and not self._closed:
            self.stop_reason, self._signal_status = STOP_SIGNALS[self.pending_signal]
            self.pending_signal = None
            self.close()
            return
        worker = self.worker
        if worker is None:
            return
        if self._pending is not None and not worker.alive:
            self._tick_ended(worker)  # the old run's end, then the new run
            self._start_pending()
            return
        snap = worker.mailbox.snapshot()
        if snap.seq == self._seq and not force_status and not self._views_behind:
            return
        self._seq = snap.seq
        if self.isVisible():
            self._show(snap)
        ended = snap.status.state in ("finished", "failed")
        now = time.monotonic()
        if ended or force_status or now - self._status_shown_at >= STATUS_PERIOD:
            self._status_shown_at = now
            text = format_status(snap.status)
            if self._pending is not None:  # a restart waits for this run to end
                stuck = self._stopping_since is not None \
                    and now - self._stopping_since > STOP_TIMEOUT
                text = (f"the previous run has not stopped in {STOP_TIMEOUT:.0f} s (a call "
                        "inside a library); the new run starts when it has" if stuck
                        else f"{STOPPING_TEXT} | {text}")
            if text != self.status_label.text():
                self.status_label.setText(text)
        self._feed_timeline(snap, ended)
        # The slider and its label follow the Input view, at its rate.
        camera = self.input_view.source if self.isVisible() else snap.camera
        if camera is not None and not self.frame_slider.isSliderDown():
            total = snap.status.total
            self.frame_slider.setMaximum(total or max(self.frame_slider.maximum(), camera.index))
            self.frame_slider.setValue(camera.index)
            self.frame_label.setText(f"frame {camera.index}")
        if snap.status.state in ("finished", "failed") and not self._reported:
            self._reported = True
            self._run_ended(worker, snap)

    def _feed_timeline(self, snap: Snapshot, ended: bool) -> None:
        """The frames out since the last tick, with the rates of now (GUI thread)."""
        status = snap.status
        fps = (status.fps_network, status.fps_tracker, status.fps_pipeline)
        records = [TimelineRecord(index, kind, *fps) for index, kind in self.frame_log.drain()]
        if records:
            self.timeline.add(records)
        now = time.monotonic()
        if self.timeline_enabled and (ended or now - self._timeline_drawn_at
                                      >= 1.0 / TIMELINE_RATE):
            # The marker moves only with a redraw: moving it repaints the whole plot.
            self._timeline_drawn_at = now
            self.timeline.set_current(snap.latest.index if snap.latest else None)
            self.timeline.refresh(force=True)
        if self.recording.error:
            self._show_error(f"recording stopped: {self.recording.error}")
            self.recording.error = None
            self._finish_recording()

    def _tick_ended(self, worker: PipelineWorker) -> None:
        """Report a run that ended while a restart waited for it."""
        if not self._reported:
            self._reported = True
            self._run_ended(worker, worker.mailbox.snapshot())

    def _show(self, snap: Snapshot) -> None:
        """Redraw the views whose content is new: Output on every tick, the others at
        most :data:`SECONDARY_DISPLAY_FPS` times a second.  A frame is scaled once for
        the views showing it (Output and Tracker usually show the same frame)."""
        resized = self._resized
        now = time.monotonic()
        # One size for every view (the smallest canvas): a frame scaled for one view
        # serves the others, this tick and the next ones.
        canvas = min((view.canvas.width(), view.canvas.height()) for view in self.views.values())

        def fitted(image: Any) -> tuple[Any, float]:
            size = fit((image.shape[1], image.shape[0]), canvas)
            key = (id(image), size)
            entry = resized.get(key)
            if entry is None or entry[0] is not image:  # (an id can be reused)
                entry = resized[key] = (image, scaled(image, size))
                while len(resized) > RESIZED_KEPT:
                    resized.pop(next(iter(resized)))
            return entry[1].copy(), size[0] / image.shape[1]

        self._views_behind = False
        contents = ((self.output_view, snap.latest), (self.input_view, snap.camera),
                    (self.tracker_view, snap.tracker), (self.network_view, snap.network))
        for view, content in contents:
            if content is None or content is view.source:
                continue
            if view is not self.output_view \
                    and now - view.shown_at < 1.0 / SECONDARY_DISPLAY_FPS:
                self._views_behind = True  # drawn on a later tick
                continue
            picture, scale = fitted(content.image)
            if view is self.input_view:
                caption = f"frame {content.index}"
            elif view is self.output_view:
                draw_tracks(picture, content.objects, scale)
                caption = f"frame {content.index}  {content.source}  " \
                          f"{len(content.objects)} objects"
            elif view is self.tracker_view:
                draw_tracks(picture, content.objects, scale, labels=False)
                caption = f"frame {content.index}  {len(content.objects)} tracks"
            else:
                draw_detections(picture, content.detections, scale)
                caption = f"frame {content.index}  {len(content.detections)} " \
                          f"detections  {content.seconds * 1000:.0f} ms"
            draw_caption(picture, caption)
            view.show_image(bgr_to_qimage(picture), content.index)
            view.source, view.shown_at = content, now

    def _run_ended(self, worker: PipelineWorker, snap: Snapshot) -> None:
        if self.recording.recording:
            self._finish_recording()
        for widget in (self.run_now_button, self.continuous_button, self.step_button,
                       self.stop_button):
            widget.setEnabled(False)
        self.play_button.setText("Play")  # plays the source again from the start
        output = self.config.settings.logger.path if self.config.settings.logger.status else None
        if worker.summary is not None and self.verbose:
            print(summary_line(worker.summary, output), file=sys.stderr)
        if worker.error:
            self._show_error(worker.error)
            if self.verbose:
                print(f"objecttracker: error: {worker.error}", file=sys.stderr)

    def _show_error(self, message: str | None) -> None:
        if message:
            first = message.strip().splitlines()[0] if message.strip() else message
            self.error_label.setText(f"error: {first}")
            self.error_label.show()
        else:
            self.error_label.clear()
            self.error_label.hide()

    # -- screenshot and closing ----------------------------------------------------------
    def view_rects(self) -> dict[str, list[int]]:
        """Each view's picture area, ``[x, y, w, h]`` in window pixels."""
        rects = {}
        for name, view in self.views.items():
            rect = view.canvas.image_rect()
            top_left = view.canvas.mapTo(self, rect.topLeft())
            rects[name] = [top_left.x(), top_left.y(), rect.width(), rect.height()]
        return rects

    def save_screenshot(self, path: str | Path) -> None:
        """The window as a PNG; the views' areas are in its ``objecttracker-views`` text."""
        image = self.grab().toImage()
        ratio = image.devicePixelRatio() or 1.0
        rects = {name: [round(v * ratio) for v in rect]
                 for name, rect in self.view_rects().items()}
        image.setText("objecttracker-views", json.dumps(rects))
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not image.save(str(path), "PNG"):
            print(f"objecttracker: cannot save screenshot {path}", file=sys.stderr)
        elif self.verbose:
            print(f"objecttracker: screenshot saved to {path}", file=sys.stderr)

    def closeEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """Stop every thread and write the logs (summary.yml), as a headless run does."""
        if not self._closed:
            self._closed = True
            if self.screenshot_path is not None:
                self._tick(force_status=True)
                self.save_screenshot(self.screenshot_path)
            self._timer.stop()
            self._stop_worker(self.stop_reason)
            self.exit_status = self._final_status()
        event.accept()

    def _final_status(self) -> int:
        """Signal > a crash in a slot > the last run's error > 0."""
        if self._signal_status is not None:
            return self._signal_status
        if self.crashed:
            return EXIT_FAILED
        worker = self.worker
        if worker is not None and worker.error:
            return EXIT_BAD_INPUT if worker.error_is_user else EXIT_FAILED
        return EXIT_OK


def run_gui(config: Config, args: Any) -> int:
    """The command line's GUI mode: build the first run (bad input raises ``UserError``
    before any window opens), show the window, and return the exit status."""
    opened = open_run(config, realtime=bool(getattr(args, "realtime", False)))
    if not os.environ.get("DISPLAY") and os.environ.get("WAYLAND_DISPLAY"):
        os.environ.setdefault("QT_QPA_PLATFORM", "wayland")  # Qt 5 would try X (xcb)
    app = QApplication.instance() or QApplication([sys.argv[0] or "objecttracker"])
    app.setApplicationName("objecttracker")
    try:
        window = MainWindow(config, realtime=bool(getattr(args, "realtime", False)),
                            opened=opened, screenshot=getattr(args, "screenshot", None),
                            verbose=True)
    except BaseException:
        opened.pipeline.close()
        if opened.writer is not None:
            opened.writer.abandon()
        raise

    def on_signal(signum: int, frame: Any) -> None:
        window.pending_signal = signum  # the display timer closes the window

    def on_exception(kind: type[BaseException], value: BaseException, tb: Any) -> None:
        # An exception in a slot would otherwise abort the process (PyQt5's qFatal).
        traceback.print_exception(kind, value, tb)
        window.crashed = True
        QTimer.singleShot(0, window.close)

    previous = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    previous_hook, sys.excepthook = sys.excepthook, on_exception
    try:
        window.show()
        quit_after = getattr(args, "quit_after", None)
        if quit_after is not None:
            QTimer.singleShot(int(quit_after * 1000), window.close)
        app.exec_()
        status = window.exit_status
    finally:
        sys.excepthook = previous_hook
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if not window._closed:  # the event loop ended some other way
            window.close()
    return status
