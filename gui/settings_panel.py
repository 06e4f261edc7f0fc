"""The settings dock's widgets: each shows the running configuration's value and asks
for a change through one signal.

:class:`SettingsPanel` never applies anything itself: it emits :attr:`~SettingsPanel.changed`
with the dotted keys and values the user picked, and the window hands them to the
:class:`~objecttracker.gui.controller.RunController`.  A refused change is shown by
:meth:`SettingsPanel.show_config` putting the running values back.  The spin boxes
apply their arrows' steps too (after a short pause, so a burst of clicks is one
change), not only Enter.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

from PyQt5.QtCore import Qt, QTimer, pyqtSignal
from PyQt5.QtWidgets import (QAbstractSpinBox, QComboBox, QDoubleSpinBox, QFormLayout,
                             QHBoxLayout, QLabel, QLineEdit, QPushButton, QSpinBox, QWidget)

from objecttracker.network.backends import BACKENDS
from objecttracker.pipeline.config import KEYS, Config, score_thresholds
from objecttracker.pipeline.schedulers import scheduler_names

#: Milliseconds a spin box waits after the last arrow step before it applies the value.
SPIN_SETTLE_MS = 300


def setting_tooltip(name: str) -> str:
    """The config reference's text for key ``name`` (docs/configuration.md says the same)."""
    return f"{name}: {KEYS[name].help}"


def tracker_choices() -> list[tuple[str, str, str]]:
    """(label, Tracker.Lib, Tracker.Type) for every tracker the registry offers."""
    from objecttracker.tracker.multi import MOTION_ONLY
    from objecttracker.tracker.single import TRACKER_TYPES

    choices = [(f"{kind} ({lib})", lib, kind)
               for lib, kinds in TRACKER_TYPES.items() for kind in kinds]
    choices.append(("NONE (motion model only)", "opencv", MOTION_ONLY))
    return choices


def _settling_spin(spin: QAbstractSpinBox, apply: Any) -> None:
    """Apply ``spin``'s value on Enter, on focus-out and a moment after arrow steps."""
    spin.setKeyboardTracking(False)  # typed digits apply on Enter, not per key
    timer = QTimer(spin)
    timer.setSingleShot(True)
    timer.setInterval(SPIN_SETTLE_MS)
    timer.timeout.connect(apply)
    spin.valueChanged.connect(lambda _: timer.start())
    spin.editingFinished.connect(lambda: (timer.stop(), apply()))


