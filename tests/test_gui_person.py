"""The GUI as a person uses it: the bugs of issue 28, each through real key presses and
mouse clicks (pytest-qt) on a real window running the real model on TUD-Campus.

Each test failed on the window before the controller redesign; together they are the
scripted run-through of the actions a person trips over.
"""

from __future__ import annotations

import os
import re

os.environ["QT_QPA_PLATFORM"] = "offscreen"  # before any QApplication exists

import numpy as np
import pytest
import yaml

from tests.test_gui import make_config, newest, open_window, settle  # noqa: F401 - fixture

pytest.importorskip("PyQt5.QtWidgets")
pytest.importorskip("pytestqt")

from PyQt5.QtCore import QPoint, Qt  # noqa: E402
from PyQt5.QtWidgets import QApplication, QStyle, QStyleOptionSpinBox  # noqa: E402

from objecttracker.gui.render import fit  # noqa: E402

FRAME_IN_STATUS = re.compile(r"frame (\d+)/\S+ \| (.+)$")


def press(qtbot, window, key, modifier=Qt.NoModifier) -> None:
    """A key pressed as a person does: it goes to the widget with the focus (the
    Output view, which has it when the window opens or after a click on it)."""
    if QApplication.activeWindow() is not window:  # shortcuts are the active window's
        # Under the offscreen platform a closed drop-down stays the active window;
        # a window manager would give the focus back to the main window.
        QApplication.setActiveWindow(window)
    qtbot.keyClick(window.focusWidget() or window, key, modifier)


def status_frame_and_state(window) -> tuple[int, str]:
    match = FRAME_IN_STATUS.search(window.status_label.text())
    assert match, window.status_label.text()
    return int(match.group(1)), match.group(2)


def watched(tud_campus, yolox_model, tmp_path, **overrides):
    """TUD-Campus replayed at 8 FPS, so a run lasts long enough to act in."""
    return make_config(tud_campus, yolox_model, tmp_path / "out", Source_Fps=8,
                       **overrides)


def still_running(qtbot, window, worker, recorder) -> None:
    """The same run goes on: the worker is alive and new frames keep coming."""
    count = len(recorder.rows)
    qtbot.waitUntil(lambda: len(recorder.rows) >= count + 2, timeout=30_000)
    assert window.worker is worker and worker.alive and window.runs_started == 1
    assert worker.mailbox.snapshot().status.state == "running"


def test_esc_in_a_drop_down_or_a_field_does_not_stop_the_run(qtbot, open_window, tud_campus,
                                                             yolox_model, tmp_path) -> None:
    """Bug 1: Esc closes the Speed and Tracker drop-downs and leaves the Classes field;
    the run goes on (Stop is Ctrl+.)."""
    window, recorder = open_window(watched(tud_campus, yolox_model, tmp_path), realtime=True)
    qtbot.waitUntil(lambda: len(recorder.rows) >= 2, timeout=30_000)
    worker = window.worker
    for combo in (window.speed_combo, window.settings_panel.tracker_combo):
        qtbot.mouseClick(combo, Qt.LeftButton)
        qtbot.waitUntil(lambda: combo.view().isVisible(), timeout=5_000)
        qtbot.keyClick(combo.view(), Qt.Key_Escape)
        qtbot.waitUntil(lambda: not combo.view().isVisible(), timeout=5_000)
        still_running(qtbot, window, worker, recorder)
    field = window.settings_panel.classes_edit
    qtbot.mouseClick(field, Qt.LeftButton)
    qtbot.keyClick(field, Qt.Key_Escape)
    still_running(qtbot, window, worker, recorder)
    qtbot.mouseClick(window.output_view, Qt.LeftButton)  # the keys are the window's again
    press(qtbot, window, Qt.Key_Period, Qt.ControlModifier)  # Stop
    qtbot.waitUntil(lambda: not worker.alive, timeout=30_000)
    assert worker.summary["end_reason"] == "stopped" and len(recorder.rows) < 71


def test_a_bad_setting_is_refused_and_the_run_goes_on(qtbot, open_window, tud_campus,
                                                      yolox_model, tmp_path) -> None:
    """Bug 2: 'dragon' typed in Classes + Enter shows in red and changes nothing: the
    field shows the running value again and the same run goes on."""
    window, recorder = open_window(watched(tud_campus, yolox_model, tmp_path), realtime=True)
    qtbot.waitUntil(lambda: len(recorder.rows) >= 2, timeout=30_000)
    worker = window.worker
    field = window.settings_panel.classes_edit
    qtbot.mouseClick(field, Qt.LeftButton)
    qtbot.keyClicks(field, "dragon")
    qtbot.keyClick(field, Qt.Key_Return)
    assert window.error_label.isVisible() and "dragon" in window.error_label.text()
    assert field.text() == "person" and window.config["Network.Classes"] == ["person"]
    still_running(qtbot, window, worker, recorder)
    assert worker.mailbox.snapshot().config["Network.Classes"] == ["person"]


