"""The main window (thesis Figure 4.4) and :func:`run_gui`, the command line's GUI mode.

Widgets only: what a click or a key means is the
:class:`~objecttracker.gui.controller.RunController`'s, which pytest drives without a
window.  Threads: the pipeline runs in a :class:`~objecttracker.gui.worker.PipelineWorker`
(its own thread plus the Camera, Network and Tracker threads); this module runs in the
GUI thread only.  A ``QTimer`` at the screen's refresh rate polls the controller and,
when something is new, redraws the views: each frame is scaled to its view, the
overlays are drawn on that copy, and the QImage is built from it with its row stride and
deep-copied (:func:`objecttracker.gui.views.bgr_to_qimage`).  Frames the timer does not
get to are simply not shown; the pipeline and its writer never wait for the display.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from PyQt5.QtCore import QSettings, Qt, QTimer, QUrl
from PyQt5.QtGui import QDesktopServices, QFontMetrics, QGuiApplication, QKeySequence
from PyQt5.QtWidgets import (QAction, QApplication, QCheckBox, QComboBox, QDockWidget,
                             QFileDialog, QGridLayout, QHBoxLayout, QLabel, QMainWindow,
                             QPushButton, QSlider, QVBoxLayout, QWidget)

from objecttracker.core.errors import UserError
from objecttracker.core.types import FrameResult
from objecttracker.gui.controller import (SPEEDS, ControllerOptions, RunController, Snapshot,
                                          format_status, summary_line)
from objecttracker.gui.export import export_annotated
from objecttracker.gui.preview import FramePreview
from objecttracker.gui.recorder import annotate, save_snapshot
from objecttracker.gui.render import (draw_caption, draw_detections, draw_tracks, fit,
                                      follow_window, scaled)
from objecttracker.gui.settings_panel import SettingsPanel
from objecttracker.gui.timeline import TimelineRecord, TimelineWidget
from objecttracker.gui.track_list import TrackListWidget
from objecttracker.gui.views import FrameNumberBox, FrameView, bgr_to_qimage
from objecttracker.gui.worker import OpenedRun, PipelineWorker, open_run
from objecttracker.logger.folder import RECORDING, SNAPSHOTS
from objecttracker.network.base import Detector
from objecttracker.pipeline.config import Config
from objecttracker.pipeline.exits import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK
from objecttracker.pipeline.signals import STOP_SIGNALS, StopSignals

__all__ = ["MainWindow", "WindowOptions", "format_status", "run_gui", "summary_line"]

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
#: While a file plays *fastest* (unpaced) its frames go by faster than anyone follows
#: them, and each redraw is CPU the run would have used (bench.gui_fps): the Output
#: view is then redrawn at most this many times a second, the others at half their
#: rate; paced (a speed, --realtime, a live source, paused), every display tick may
#: draw the Output view.
UNPACED_OUTPUT_FPS = 10.0
#: Scaled frames kept for the next ticks (the input runs a few frames ahead).
RESIZED_KEPT = 8
STOPPING_TEXT = "stopping the running pipeline (the new run starts when it has ended)"
#: Seconds between updates of the status line while frames flow (2-s averages anyway).
STATUS_PERIOD = 0.25
#: Frames the timeline follows (the user may pan back to older ones).
TIMELINE_WINDOW = 600
#: Timeline redraws per second: pyqtgraph draws in Python, under the GIL the pipeline's
#: threads need (bench.gui_fps: at 20 Hz a run lost a third of its FPS; 4 Hz cost 4 %).
TIMELINE_RATE = 2.0
#: Track-list refreshes per second (a table of a few dozen rows).
TRACK_LIST_RATE = 4.0
#: Slider previews per second while it is dragged (each decodes a frame).
PREVIEW_RATE = 10.0
VIDEO_FILTER = ("Videos and images (*.avi *.mp4 *.mkv *.mov *.mpg *.mpeg *.webm *.jpg "
                "*.jpeg *.png *.bmp *.tif *.tiff *.webp);;All files (*)")
MODEL_FILTER = "ONNX models (*.onnx);;All files (*)"
EXPORT_FILTER = "MPEG-4 video (*.mp4);;Motion-JPEG AVI (*.avi);;All files (*)"
#: A recording of a source without a frame rate (an image folder) plays at this rate.
DEFAULT_RECORDING_FPS = 10.0
#: Sources the File menu offers again.
RECENT_KEPT = 8
DETECTION_BUTTON_STYLE = ("QPushButton#continuous:checked { background: #2e7d32; color: white; "
                          "font-weight: bold; } QPushButton#continuous { color: #555; }")
CONTINUOUS_TEXT = "Run continuous"


def speed_label(speed: float | None) -> str:
    return "fastest" if speed is None else f"{speed:g}×"


@dataclass(frozen=True)
class WindowOptions:
    """How a :class:`MainWindow` starts: ``realtime`` as ``--realtime``; ``continuous``
    the initial *Run continuous*; ``detector_factory`` replaces
    :func:`objecttracker.pipeline.runner.build_detector`; ``extra_sinks`` get every
    result in the worker thread (tests); ``display_fps`` caps the views' redraws
    (default: the screen's rate); ``screenshot`` is a PNG written when the window
    closes; ``verbose`` prints each run's summary line on stderr; ``settings_file``
    keeps the recent sources (default: Qt's user settings)."""

    realtime: bool = False
    continuous: bool = True
    detector_factory: Callable[[Config], Detector] | None = None
    extra_sinks: Sequence[Callable[[FrameResult], None]] = ()
    display_fps: float | None = None
    screenshot: str | Path | None = None
    verbose: bool = False
    settings_file: str | Path | None = None


@dataclass
class _Overlay:
    """What the Output view draws on a frame (View menu)."""

    labels: bool = True
    scores: bool = False
    trails: bool = True
    follow: bool = False  # zoom in on the track selected in the list


class MainWindow(QMainWindow):
    """Input, Output, Network and Tracker views, the transport, *Run now* and *Run
    continuous*, the settings, the track list and the timeline.

    ``opened`` is a first run already built (:func:`objecttracker.gui.worker.open_run`);
    without it the window builds one from ``config``; :class:`WindowOptions` says how.
    """

    def __init__(self, config: Config, *, opened: OpenedRun | None = None,
                 options: WindowOptions = WindowOptions(), **changes: Any) -> None:
        """``options`` with ``changes`` to its fields."""
        super().__init__()
        options = replace(options, **changes)
        self.exit_status = EXIT_OK  # final once the window has closed
        self.crashed = False  # an exception escaped a slot (set by run_gui's hook)
        self._signal_status: int | None = None
        self.screenshot_path = Path(options.screenshot) if options.screenshot else None
        self.verbose = options.verbose  # print each run's summary line on stderr
        self.stop_reason = "stopped"
        self.pending_signal: int | None = None  # set by a signal handler, acted on by the timer
        self.overlay = _Overlay()
        self.timeline_enabled = True
        self.last_recording: Any = None  # the RecordingInfo of the last recording
        self.export_thread: threading.Thread | None = None
        self._export_progress: list[Any] = []  # [done, total, result-or-error] (export thread)
        self._closed = False
        self._seq = -1
        self._redraw = False  # the views must be drawn again (resized, toggled)
        self._views_behind = False  # a view skipped for its rate waits for a tick
        self._timeline_behind = False
        self._drawn_at = {"status": 0.0, "timeline": 0.0, "tracks": 0.0, "preview": 0.0}
        self._resized: dict[tuple[int, tuple[int, int]], tuple[Any, Any]] = {}
        self._preview: FramePreview | None = None
        self._previewing: int | None = None  # the slider's frame while dragging
        self._previewed: int | None = None  # the one the Input view shows
        self._single_view: FrameView | None = None
        self._recent = QSettings(str(options.settings_file), QSettings.IniFormat) \
            if options.settings_file else QSettings("objecttracker", "objecttracker")

        self.setWindowTitle("objecttracker")
        self.setAcceptDrops(True)
        self.controller = RunController(
            config, opened=opened, options=ControllerOptions(
                realtime=options.realtime, continuous=options.continuous,
                detector_factory=options.detector_factory, extra_sinks=options.extra_sinks))
        self._build_widgets(options.continuous)
        self._build_docks()
        self._build_menu()
        self.resize(1280, 900)
        self._started()
        self.output_view.setFocus()  # the transport keys work from the start

        refresh = QGuiApplication.primaryScreen().refreshRate() or MAX_DISPLAY_FPS
        self.display_fps = max(1.0, float(options.display_fps
                                          or min(refresh, MAX_DISPLAY_FPS)))
        self._timer = QTimer(self)
        self._timer.setTimerType(Qt.PreciseTimer)
        self._timer.setInterval(max(1, round(1000.0 / self.display_fps)))
        self._timer.timeout.connect(self._tick)
        self._timer.start()
        app = QApplication.instance()
        if app is not None:  # however the event loop ends, the pipeline stops with it
            app.aboutToQuit.connect(self.close)

    # -- what tests and the command line read --------------------------------------------
    @property
    def config(self) -> Config:
        """The settings chosen in the window (the pipeline takes them a frame later)."""
        return self.controller.config

    @property
    def worker(self) -> PipelineWorker | None:
        return self.controller.worker

    @property
    def runs_started(self) -> int:
        return self.controller.runs_started

    @property
    def views(self) -> dict[str, FrameView]:
        return {"input": self.input_view, "output": self.output_view,
                "network": self.network_view, "tracker": self.tracker_view}

    # -- layout --------------------------------------------------------------------------
    def _build_widgets(self, continuous: bool) -> None:  # a widget builder
        self.play_button = self._button("Pause", "pause or play the source (Space)",
                                        self.toggle_pause)
        self.back_button = self._button("◀ Step", "one frame back, among the frames kept "
                                        "(Left)", self.step_back)
        self.step_button = self._button("Step ▶", "one more frame while paused (Right)",
                                        self.step)
        self.stop_button = self._button("Stop", "end the run: the output files are "
                                        "written (Ctrl+.)", self.stop_run)
        self.frame_slider = QSlider(Qt.Horizontal)
        self.frame_slider.setToolTip("the source's frame; drag to preview, release to "
                                     "go there (files and image folders)")
        self.frame_slider.setMinimum(1)
        self.frame_slider.setMinimumWidth(80)
        self.frame_slider.sliderReleased.connect(self._slider_released)
        self.frame_slider.sliderMoved.connect(self._slider_moved)
        self.frame_label = QLabel("frame 0")
        self.frame_label.setMinimumWidth(70)
        self.goto_spin = FrameNumberBox()
        self.goto_spin.setRange(1, 10_000_000)
        self.goto_spin.setKeyboardTracking(False)
        self.goto_spin.setToolTip("type a frame number and press Enter to go there (Ctrl+G)")
        self.goto_spin.submitted.connect(self.go_to)
        self.speed_combo = QComboBox()
        for speed in SPEEDS:
            self.speed_combo.addItem(speed_label(speed), speed)
        self.speed_combo.setToolTip("files: as fast as the pipeline goes, or a multiple "
                                    "of the source's frame rate")
        self.speed_combo.activated.connect(
            lambda i: self.controller.set_speed(self.speed_combo.itemData(i)))
        self.loop_box = QCheckBox("Loop")
        self.loop_box.setToolTip("at the end of a file, play it again from frame 1")
        self.loop_box.toggled.connect(self.controller.set_loop)
        transport = _hbox(self.play_button, self.back_button, self.step_button,
                          self.stop_button)
        transport.addWidget(self.frame_slider, 1)
        for widget in (self.frame_label, QLabel("Speed:"), self.speed_combo, self.loop_box):
            transport.addWidget(widget)

        self.run_now_button = self._button("Run now", "one detection on the newest frame; "
                                           "its objects show at once and are tracked from "
                                           "there (R)", self.run_now)
        self.continuous_button = QPushButton(CONTINUOUS_TEXT)
        self.continuous_button.setCheckable(True)
        self.continuous_button.setObjectName("continuous")
        self.continuous_button.setStyleSheet(DETECTION_BUTTON_STYLE)
        self.continuous_button.setChecked(continuous)
        self.continuous_button.setToolTip("scheduled detection on (checked) or off; off, "
                                          "the visual trackers keep every object they hold (D)")
        self.continuous_button.toggled.connect(self.set_continuous)
        bold = self.continuous_button.font()
        bold.setBold(True)  # the checked style: sized for its bold text
        self.continuous_button.setMinimumWidth(
            QFontMetrics(bold).horizontalAdvance(CONTINUOUS_TEXT) + 24)
        self.record_button = QPushButton("Record")
        self.record_button.setCheckable(True)
        self.record_button.setToolTip("save the annotated Output view, every frame, as "
                                      f"OUTPUT/{RECORDING} (Ctrl+Shift+R)")
        self.record_button.toggled.connect(self.set_recording)
        self.snapshot_button = self._button("Snapshot", "save the Output view's frame as a "
                                            "PNG in OUTPUT/snapshots/ (S)",
                                            self.save_snapshot_now)
        actions = _hbox(self.run_now_button, self.continuous_button)
        actions.addSpacing(12)
        for widget in (self.record_button, self.snapshot_button):
            actions.addWidget(widget)
        actions.addStretch(1)
        actions.addWidget(QLabel("Go to frame:"))
        actions.addWidget(self.goto_spin)

        grid = QGridLayout()
        grid.setSpacing(4)
        for (row, column), title in zip(((0, 0), (0, 1), (1, 0), (1, 1)),
                                        ("Input", "Output", "Network", "Tracker")):
            view = FrameView(title)
            setattr(self, f"{title.lower()}_view", view)
            view.double_clicked.connect(lambda v=view: self.toggle_single_view(v))
            view.canvas.resized.connect(self._views_resized)
            grid.addWidget(view, row, column)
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
        self.error_label.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.error_label.hide()
        self.notice_label = QLabel("")  # what a command did that shows nowhere else
        self.notice_label.setWordWrap(True)
        self.notice_label.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.notice_label.hide()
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
        for widget in (self.timeline, self.status_label, self.error_label, self.notice_label):
            layout.addWidget(widget)
        self.setCentralWidget(central)

    def _button(self, text: str, tip: str, slot: Callable[[], Any]) -> QPushButton:
        button = QPushButton(text)
        button.setToolTip(tip)
        button.clicked.connect(lambda _=False: slot())
        return button

    def _build_docks(self) -> None:
        """The settings and the track list, docked on the right."""
        self.settings_panel = SettingsPanel()
        self.settings_panel.changed.connect(self.change_settings)
        self.settings_panel.open_model.connect(self.open_model)
        self.settings_panel.open_camera.connect(self.open_source)
        self.settings_panel.choose_output.connect(self.choose_output_folder)
        self.settings_panel.open_output.connect(self.open_output_folder)
        self.track_list = TrackListWidget()
        self.track_list.track_selected.connect(self._track_selected)
        self.docks: dict[str, QDockWidget] = {}
        for name, title, widget in (("settings", "Settings", self.settings_panel),
                                    ("tracks", "Tracks", self.track_list)):
            dock = QDockWidget(title, self)
            dock.setObjectName(name)
            dock.setFeatures(QDockWidget.DockWidgetMovable | QDockWidget.DockWidgetClosable)
            dock.setWidget(widget)
            self.addDockWidget(Qt.RightDockWidgetArea, dock)
            self.docks[name] = dock
        self.settings_dock = self.docks["settings"]
        self._show_settings()

    def _build_menu(self) -> None:
        menus = {name: self.menuBar().addMenu(name) for name in ("&File", "&Run", "&View")}
        self.recent_menu = menus["&File"].addMenu("Open &recent")
        self.recent_menu.aboutToShow.connect(self._fill_recent)
        entries = (
            ("&File", "Open &video or image…", self.open_video, QKeySequence.Open),
            ("&File", "Open &folder (images or MOT sequence)…", self.open_folder, "Ctrl+Shift+O"),
            ("&File", "Open &camera (device index)",
             lambda: self.open_source(int(self.settings_panel.device_spin.value())), None),
            ("&File", "Open &model…", self.open_model, "Ctrl+M"),
            ("&File", "Choose o&utput folder…", self.choose_output_folder, None),
            ("&File", "Open &output folder", self.open_output_folder, None),
            ("&File", "&Export annotated video…", self.export_video, "Ctrl+E"),
            ("&File", None, None, None),
            ("&File", "&Quit", self.close, QKeySequence.Quit),
            ("&Run", "&Play / pause", self.toggle_pause, "Space"),
            ("&Run", "&Step one frame", self.step, "Right"),
            ("&Run", "Step &back one frame", self.step_back, "Left"),
            ("&Run", "&Go to frame…", self._focus_goto, "Ctrl+G"),
            ("&Run", "S&top", self.stop_run, "Ctrl+."),
            ("&Run", "&Restart", self.restart_run, "Ctrl+R"),
            ("&Run", "Run &now", self.run_now, "R"),
            ("&Run", "Run &continuous", self.continuous_button.toggle, "D"),
            ("&Run", "R&ecord the output", self.record_button.toggle, "Ctrl+Shift+R"),
            ("&Run", "Sn&apshot", self.save_snapshot_now, "S"),
            ("&View", "&Settings", self.docks["settings"].toggleViewAction().trigger, "Ctrl+,"),
            ("&View", "Track &list", self.docks["tracks"].toggleViewAction().trigger, "Ctrl+L"),
            ("&View", "&Timeline", lambda: self.set_timeline_visible(not self.timeline_enabled),
             "Ctrl+T"),
            ("&View", "&Full screen", self.toggle_full_screen, "F11"),
            ("&View", "Back to all &views", self.leave_single_view, "Esc"),
        )
        self.actions: dict[str, QAction] = {}
        for menu, text, slot, key in entries:
            if text is None:
                menus[menu].addSeparator()
                continue
            action = QAction(text, self)
            if key is not None:
                action.setShortcut(QKeySequence(key))
            action.triggered.connect(lambda _=False, s=slot: s())
            menus[menu].addAction(action)
            self.actions[text.replace("&", "")] = action
        # Esc belongs to whatever has the focus (a drop-down, a text field) first.
        self.actions["Back to all views"].setShortcutContext(Qt.WidgetShortcut)
        for name, text, key in (("labels", "La&bels", None), ("scores", "S&cores", None),
                                ("trails", "T&rails", None),
                                ("follow", "F&ollow the selected track", "F")):
            action = QAction(text, self, checkable=True)
            if key is not None:
                action.setShortcut(QKeySequence(key))
            action.setChecked(getattr(self.overlay, name))
            action.toggled.connect(lambda on, n=name: self.set_overlay(n, on))
            menus["&View"].addAction(action)
            self.actions[text.replace("&", "")] = action

    # -- settings ------------------------------------------------------------------------
    def change_settings(self, overrides: Mapping[str, Any]) -> bool:
        """Hand changed settings to the controller; a refused one is shown in red and
        the panel shows the running values again (nothing else changes)."""
        error = self.controller.change(overrides)
        self._show_settings()
        if error is not None:
            self._show_error(error)
            return False
        self._show_error(None)
        return True

    def _show_settings(self) -> None:
        """The chosen settings in the panel and the title."""
        self.settings_panel.show_config(self.config)
        source = self.config.settings.source.path
        name = f"camera {source}" if isinstance(source, int) \
            else os.path.basename(os.path.normpath(str(source)))
        self.setWindowTitle(f"{name} — objecttracker")

    def restart(self, overrides: Mapping[str, Any], *, start_frame: int = 1) -> bool:
        """A new run from ``start_frame`` with ``overrides`` applied, once the running
        one has ended; a bad setting is shown and changes nothing."""
        error = self.controller.change({}) if not overrides else None
        if overrides:
            try:
                config = self.controller.checked(overrides)
            except UserError as exc:
                error = str(exc)
            else:
                self.controller.config = config
        if error is not None:
            self._show_error(error)
            return False
        self._show_settings()
        self.controller.restart(start_frame=start_frame)
        self._stopping_shown()
        return True

    def restart_run(self) -> None:
        """Run the current settings again from the start of the source."""
        self.restart({})

    def open_source(self, source: str | int) -> bool:
        """Another source: a new run from its first frame, with *Run continuous* on."""
        self.continuous_button.setChecked(True)
        error = self.controller.open_source(source)
        self._show_settings()
        self._show_error(error)
        if error is None:
            self._remember_recent(source)
            self._stopping_shown()
            self._preview_close()
        return error is None

    def _stopping_shown(self) -> None:
        if self.controller.stopping:
            self.status_label.setText(STOPPING_TEXT)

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

    def open_model(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open ONNX model",
                                              os.path.dirname(self.config.settings.network.model),
                                              MODEL_FILTER)
        if path:  # the architecture is read from the model's outputs, as `auto` does
            self.change_settings({"Network.Model": path, "Network.Architecture": "auto"})

    def choose_output_folder(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "Output folder of the run",
                                                str(self.output_folder()))
        if path:
            self.change_settings({"Logger.Path": path, "Logger.Status": True})

    def _dialog_dir(self) -> str:
        source = self.config.settings.source.path
        if isinstance(source, str) and os.path.exists(source):
            return os.path.dirname(os.path.normpath(source))
        return os.getcwd()

    def _remember_recent(self, source: str | int) -> None:
        entry = str(source)
        recent = [entry] + [s for s in self.recent_sources() if s != entry]
        self._recent.setValue("recent_sources", recent[:RECENT_KEPT])
        self._recent.sync()

    def recent_sources(self) -> list[str]:
        """The sources opened last, newest first (kept across sessions)."""
        value = self._recent.value("recent_sources", [])
        return [value] if isinstance(value, str) else [str(v) for v in value or []]

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        for entry in self.recent_sources():
            source: str | int = int(entry) if entry.isdigit() else entry
            action = self.recent_menu.addAction(entry)
            action.triggered.connect(lambda _=False, s=source: self.open_source(s))
        if not self.recent_menu.actions():
            self.recent_menu.addAction("(none yet)").setEnabled(False)

    def dragEnterEvent(self, event) -> None:  # noqa: N802 - Qt's name
        if any(url.isLocalFile() for url in event.mimeData().urls()):
            event.acceptProposedAction()

    def dropEvent(self, event) -> None:  # noqa: N802 - Qt's name
        """A dropped model is loaded; any other file or folder is opened as the source."""
        paths = [url.toLocalFile() for url in event.mimeData().urls() if url.isLocalFile()]
        if not paths:
            return
        event.acceptProposedAction()
        if paths[0].lower().endswith(".onnx"):
            self.change_settings({"Network.Model": paths[0], "Network.Architecture": "auto"})
        else:
            self.open_source(paths[0])

    # -- transport -----------------------------------------------------------------------
    def run_now(self) -> None:
        """*Run now*: ask for one detection; returns at once."""
        self.controller.run_now()

    def set_continuous(self, enabled: bool) -> None:
        self.controller.set_continuous(bool(enabled))

    def toggle_pause(self) -> None:
        """Pause or play the source; a run that has ended plays again from frame 1."""
        self.controller.toggle_pause()
        self._transport_shown()

    def step(self) -> None:
        """One frame on (the next kept frame while stepping back); pauses first."""
        self.controller.step()
        self._after_transport()

    def step_back(self) -> None:
        """One frame back among the frames kept; pauses first."""
        if not self.controller.step_back(self._shown_index()):
            self._notice("no earlier frame kept to step back to")
        self._after_transport()

    def go_to(self, frame: int) -> None:
        """Show source frame ``frame``: at once if kept, else the run restarts there."""
        error = self.controller.go_to(int(frame))
        if error:
            self._show_error(error)
        self._stopping_shown()
        self._after_transport()

    def seek(self, frame: int) -> bool:
        """Restart the run at source frame ``frame`` (files and image folders)."""
        error = self.controller.seek(int(frame))
        if error:
            self._show_error(error)
        self._stopping_shown()
        return error is None

    def stop_run(self) -> None:
        """End the run as the window's closing would: output written, window stays."""
        self.controller.stop()

    def _after_transport(self) -> None:
        self._transport_shown()
        self._redraw = True
        self._tick(force_status=True)

    def _transport_shown(self) -> None:
        paused = self.controller.state.paused or not self.controller.alive
        self.play_button.setText("Play" if paused else "Pause")

    def _focus_goto(self) -> None:
        self.goto_spin.setFocus()
        self.goto_spin.selectAll()

    def _slider_released(self) -> None:
        self._preview_close()
        self.go_to(int(self.frame_slider.value()))

    def _slider_moved(self, value: int) -> None:
        """While dragging: the source's frame there, in the Input view (at most
        :data:`PREVIEW_RATE` times a second; a move in between is shown by a tick)."""
        self._previewing = int(value)
        self.frame_label.setText(f"frame {value}")
        self._show_preview()

    def _show_preview(self) -> None:
        """The frame under the slider's handle in the Input view, when it is not shown
        yet and the preview's rate allows; the live input waits until the drag ends."""
        value = self._previewing
        now = time.monotonic()
        if value is None or value == self._previewed \
                or now - self._drawn_at["preview"] < 1.0 / PREVIEW_RATE:
            return
        self._drawn_at["preview"], self._previewed = now, value
        if self._preview is None:
            self._preview = FramePreview(str(self.config.settings.source.path))
        image = self._preview.frame_at(value)
        if image is None:
            return
        picture, _ = self._fitted(image, self._canvas_size())
        draw_caption(picture, f"preview: frame {value}")
        self.input_view.show_image(bgr_to_qimage(picture), value)
        self.input_view.source = None  # the live input shows again after the drag

    def _preview_close(self) -> None:
        self._previewing = self._previewed = None
        if self._preview is not None:
            self._preview.close()
            self._preview = None

    # -- view modes ----------------------------------------------------------------------
    def toggle_single_view(self, view: FrameView) -> None:
        """Show ``view`` alone (double-click), or all four again."""
        self._single_view = None if self._single_view is view else view
        for other in self.views.values():
            other.setVisible(self._single_view in (None, other))
        self._esc_shown()
        self._views_resized()

    def leave_single_view(self) -> None:
        """Esc: all four views again, and out of full screen."""
        if self._single_view is not None:
            self.toggle_single_view(self._single_view)
        if self.isFullScreen():
            self.toggle_full_screen()

    def toggle_full_screen(self) -> None:
        if self.isFullScreen():
            self.showNormal()
        else:
            self.showFullScreen()
        self._esc_shown()

    def _esc_shown(self) -> None:
        """Esc is the window's only while there is a single view or full screen to
        leave (otherwise it is left to the focused widget: a list, a combo box)."""
        self.actions["Back to all views"].setShortcutContext(
            Qt.WindowShortcut if self.isFullScreen() or self._single_view else Qt.WidgetShortcut)

    def set_overlay(self, name: str, on: bool) -> None:
        """Labels, scores or trails on the Output view on or off."""
        setattr(self.overlay, name, bool(on))
        self._redraw = True

    def _track_selected(self, track_id: int | None) -> None:
        self._redraw = True

    def _views_resized(self) -> None:
        """A view changed size: draw its frame again at the new size (not stretched)."""
        self._redraw = True

    def set_timeline_visible(self, visible: bool) -> None:
        """Show or hide the timeline; hidden, it is not drawn (its data still grows)."""
        self.timeline_enabled = visible
        self.timeline.setVisible(visible)

    # -- output --------------------------------------------------------------------------
    def output_folder(self) -> Path:
        """Where recordings and snapshots go: the run's output folder (or here)."""
        logger = self.config.settings.logger
        return Path(logger.path) if logger.status else Path.cwd()

    def open_output_folder(self) -> None:
        """The output folder in the desktop's file manager; without one, say where it is."""
        folder = self.output_folder()
        if not folder.is_dir():
            self._notice(f"the output folder {folder} does not exist yet")
        elif not QDesktopServices.openUrl(QUrl.fromLocalFile(str(folder))):
            self._notice(f"no file manager to open it here; the output folder is {folder}")
        else:
            self._notice(f"opened {folder}")

    def set_recording(self, enabled: bool) -> None:
        """Start or stop saving every annotated output frame to ``annotated.mp4``."""
        recording = self.controller.recording
        if enabled == recording.recording:
            return
        if not enabled:
            self._finish_recording()
            return
        info = self.worker.opened_info() if self.worker is not None else None
        if info is None or info.size is None:
            self._show_error("nothing to record yet: the source is not open")
            self.record_button.setChecked(False)
            return
        try:
            recording.start(self.output_folder() / RECORDING,
                            info.fps or DEFAULT_RECORDING_FPS, info.size)
        except UserError as exc:
            self._show_error(str(exc))
            self.record_button.setChecked(False)
            return
        self.record_button.setText("Recording…")

    def _finish_recording(self) -> None:
        try:
            info = self.controller.recording.stop()
        except UserError as exc:
            self._show_error(str(exc))
            info = None
        self.record_button.setText("Record")
        if self.record_button.isChecked():
            self.record_button.setChecked(False)
        if info is not None:
            self.last_recording = info
            self._notice(f"recorded {info.frames} frames to {info.path}")

    @property
    def recording(self) -> Any:
        return self.controller.recording

    def save_snapshot_now(self) -> Path | None:
        """The Output view's frame, annotated, as ``snapshots/frame_NNNNNN.png``."""
        shown = self.output_view.source
        if not isinstance(shown, FrameResult) or shown.image is None:
            return None
        path = self.output_folder() / SNAPSHOTS / f"frame_{shown.index:06d}.png"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            saved = save_snapshot(path, annotate(shown))
        except (OSError, UserError) as exc:
            self._show_error(str(exc))
            return None
        self._notice(f"snapshot saved to {saved}")
        return saved

    def export_video(self, destination: str | Path | None = None) -> bool:
        """The finished run, annotated, as a video (on a thread of its own; the status
        line shows its progress)."""
        if self.controller.alive:
            self._show_error("the run is still going: stop it or let it finish, then export")
            return False
        if self.export_thread is not None and self.export_thread.is_alive():
            self._show_error("an export is already running")
            return False
        if destination is None:
            chosen, _ = QFileDialog.getSaveFileName(
                self, "Export annotated video", str(self.output_folder() / "export.mp4"),
                EXPORT_FILTER)
            if not chosen:
                return False
            destination = chosen
        folder, progress = self.output_folder(), [0, None, None]
        self._export_progress = progress

        def report(done: int, total: int | None) -> bool:
            progress[0], progress[1] = done, total
            return not self._closed

        def body() -> None:
            try:
                progress[2] = export_annotated(folder, Path(destination), progress=report)
            except UserError as exc:
                progress[2] = exc
        self.export_thread = threading.Thread(target=body, name="gui-export", daemon=True)
        self.export_thread.start()
        return True

    def _show_export(self) -> None:
        progress = self._export_progress
        if not progress:
            return
        done, total, outcome = progress
        if outcome is None:
            self._notice(f"exporting: frame {done}/{total or '?'}")
            return
        self._export_progress = []
        if isinstance(outcome, UserError):
            self._show_error(str(outcome))
        else:
            self._notice(f"exported {outcome.frames} frames to {outcome.path}")

    # -- display -------------------------------------------------------------------------
    def _tick(self, force_status: bool = False) -> None:
        """Timer slot: act on signals, poll the controller, show what is new."""
        if self.pending_signal is not None and not self._closed:
            self.stop_reason, self._signal_status = STOP_SIGNALS[self.pending_signal]
            self.pending_signal = None
            self.close()
            return
        poll = self.controller.poll()
        snap = poll.snapshot
        if snap is None:
            return
        if poll.started:
            self._started()
        if poll.refused is not None:
            self._show_error(poll.refused)
            self._show_settings()
        new = snap.seq != self._seq
        self._seq = snap.seq
        if self.isVisible() and (new or self._redraw or self._views_behind):
            self._show(snap)
        self._show_preview()
        self._show_status(snap, force_status or not new
                          or snap.status.state != "running" or self.controller.stopping)
        self._feed_timeline(snap)
        self._show_tracks(snap)
        self._follow_slider(snap)
        self._show_export()
        if poll.ended:
            self._run_ended(snap, next_run=poll.next_run)
        self._transport_shown()

    def _started(self) -> None:
        """A new run: its views, slider and timeline start empty."""
        for view in self.views.values():
            view.clear()
        self._seq = -1
        if self.controller.recording.recording:
            self._finish_recording()  # a recording is of one run
        self.timeline.clear()
        self.frame_slider.setRange(1, 1)
        self.frame_label.setText("frame 0")
        self._show_error(None)
        for widget in (self.run_now_button, self.continuous_button, self.step_button,
                       self.stop_button):
            widget.setEnabled(True)
        self._transport_shown()

    def _show_status(self, snap: Snapshot, force: bool) -> None:
        now = time.monotonic()
        if not force and now - self._drawn_at["status"] < STATUS_PERIOD:
            return
        self._drawn_at["status"] = now
        text = self.controller.status_text(snap)
        if self.controller.stopping:
            worker = self.controller.worker
            since = self.controller.state.stopping_since
            stuck = since is not None and now - since > STOP_TIMEOUT and worker is not None \
                and worker.alive
            text = (f"the previous run has not stopped in {STOP_TIMEOUT:.0f} s (a call "
                    "inside a library); the new run starts when it has" if stuck
                    else f"{STOPPING_TEXT} | {text}")
        if text != self.status_label.text():
            self.status_label.setText(text)

    def _feed_timeline(self, snap: Snapshot) -> None:
        """The frames out since the last tick, with the rates of now; redrawn at
        :data:`TIMELINE_RATE` (a redraw skipped for the rate comes on a later tick)."""
        status = snap.status
        fps = (status.fps_network, status.fps_tracker, status.fps_pipeline)
        records = [TimelineRecord(index, kind, *fps)
                   for index, kind in self.controller.frame_log.drain()]
        if records:
            self.timeline.add(records)
            self._timeline_behind = True
        now = time.monotonic()
        if self.timeline_enabled and self._timeline_behind \
                and now - self._drawn_at["timeline"] >= 1.0 / TIMELINE_RATE:
            self._drawn_at["timeline"] = now
            self._timeline_behind = False
            self.timeline.set_current(self._shown_index())
            self.timeline.refresh(force=True)
        recording = self.controller.recording
        if recording.error:
            self._show_error(f"recording stopped: {recording.error}")
            recording.error = None
            self._finish_recording()

    def _show_tracks(self, snap: Snapshot) -> None:
        now = time.monotonic()
        if not self.docks["tracks"].isVisible() \
                or now - self._drawn_at["tracks"] < 1.0 / TRACK_LIST_RATE:
            return
        self._drawn_at["tracks"] = now
        self.track_list.show_rows(self.controller.tracks.rows(self._shown_index()))

    def _follow_slider(self, snap: Snapshot) -> None:
        """The slider and its label follow the Input view (the source's position)."""
        camera = snap.camera
        if camera is None or self.frame_slider.isSliderDown():
            return
        total = snap.status.total
        self.frame_slider.setMaximum(total or max(self.frame_slider.maximum(), camera.index))
        if self.frame_slider.value() != camera.index:
            self.frame_slider.setValue(camera.index)
        label = f"frame {camera.index}"
        if self.frame_label.text() != label:
            self.frame_label.setText(label)

    def _shown_index(self) -> int | None:
        shown = self.output_view.source
        return shown.index if isinstance(shown, FrameResult) else None

    def _canvas_size(self) -> tuple[int, int]:
        """One size for every view (the smallest visible canvas): a frame scaled for
        one view serves the others, this tick and the next ones."""
        return min((view.canvas.width(), view.canvas.height())
                   for view in self.views.values() if view.isVisible()) \
            if any(v.isVisible() for v in self.views.values()) else (160, 120)

    def _fitted(self, image: Any, canvas: tuple[int, int]) -> tuple[Any, float]:
        size = fit((image.shape[1], image.shape[0]), canvas)
        key = (id(image), size)
        entry = self._resized.get(key)
        if entry is None or entry[0] is not image:  # (an id can be reused)
            entry = self._resized[key] = (image, scaled(image, size))
            while len(self._resized) > RESIZED_KEPT:
                self._resized.pop(next(iter(self._resized)))
        return entry[1].copy(), size[0] / image.shape[1]

    def _show(self, snap: Snapshot) -> None:
        """Redraw the views whose content is new (all of them after a resize): Output
        on every tick, the others at most :data:`SECONDARY_DISPLAY_FPS` times a second
        (both fewer when the run is not paced: :data:`UNPACED_OUTPUT_FPS`)."""
        now = time.monotonic()
        worker = self.controller.worker
        info = worker.opened_info() if worker is not None else None
        paced = info is None or info.is_live or worker.read_period is not None \
            or self.controller.state.paused
        canvas = self._canvas_size()
        redraw, self._redraw = self._redraw, False
        self._views_behind = False
        shown = self.controller.shown_result(snap)
        tracker = shown if self.controller.state.reviewing is not None else snap.tracker
        contents = ((self.output_view, shown), (self.input_view, snap.camera),
                    (self.tracker_view, tracker), (self.network_view, snap.network))
        for view, content in contents:
            if view is self.input_view and self._previewing is not None:
                continue  # the slider's preview holds it
            if content is None or not view.isVisible() \
                    or (content is view.source and not redraw):
                continue
            rate = (None if paced else UNPACED_OUTPUT_FPS) if view is self.output_view \
                else SECONDARY_DISPLAY_FPS if paced else SECONDARY_DISPLAY_FPS / 2
            if rate is not None and not redraw and now - view.shown_at < 1.0 / rate:
                self._views_behind = True  # drawn on a later tick
                continue
            image, objects, origin = self._followed(content) if view is self.output_view \
                else (content.image, None, (0, 0))
            picture, scale = self._fitted(image, canvas)
            caption = self._draw(view, picture, content, scale, (objects, origin))
            draw_caption(picture, caption)
            view.show_image(bgr_to_qimage(picture), content.index)
            view.source, view.shown_at = content, now

    def _followed(self, content: FrameResult) -> tuple[Any, list[Any], tuple[int, int]]:
        """The Output view's frame, its objects and the frame's origin in the source:
        the whole frame, or (View → Follow) the part around the selected track."""
        selected = self.track_list.selected_id
        target = next((o for o in content.objects if o.id == selected), None) \
            if self.overlay.follow else None
        if target is None:
            return content.image, content.objects, (0, 0)
        height, width = content.image.shape[:2]
        x1, y1, x2, y2 = follow_window((width, height), target.box)
        objects = [replace(o, box=(o.box[0] - x1, o.box[1] - y1, o.box[2], o.box[3]))
                   for o in content.objects]
        return content.image[y1:y2, x1:x2], objects, (x1, y1)

    def _draw(self, view: FrameView, picture: Any, content: Any, scale: float,
              followed: tuple[Any, tuple[int, int]]) -> str:
        """The overlay of ``view`` on ``picture`` (the Output view's ``followed``
        objects, moved to the part of the frame shown); its caption."""
        if view is self.input_view:
            return f"frame {content.index}"
        if view is self.output_view:
            overlay, (objects, (x1, y1)) = self.overlay, followed
            trails = {track: [(x - x1, y - y1) for x, y in points] for track, points
                      in self.controller.tracks.trails(content.index).items()} \
                if overlay.trails else None
            draw_tracks(picture, objects, scale, labels=overlay.labels,
                        scores=overlay.scores, highlight=self.track_list.selected_id,
                        trails=trails)
            zoom = "  following" if (x1, y1) != (0, 0) or objects is not content.objects else ""
            return f"frame {content.index}  {content.source}  " \
                   f"{len(content.objects)} objects{zoom}"
        if view is self.tracker_view:
            draw_tracks(picture, content.objects, scale, labels=False)
            return f"frame {content.index}  {len(content.objects)} tracks"
        draw_detections(picture, content.detections, scale)
        return f"frame {content.index}  {len(content.detections)} detections  " \
               f"{content.seconds * 1000:.0f} ms"

    def _run_ended(self, snap: Snapshot, *, next_run: bool) -> None:
        """The run of ``snap`` ended: its summary line and error, from the snapshot (its
        worker thread may still be on its way out; a next run's worker is another)."""
        if self.controller.recording.recording:
            self._finish_recording()
        if next_run:
            return  # Loop's next run, or a restart, has begun
        for widget in (self.run_now_button, self.continuous_button, self.step_button,
                       self.stop_button):
            widget.setEnabled(False)
        output = self.config.settings.logger.path if self.config.settings.logger.status \
            else None
        if snap.summary is not None and self.verbose:
            print(summary_line(snap.summary, output), file=sys.stderr)
        if snap.status.error:
            self._show_error(snap.status.error)
            if self.verbose:
                print(f"objecttracker: error: {snap.status.error}", file=sys.stderr)

    def _show_error(self, message: str | None) -> None:
        if message:
            first = message.strip().splitlines()[0] if message.strip() else message
            self.error_label.setText(f"error: {first}")
            self.error_label.show()
        else:
            self.error_label.clear()
            self.error_label.hide()

    def _notice(self, message: str) -> None:
        """A line under the status that says what a command did (selectable)."""
        self.notice_label.setText(message)
        self.notice_label.show()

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
            self._preview_close()
            self.controller.close(self.stop_reason)
            if not self.controller.join(STOP_TIMEOUT):
                print(f"objecttracker: the pipeline did not stop within {STOP_TIMEOUT:.0f} s",
                      file=sys.stderr)
            else:
                self._tick()  # show and report its end
            if self.export_thread is not None:
                self.export_thread.join(STOP_TIMEOUT)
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


def _hbox(*widgets: QWidget) -> QHBoxLayout:
    row = QHBoxLayout()
    for widget in widgets:
        row.addWidget(widget)
    return row


def run_gui(config: Config, args: Any, signals: StopSignals | None = None) -> int:
    """The command line's GUI mode: build the first run (bad input raises ``UserError``
    before any window opens), show the window, and return the exit status.

    ``signals`` are the command's handlers, which only record: a stop signal that came
    while the run and the window were built (the pipeline may have written frames by
    then) closes the window on its first tick, as one that comes later does."""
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
    if signals is not None and signals.first is not None:
        window.pending_signal = signals.first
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