class SettingsPanel(QWidget):
    """Model, backend, classes, confidence, scheduler, interval, tracker, camera and
    output folder; :attr:`changed` carries the keys the user changed."""

    changed = pyqtSignal(dict)
    open_model = pyqtSignal()
    open_camera = pyqtSignal(int)
    choose_output = pyqtSignal()
    open_output = pyqtSignal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._config: Config | None = None
        self._build()

    def _build(self) -> None:  # a widget builder: one row per setting
        self.model_label = QLabel()
        self.model_label.setWordWrap(True)
        self.model_button = QPushButton("Model…")
        self.model_button.clicked.connect(self.open_model.emit)
        self.backend_combo = self._choice("Network.Backend", BACKENDS)
        self.classes_edit = QLineEdit()
        self.classes_edit.setPlaceholderText("all classes")
        self.classes_edit.editingFinished.connect(self._classes_edited)
        self.confidence_spin = QDoubleSpinBox()
        self.confidence_spin.setRange(0.01, 1.0)
        self.confidence_spin.setSingleStep(0.05)
        self.confidence_spin.setDecimals(2)
        _settling_spin(self.confidence_spin, lambda: self._ask(
            "Network.Confidence", round(self.confidence_spin.value(), 2)))
        self.scheduler_combo = self._choice("Tracker.Scheduler", scheduler_names())
        self.interval_spin = QSpinBox()
        self.interval_spin.setRange(1, 1000)
        _settling_spin(self.interval_spin, lambda: self._ask(
            "Tracker.Interval", int(self.interval_spin.value())))
        self.tracker_combo = QComboBox()
        for label, lib, kind in tracker_choices():
            self.tracker_combo.addItem(label, (lib, kind))
        self.tracker_combo.activated.connect(self._tracker_chosen)
        self.device_spin = QSpinBox()
        self.device_spin.setRange(0, 63)
        self.camera_button = QPushButton("Open camera")
        self.camera_button.clicked.connect(
            lambda: self.open_camera.emit(int(self.device_spin.value())))
        self.output_label = QLabel()
        self.output_label.setWordWrap(True)
        self.output_label.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.output_button = QPushButton("Output folder…")
        self.output_button.clicked.connect(self.choose_output.emit)
        self.open_output_button = QPushButton("Open output folder")
        self.open_output_button.clicked.connect(self.open_output.emit)
        for widget, key in ((self.model_label, "Network.Model"),
                            (self.model_button, "Network.Model"),
                            (self.backend_combo, "Network.Backend"),
                            (self.classes_edit, "Network.Classes"),
                            (self.confidence_spin, "Network.Confidence"),
                            (self.scheduler_combo, "Tracker.Scheduler"),
                            (self.interval_spin, "Tracker.Interval"),
                            (self.tracker_combo, "Tracker.Type"),
                            (self.device_spin, "Source.Path"),
                            (self.output_label, "Logger.Path"),
                            (self.output_button, "Logger.Path")):
            widget.setToolTip(setting_tooltip(key))
        for combo in (self.backend_combo, self.scheduler_combo, self.tracker_combo):
            combo.setSizeAdjustPolicy(QComboBox.AdjustToMinimumContentsLengthWithIcon)
            combo.setMinimumContentsLength(8)  # a long choice must not widen the dock
        form = QFormLayout(self)
        form.addRow("Model:", _row(self.model_label, self.model_button))
        form.addRow("Backend:", self.backend_combo)
        form.addRow("Classes:", self.classes_edit)
        form.addRow("Confidence:", self.confidence_spin)
        form.addRow("Scheduler:", self.scheduler_combo)
        form.addRow("Interval:", self.interval_spin)
        form.addRow("Tracker:", self.tracker_combo)
        form.addRow("Camera:", _row(self.device_spin, self.camera_button))
        form.addRow("Output:", self.output_label)
        form.addRow("", self.output_button)
        form.addRow("", self.open_output_button)
        self.setMinimumWidth(270)

    def _choice(self, name: str, choices: Sequence[str]) -> QComboBox:
        combo = QComboBox()
        for choice in choices:
            combo.addItem(choice, choice)
        combo.activated.connect(lambda _: self._ask(name, combo.currentData()))
        return combo

    def _ask(self, name: str, value: Any) -> None:
        if self._config is not None and self._config[name] != value:
            self.changed.emit({name: value})

    def _classes_edited(self) -> None:
        names = [part.strip() for part in self.classes_edit.text().split(",") if part.strip()]
        self._ask("Network.Classes", names)

    def _tracker_chosen(self, index: int) -> None:
        lib, kind = self.tracker_combo.itemData(index)
        if self._config is None:
            return
        tracker = self._config.settings.tracker
        if (lib, kind) != (tracker.lib.lower(), tracker.type.upper()):
            self.changed.emit({"Tracker.Lib": lib, "Tracker.Type": kind})

    def show_config(self, config: Config) -> None:
        """Show ``config``'s values (the running ones, or a refused change undone)."""
        self._config = config
        settings = config.settings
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
        for spin, value in ((self.interval_spin, int(settings.tracker.interval)),
                            (self.confidence_spin, score_thresholds(config)[0])):
            spin.blockSignals(True)  # showing a value is not asking for it
            spin.setValue(value)
            spin.blockSignals(False)
        self.interval_spin.setEnabled(settings.tracker.scheduler == "interval")
        self.classes_edit.setText(", ".join(settings.network.classes))
        self.model_label.setText(os.path.basename(settings.network.model))
        output = settings.logger.path if settings.logger.status else None
        self.output_label.setText(output or "(not written: Logger.Status is false)")
        self.open_output_button.setEnabled(output is not None)
        if isinstance(settings.source.path, int):
            self.device_spin.setValue(settings.source.path)


def _row(*widgets: QWidget) -> QHBoxLayout:
    row = QHBoxLayout()
    for i, widget in enumerate(widgets):
        row.addWidget(widget, 1 if i == 0 else 0)
    return row