def test_status_and_timeline_follow_pause_step_and_run_now(qtbot, open_window, tud_campus,
                                                           yolox_model, tmp_path) -> None:
    """Bug 3: paused, the status says paused and names the frame the Output view shows;
    each Step moves the view, the status and the timeline by one frame at once; Run now
    while paused shows its detection in the status without another frame."""
    window, recorder = open_window(watched(tud_campus, yolox_model, tmp_path), realtime=True)
    qtbot.waitUntil(lambda: len(recorder.rows) >= 3, timeout=30_000)
    press(qtbot, window, Qt.Key_Space)
    held, _ = settle(qtbot, window)
    qtbot.waitUntil(lambda: status_frame_and_state(window) == (held, "paused"), timeout=5_000)
    assert window.output_view.last_index == held
    for step in range(1, 4):
        press(qtbot, window, Qt.Key_Right)
        frame = held + step
        qtbot.waitUntil(lambda: window.output_view.last_index == frame
                        and status_frame_and_state(window) == (frame, "paused")
                        and window.timeline.entries()[-1].index == frame, timeout=10_000)
    detections = window.worker.mailbox.detections
    press(qtbot, window, Qt.Key_R)
    press(qtbot, window, Qt.Key_Right)
    qtbot.waitUntil(lambda: window.worker.mailbox.detections == detections + 1
                    and f"detections {detections + 1} " in window.status_label.text(),
                    timeout=10_000)
    assert status_frame_and_state(window) == (held + 4, "paused")


def test_enlarging_a_paused_window_draws_the_views_at_their_new_size(
        qtbot, open_window, tud_campus, yolox_model, tmp_path) -> None:
    """Bug 4: after the run ends, enlarging the window renders the frames at the new
    size (not the small rendering stretched: labels and captions stay their size)."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_MaxFrames=8)
    window, recorder = open_window(config)
    window.resize(900, 550)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    qtbot.waitUntil(lambda: window.output_view.last_index == 8, timeout=10_000)
    small = window.output_view.canvas.image.width()
    window.resize(1600, 1100)

    def rendered_to_fit() -> bool:
        canvas = window.output_view.canvas
        want = fit((640, 480), window._canvas_size())
        return canvas.image is not None and canvas.image.width() == want[0] > small

    qtbot.waitUntil(rendered_to_fit, timeout=10_000)


def test_tracks_that_leave_the_frame_with_detection_off_are_not_shown_or_written(
        qtbot, open_window, tud_campus, yolox_model, tmp_path) -> None:
    """Bug 5: detection off after one Run now: people who walk out of the picture are
    not drawn, not counted and not written outside the image."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Tracker_Type="MEDIANFLOW")
    window, recorder = open_window(config, continuous=False)
    press(qtbot, window, Qt.Key_R)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    rows = np.loadtxt(tmp_path / "out" / "results.txt", delimiter=",", ndmin=2)
    assert len(rows) > 0
    x, y, w, h = rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 5]
    assert not np.any((x >= 640) | (x + w <= 0) | (y >= 480) | (y + h <= 0))


def spin_arrow(spin, up: bool) -> QPoint:
    """The centre of a spin box's up or down arrow, in its coordinates."""
    option = QStyleOptionSpinBox()
    spin.initStyleOption(option)
    control = QStyle.SC_SpinBoxUp if up else QStyle.SC_SpinBoxDown
    return spin.style().subControlRect(QStyle.CC_SpinBox, option, control, spin).center()


def test_spin_box_arrows_apply_and_the_panel_shows_the_running_value(
        qtbot, open_window, tud_campus, yolox_model, tmp_path) -> None:
    """Bug 6: clicking Interval's up arrow applies 5 (no Enter, no focus change) to the
    running run; the panel shows the value the pipeline runs with."""
    window, recorder = open_window(watched(tud_campus, yolox_model, tmp_path), realtime=True)
    qtbot.waitUntil(lambda: len(recorder.rows) >= 2, timeout=30_000)
    spin = window.settings_panel.interval_spin
    qtbot.mouseClick(spin, Qt.LeftButton, pos=spin_arrow(spin, up=True))
    assert spin.value() == 5
    qtbot.waitUntil(lambda: (window.worker.mailbox.snapshot().config
                             or window.config)["Tracker.Interval"] == 5, timeout=30_000)
    assert window.config["Tracker.Interval"] == 5 and spin.value() == 5
    assert window.runs_started == 1


