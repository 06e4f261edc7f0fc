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
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from PyQt5.QtCore import Qt, QTimer
from PyQt5.QtGui import QGuiApplication, QKeySequence
from PyQt5.QtWidgets import (QAction, QApplication, QComboBox, QFileDialog, QGridLayout,
                             QHBoxLayout, QLabel, QMainWindow, QPushButton, QSpinBox, QVBoxLayout,
                             QWidget)

from objecttracker.core.errors import UserError
from objecttracker.core.types import FrameResult, RunSummary
from objecttracker.gui.render import draw_caption, draw_detections, draw_tracks, scaled
from objecttracker.gui.views import FrameView, bgr_to_qimage
from objecttracker.gui.worker import OpenedRun, PipelineWorker, Snapshot, Status, open_run
from objecttracker.network.base import Detector
from objecttracker.pipeline.config import Config
from objecttracker.pipeline.exits import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_SIGINT,
                                          EXIT_SIGTERM)

#: Seconds to wait for a stopped pipeline's threads (a stream read may block for 5 s).
STOP_TIMEOUT = 30.0
#: Most redraws per second: the screen's refresh rate, capped here.  Video sources run
#: at 7-30 FPS; a batch run may output 60 FPS, and redrawing all of those would take
#: CPU from the pipeline (on 2 cores) without showing anything the eye can follow.
MAX_DISPLAY_FPS = 30.0
#: Seconds between updates of the status line (its figures are 2-s averages anyway).
STATUS_PERIOD = 0.25
VIDEO_FILTER = ("Videos and images (*.avi *.mp4 *.mkv *.mov *.mpg *.mpeg *.webm *.jpg "
                "*.jpeg *.png *.bmp *.tif *.tiff *.webp);;All files (*)")
MODEL_FILTER = "ONNX models (*.onnx);;All files (*)"


def tracker_choices() -> list[tuple[str, str, str]]:
    """(label, Tracker.Lib, Tracker.Type) for every tracker the registry offers."""
    from objecttracker.tracker.multi import MOTION_ONLY
    from objecttracker.tracker.single import TRACKER_TYPES

    choices = [(f"{kind} ({lib})", lib, kind)
               for lib, kinds in TRACKER_TYPES.items() for kind in kinds]
    choices.append(("NONE (motion model only)", "opencv", MOTION_ONLY))
    return choices


def detector_choices() -> list[str]:
    """Detector architectures registered in :mod:`objecttracker.network.registry`, after ``auto``
    (the decoder chosen from the model's outputs) where the registry offers it."""
    from objecttracker.network import registry

    names = registry.available()
    auto = getattr(registry, "AUTO", None)
    return ([auto] if auto and auto not in names else []) + names


def format_status(status: Status) -> str:
    """The status line: FPS of network, tracker and pipeline, regime, buffer, drops, frame."""
    total = status.total if status.total else "?"
    state = status.state
    if state == "finished":
        state = f"finished ({status.end_reason})"
    elif state == "failed":
        state = "failed"
    return (f"network {status.fps_network:.1f} FPS | tracker {status.fps_tracker:.1f} FPS | "
            f"pipeline {status.fps_pipeline:.1f} FPS | regime {status.regime} | "
            f"buffer {status.buffer_len} | dropped {status.dropped} | "
            f"detections {status.detections} | frame {status.frame}/{total} | {state}")


def summary_line(summary: RunSummary, output: str | None) -> str:
    """The one line a headless run prints at its end."""
    return (f"objecttracker: {summary['frames_out']} frames "
            f"({summary['frames_dropped']} dropped, {summary['detections_run']} detections) "
            f"in {summary['wall_seconds']:.1f} s, {summary['fps_pipeline']:.1f} FPS; "
            f"end: {summary['end_reason']}" + (f"; output in {output}" if output else ""))