def test_open_output_folder_without_a_file_manager_says_where_it_is(
        qtbot, open_window, tud_campus, yolox_model, tmp_path, monkeypatch) -> None:
    """Bug 7: with no launcher on PATH the click says so in the window and shows the
    folder's path as selectable text."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_MaxFrames=3)
    window, _ = open_window(config)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    empty = tmp_path / "no-launchers"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    qtbot.mouseClick(window.settings_panel.open_output_button, Qt.LeftButton)
    notice = window.notice_label
    assert notice.isVisible() and str(tmp_path / "out") in notice.text()
    assert "no file manager" in notice.text()
    assert notice.textInteractionFlags() & Qt.TextSelectableByMouse


def test_a_failed_open_clears_the_old_source_s_slider_and_timeline(
        qtbot, open_window, tud_campus, yolox_model, tmp_path) -> None:
    """Bug 8: after a source that cannot be opened, the slider and the timeline do not
    keep the old source's frames."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_MaxFrames=20)
    window, _ = open_window(config)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    qtbot.waitUntil(lambda: len(window.timeline.entries()) == 20, timeout=10_000)
    window.open_source(str(tmp_path / "missing.avi"))
    qtbot.waitUntil(lambda: window.runs_started == 2 and window.error_label.isVisible(),
                    timeout=30_000)
    qtbot.waitUntil(lambda: len(window.timeline.entries()) == 0, timeout=5_000)
    assert window.frame_slider.maximum() == 1 and window.frame_label.text() == "frame 0"


def test_paused_time_is_not_in_the_pipeline_fps(qtbot, open_window, tud_campus, yolox_model,
                                                tmp_path) -> None:
    """Bug 8: a run paused for a while reports the FPS of its working time."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_MaxFrames=20)
    window, recorder = open_window(config)
    press(qtbot, window, Qt.Key_Space)
    settle(qtbot, window)
    qtbot.wait(1500)
    press(qtbot, window, Qt.Key_Space)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    summary = yaml.safe_load((tmp_path / "out" / "summary.yml").read_text())
    assert summary["paused_seconds"] >= 1.4
    active = summary["wall_seconds"] - summary["paused_seconds"]
    assert summary["fps_pipeline"] == pytest.approx(summary["frames_out"] / active, rel=0.01)


def test_a_later_run_leaves_no_empty_snapshots_folder(qtbot, open_window, tud_campus,
                                                      yolox_model, tmp_path) -> None:
    """Bug 8: a snapshot (S) in one run; the next run into the folder clears it and
    leaves no empty snapshots/ behind."""
    config = make_config(tud_campus, yolox_model, tmp_path / "out", Source_MaxFrames=5)
    window, _ = open_window(config)
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=60_000)
    qtbot.waitUntil(lambda: window.output_view.source is not None, timeout=10_000)
    press(qtbot, window, Qt.Key_S)
    assert list((tmp_path / "out" / "snapshots").glob("*.png"))
    press(qtbot, window, Qt.Key_R, Qt.ControlModifier)  # Restart
    qtbot.waitUntil(lambda: window.runs_started == 2 and not window.worker.alive,
                    timeout=60_000)
    assert not (tmp_path / "out" / "snapshots").exists()


def test_a_long_interval_with_a_visual_tracker_is_accepted(qtbot, open_window, tud_campus,
                                                           yolox_model, tmp_path) -> None:
    """Bug 9: Interval 100 with MaxAge 30 (a visual tracker keeps the tracks alive
    between detections) is taken, not refused; typed and confirmed with Enter."""
    window, recorder = open_window(watched(tud_campus, yolox_model, tmp_path), realtime=True)
    qtbot.waitUntil(lambda: len(recorder.rows) >= 2, timeout=30_000)
    spin = window.settings_panel.interval_spin
    spin.setFocus()
    spin.selectAll()
    qtbot.keyClicks(spin, "100")
    qtbot.keyClick(spin, Qt.Key_Return)
    assert not window.error_label.isVisible(), window.error_label.text()
    assert window.config["Tracker.Interval"] == 100
    qtbot.waitUntil(lambda: (window.worker.mailbox.snapshot().config
                             or window.config)["Tracker.Interval"] == 100, timeout=30_000)
    assert window.runs_started == 1