class MainWindow(QMainWindow):
    """Input, Output, Network and Tracker views, the two run buttons and the settings.

    ``opened`` is a first run already built (:func:`objecttracker.gui.worker.open_run`); without it
    the window builds one from ``config``.  ``continuous`` is the initial state of
    *Run continuous*.  ``extra_sinks`` receive every result in the worker thread
    (tests), ``detector_factory`` replaces :func:`objecttracker.pipeline.runner.build_detector`.
    ``screenshot`` is a PNG path written when the window closes.
    """

    def __init__(self, config: Config, *, realtime: bool = False, continuous: bool = True,
                 opened: OpenedRun | None = None,
                 detector_factory: Callable[[Config], Detector] | None = None,
                 extra_sinks: Sequence[Callable[[FrameResult], None]] = (),
                 display_fps: float | None = None, screenshot: str | Path | None = None,
                 verbose: bool = False) -> None:
        super().__init__()
        self.config = config
        self.realtime = realtime
        self.exit_status = EXIT_OK  # final once the window has closed
        self.crashed = False  # an exception escaped a slot (set by run_gui's hook)
        self._signal_status: int | None = None
        self.screenshot_path = Path(screenshot) if screenshot else None
        self.verbose = verbose  # print each run's summary line on stderr (command line)
        self.stop_reason = "stopped"
        self.runs_started = 0
        self._detector_factory = detector_factory
        self._extra_sinks = list(extra_sinks)
        self._closed = False
        self._seq = -1
        self._reported = False
        self._status_shown_at = 0.0
        self.pending_signal: int | None = None  # set by a signal handler, acted on by the timer
        self.worker: PipelineWorker | None = None

        self.setWindowTitle("objecttracker")
        self._build_widgets(continuous)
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
        self.run_now_button.setToolTip("one detection on the newest frame, then keep "
                                       "tracking from there")
        self.run_now_button.clicked.connect(self.run_now)
        self.continuous_button = QPushButton("Run continuous")
        self.continuous_button.setCheckable(True)
        self.continuous_button.setChecked(continuous)
        self.continuous_button.setToolTip("scheduled detection on/off (off: tracking only)")
        self.continuous_button.toggled.connect(self.set_continuous)

        self.detector_combo = QComboBox()
        for name in detector_choices():
            self.detector_combo.addItem(name, name)
        self.detector_combo.activated.connect(self._detector_chosen)
        self.tracker_combo = QComboBox()
        for label, lib, kind in tracker_choices():
            self.tracker_combo.addItem(label, (lib, kind))
        self.tracker_combo.activated.connect(self._tracker_chosen)
        self.device_spin = QSpinBox()
        self.device_spin.setRange(0, 63)
        self.device_spin.setToolTip("camera device index")
        self.camera_button = QPushButton("Open camera")
        self.camera_button.clicked.connect(self.open_camera)

        controls = QHBoxLayout()
        controls.addWidget(self.run_now_button)
        controls.addWidget(self.continuous_button)
        controls.addSpacing(16)
        controls.addWidget(QLabel("Detector:"))
        controls.addWidget(self.detector_combo)
        controls.addWidget(QLabel("Tracker:"))
        controls.addWidget(self.tracker_combo)
        controls.addSpacing(16)
        controls.addWidget(QLabel("Device:"))
        controls.addWidget(self.device_spin)
        controls.addWidget(self.camera_button)
        controls.addStretch(1)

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

        central = QWidget()
        layout = QVBoxLayout(central)
        layout.setContentsMargins(6, 6, 6, 2)
        layout.addLayout(controls)
        layout.addLayout(grid, 1)
        self.setCentralWidget(central)

        self.status_label = QLabel("starting")
        self.status_label.setObjectName("status")
        self.status_label.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.source_label = QLabel("")
        self.statusBar().addWidget(self.status_label, 1)
        self.statusBar().addPermanentWidget(self.source_label)
        self.error_label = QLabel("")
        self.error_label.setStyleSheet("color: #c00000")
        self.error_label.setWordWrap(True)
        self.error_label.hide()
        layout.addWidget(self.error_label)
        self._sync_choices()

    @property
    def views(self) -> dict[str, FrameView]:
        return {"input": self.input_view, "output": self.output_view,
                "network": self.network_view, "tracker": self.tracker_view}

    def _build_menu(self) -> None:
        menu = self.menuBar().addMenu("&File")
        for text, slot, key in (
                ("Open &video or image…", self.open_video, QKeySequence.Open),
                ("Open &folder (images or MOT sequence)…", self.open_folder, None),
                ("Open &camera (device index)", self.open_camera, None),
                ("Open &model…", self.open_model, None)):
            action = QAction(text, self)
            if key is not None:
                action.setShortcut(key)
            action.triggered.connect(slot)
            menu.addAction(action)
        menu.addSeparator()
        quit_action = QAction("&Quit", self)
        quit_action.setShortcut(QKeySequence.Quit)
        quit_action.triggered.connect(self.close)
        menu.addAction(quit_action)

    def _sync_choices(self) -> None:
        """Show the config's detector and tracker in the combo boxes."""
        index = self.detector_combo.findData(self.config["Network.Architecture"].lower())
        if index >= 0:
            self.detector_combo.setCurrentIndex(index)
        wanted = (self.config["Tracker.Lib"].lower(), self.config["Tracker.Type"].upper())
        for i in range(self.tracker_combo.count()):
            lib, kind = self.tracker_combo.itemData(i)
            if (lib, kind) == wanted or (kind == wanted[1] == "NONE"):
                self.tracker_combo.setCurrentIndex(i)
                break
        source = self.config["Source.Path"]
        if isinstance(source, int):
            self.device_spin.setValue(source)
            self.source_label.setText(f"camera {source}")
        else:
            self.source_label.setText(os.path.basename(os.path.normpath(str(source))))

    # -- commands ------------------------------------------------------------------------
    def run_now(self) -> None:
        """*Run now*: ask for one detection; returns at once."""
        if self.worker is not None:
            self.worker.request_detection()

    def set_continuous(self, enabled: bool) -> None:
        if self.worker is not None:
            self.worker.set_continuous(bool(enabled))

    def open_video(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open video or image",
                                              self._dialog_dir(), VIDEO_FILTER)
        if path:
            self.restart({"Source.Path": path})

    def open_folder(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "Open image folder or MOT sequence",
                                                self._dialog_dir())
        if path:
            self.restart({"Source.Path": path})

    def open_camera(self) -> None:
        self.restart({"Source.Path": int(self.device_spin.value())})

    def open_model(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open ONNX model",
                                              os.path.dirname(self.config["Network.Model"]),
                                              MODEL_FILTER)
        if path:
            self.restart({"Network.Model": path})

    def _dialog_dir(self) -> str:
        source = self.config["Source.Path"]
        if isinstance(source, str) and os.path.exists(source):
            return os.path.dirname(os.path.normpath(source))
        return os.getcwd()

    def _detector_chosen(self, index: int) -> None:
        name = self.detector_combo.itemData(index)
        if name != self.config["Network.Architecture"].lower():
            self.restart({"Network.Architecture": name})

    def _tracker_chosen(self, index: int) -> None:
        lib, kind = self.tracker_combo.itemData(index)
        if (lib, kind) != (self.config["Tracker.Lib"].lower(),
                           self.config["Tracker.Type"].upper()):
            self.restart({"Tracker.Lib": lib, "Tracker.Type": kind})

    def restart(self, overrides: Mapping[str, Any]) -> bool:
        """Stop the running pipeline (join its threads, write its logs) and start a new
        one with ``overrides`` applied; a bad setting is shown and changes nothing."""
        try:
            config = self.config.with_overrides(dict(overrides), origin="GUI")
        except UserError as exc:
            self._show_error(str(exc))
            return False
        self._stop_worker("stopped")
        self.config = config
        self._sync_choices()
        self._start_worker(config)
        return True

    # -- the worker ----------------------------------------------------------------------
    def _start_worker(self, config: Config, opened: OpenedRun | None = None) -> None:
        for view in self.views.values():
            view.clear()
        self._show_error(None)
        self._seq = -1
        self._reported = False
        self.worker = PipelineWorker(config, realtime=self.realtime,
                                     continuous=self.continuous_button.isChecked(),
                                     opened=opened, detector_factory=self._detector_factory,
                                     extra_sinks=self._extra_sinks)
        self.runs_started += 1
        self.run_now_button.setEnabled(True)
        self.continuous_button.setEnabled(True)
        self.worker.start()

    def _stop_worker(self, reason: str) -> None:
        worker = self.worker
        if worker is None:
            return
        worker.stop(reason)
        if not worker.join(STOP_TIMEOUT):
            print(f"objecttracker: the pipeline did not stop within {STOP_TIMEOUT:.0f} s",
                  file=sys.stderr)
        self._tick()  # show and report its end

    # -- display -------------------------------------------------------------------------
    def _tick(self, force_status: bool = False) -> None:
        """Timer slot: act on signals, then show the newest snapshot if it is new."""
        if self.pending_signal is not None and not self._closed:
            interrupted = self.pending_signal == signal.SIGINT
            self.stop_reason = "interrupted" if interrupted else "terminated"
            self._signal_status = EXIT_SIGINT if interrupted else EXIT_SIGTERM
            self.pending_signal = None
            self.close()
            return
        worker = self.worker
        if worker is None:
            return
        snap = worker.mailbox.snapshot()
        if snap.seq == self._seq and not force_status:
            return
        self._seq = snap.seq
        if self.isVisible():
            self._show(snap)
        ended = snap.status.state in ("finished", "failed")
        now = time.monotonic()
        if ended or force_status or now - self._status_shown_at >= STATUS_PERIOD:
            self._status_shown_at = now
            text = format_status(snap.status)
            if text != self.status_label.text():
                self.status_label.setText(text)
        if snap.status.state in ("finished", "failed") and not self._reported:
            self._reported = True
            self._run_ended(worker, snap)

    def _show(self, snap: Snapshot) -> None:
        """Redraw the views whose content is new; a frame is scaled once for the views
        showing it (Output and Tracker usually show the same frame)."""
        resized: dict[tuple[int, tuple[int, int]], Any] = {}

        def fitted(image: Any, view: FrameView) -> tuple[Any, float]:
            size = view.target_size((image.shape[1], image.shape[0]))
            key = (id(image), size)
            if key not in resized:
                resized[key] = scaled(image, size)
            return resized[key], size[0] / image.shape[1]

        camera = snap.camera
        if camera is not None and camera is not self.input_view.source:
            picture, _ = fitted(camera.image, self.input_view)
            picture = draw_caption(picture.copy(), f"frame {camera.index}")
            self.input_view.show_image(bgr_to_qimage(picture), camera.index)
            self.input_view.source = camera
        latest = snap.latest
        if latest is not None and latest is not self.output_view.source:
            picture, scale = fitted(latest.image, self.output_view)
            picture = draw_tracks(picture.copy(), latest.objects, scale)
            draw_caption(picture, f"frame {latest.index}  {latest.source}  "
                                  f"{len(latest.objects)} objects")
            self.output_view.show_image(bgr_to_qimage(picture), latest.index)
            self.output_view.source = latest
        tracked = snap.tracker
        if tracked is not None and tracked is not self.tracker_view.source:
            picture, scale = fitted(tracked.image, self.tracker_view)
            picture = draw_tracks(picture.copy(), tracked.objects, scale, labels=False)
            draw_caption(picture, f"frame {tracked.index}  {len(tracked.objects)} tracks")
            self.tracker_view.show_image(bgr_to_qimage(picture), tracked.index)
            self.tracker_view.source = tracked
        network = snap.network
        if network is not None and network is not self.network_view.source:
            picture, scale = fitted(network.image, self.network_view)
            picture = draw_detections(picture.copy(), network.detections, scale)
            draw_caption(picture, f"frame {network.index}  {len(network.detections)} "
                                  f"detections  {network.seconds * 1000:.0f} ms")
            self.network_view.show_image(bgr_to_qimage(picture), network.index)
            self.network_view.source = network

    def _run_ended(self, worker: PipelineWorker, snap: Snapshot) -> None:
        self.run_now_button.setEnabled(False)
        self.continuous_button.setEnabled(False)
        output = self.config["Logger.Path"] if self.config["Logger.Status"] else None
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

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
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
