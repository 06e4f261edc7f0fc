"""The window's features driven as a user drives them: real key presses (shortcuts and
menu mnemonics through ``qtbot.keyClick`` on the window), mouse clicks and drags,
double clicks, file dialogs answered from a timer, drops sent as ``QDropEvent``.

Qt's ``offscreen`` platform (set before Qt starts), the real TUD-Campus sequence (71
frames) and the real YOLOX-nano model, as tests/test_gui.py.  Runs that must be
watched are paused and stepped, or replayed at 15 FPS; no assertion is on a rate or
a duration (the pace asked for is read from the pipeline).

"""

from __future__ import annotations

import os
import shutil
import threading
from pathlib import Path
from typing import Callable

os.environ["QT_QPA_PLATFORM"] = "offscreen"  # before any QApplication exists

import numpy as np
import pytest
import yaml

pytest.importorskip("PyQt5.QtWidgets")
pytest.importorskip("pytestqt")

import cv2  # noqa: E402
from PyQt5.QtCore import QEvent, QMimeData, QPoint, QPointF, QSettings, Qt, QTimer, QUrl  # noqa: E402
from PyQt5.QtGui import QDragEnterEvent, QDropEvent, QImage, QKeySequence, QMouseEvent  # noqa: E402
from PyQt5.QtTest import QTest  # noqa: E402
from PyQt5.QtWidgets import (QApplication, QFileDialog, QLineEdit, QMenu, QStyle,  # noqa: E402
                             QStyleOptionSlider)

from objecttracker.gui.app import MainWindow  # noqa: E402
from objecttracker.gui.render import id_color, scaled  # noqa: E402
from tests.test_gui import (Gate, Recorder, make_config, newest,  # noqa: E402
                            open_window, pipeline_threads, settle,  # noqa: F401 (a fixture)
                            status_figures)

#: Milliseconds any condition may take on a loaded 2-core machine (never a rate).
WAIT = 30_000


# -- opening windows ---------------------------------------------------------------------

@pytest.fixture
def open_active(qtbot, open_window):
    """tests/test_gui.py's ``open_window`` (closed after the test, no pipeline thread
    left), made the active window (shortcuts need one).  ``paused=True`` clicks
    Play/Pause before any event is processed, so the run is paused on its first frame
    whatever the machine's speed."""
    def factory(config, sinks=(), *, paused: bool = False, active: bool = True,
                **kwargs) -> tuple[MainWindow, Recorder]:
        window, recorder = open_window(config, sinks, **kwargs)
        if paused:
            qtbot.mouseClick(window.play_button, Qt.LeftButton)
            assert window.controller.state.paused
        if active:
            activate(qtbot, window)
        return window, recorder

    return factory


@pytest.fixture
def tud(tud_campus, yolox_model, tmp_path):
    """``config(**overrides)``: TUD-Campus with YOLOX-nano into ``tmp_path/out``."""
    def config(**overrides):
        return make_config(tud_campus, yolox_model, tmp_path / "out", **overrides)
    return config


@pytest.fixture
def few_frames(tud_campus, tmp_path) -> Path:
    """A folder of TUD-Campus's first 4 images (an image-folder source of its own)."""
    folder = tmp_path / "few"
    folder.mkdir()
    for image in sorted((tud_campus / "img1").glob("*.jpg"))[:4]:
        shutil.copy(image, folder / image.name)
    return folder


# -- helpers -------------------------------------------------------------------------------

def state(window: MainWindow) -> tuple[str | None, str | None]:
    """(frame, state) of the status line."""
    figures = status_figures(window) or {}
    return figures.get("frame"), figures.get("state")


def press(qtbot, window: MainWindow, key: int, modifier=Qt.NoModifier) -> None:
    """A key press on the window (its menu shortcuts act on it)."""
    qtbot.keyClick(window, key, modifier)


def hold_at_least(qtbot, window: MainWindow, frames: int) -> int:
    """The run paused (Space if it is not) and stepped (Right) until at least
    ``frames`` output frames are kept; the newest output frame, shown."""
    if not window.controller.state.paused:
        press(qtbot, window, Qt.Key_Space)
    held, _ = settle(qtbot, window)
    for _ in range(max(0, frames - held)):
        press(qtbot, window, Qt.Key_Right)
    top = max(held, frames)
    qtbot.waitUntil(lambda: newest(window) == (top, top)
                    and window.output_view.last_index == top, timeout=WAIT)
    return top


def caught_up(window: MainWindow) -> bool:
    """Every view shows the newest content of its kind (no redraw is left for a later
    display tick: one would draw the live input over a slider preview)."""
    snap = window.worker.mailbox.snapshot()
    shown = window.controller.shown_result(snap)
    tracker = shown if window.controller.state.reviewing is not None else snap.tracker
    return all(content is None or view.source is content
               for view, content in ((window.output_view, shown),
                                     (window.input_view, snap.camera),
                                     (window.network_view, snap.network),
                                     (window.tracker_view, tracker)))


def picture(image: QImage) -> np.ndarray:
    """A QImage's pixels as an HxWx3 BGR array (a copy)."""
    image = image.convertToFormat(QImage.Format_RGB32)  # B, G, R, X bytes (little-endian)
    height, width, stride = image.height(), image.width(), image.bytesPerLine()
    bits = image.constBits()
    bits.setsize(stride * height)
    rows = np.frombuffer(bits, np.uint8).reshape(height, stride)
    return rows[:, :width * 4].reshape(height, width, 4)[:, :, :3].copy()


def colour_pixels(image: np.ndarray, ids) -> int:
    """Pixels of ``image`` in any of the ID colours of ``ids``."""
    return sum(int(np.all(image == np.array(id_color(i), np.uint8), axis=2).sum())
               for i in set(ids))


def redrawn(qtbot, view, before: QImage | None) -> np.ndarray:
    """Wait until ``view`` shows another picture than ``before``; its pixels."""
    qtbot.waitUntil(lambda: view.canvas.image is not None
                    and view.canvas.image is not before, timeout=WAIT)
    return picture(view.canvas.image)



def activate(qtbot, window: MainWindow) -> None:
    """Make ``window`` the active window (shortcuts act on the active window only)."""
    window.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is window
                    and QApplication.focusWidget() is not None, timeout=WAIT)


def menu_keys(qtbot, window: MainWindow, menu_letter: int, *keys: int,
              closes: bool = True) -> None:
    """Alt+letter opens a menu of the menu bar; ``keys`` go to the open (sub)menu.
    ``closes``: the last key triggers an item, and once the menu has closed the window
    is made active again (the offscreen platform, with no window manager, leaves the
    closed menu as the active window)."""
    press(qtbot, window, menu_letter, Qt.AltModifier)
    for key in keys:
        popup = QApplication.activePopupWidget()
        assert isinstance(popup, QMenu), (key, popup)
        qtbot.keyClick(popup, key)
    if closes:
        qtbot.waitUntil(lambda: QApplication.activePopupWidget() is None, timeout=WAIT)
        activate(qtbot, window)


def answer_file_dialog(path: Path | str, seen: list) -> None:
    """From the event loop the static QFileDialog call runs: find the modal file
    dialog, put ``path`` in its file name field and press Enter (as a user typing the
    path).  ``seen`` gets the dialog's (file mode, accept mode)."""
    tries = [0]

    def drive() -> None:
        dialog = QApplication.activeModalWidget()
        if not isinstance(dialog, QFileDialog):
            tries[0] += 1
            if tries[0] < 200:  # (10 s) the dialog is not up yet
                QTimer.singleShot(50, drive)
            return
        seen.append((dialog.fileMode(), dialog.acceptMode()))
        edit = dialog.findChild(QLineEdit, "fileNameEdit")
        edit.setFocus()
        edit.setText(str(path))
        QTest.keyClick(edit, Qt.Key_Return)

    QTimer.singleShot(0, drive)


def slider_geometry(slider) -> tuple[QPoint, Callable[[int], QPoint]]:
    """The centre of the slider's handle, and the mouse position that drags the
    handle (grabbed at its centre) to a value."""
    option = QStyleOptionSlider()
    slider.initStyleOption(option)
    style = slider.style()
    groove = style.subControlRect(QStyle.CC_Slider, option, QStyle.SC_SliderGroove, slider)
    handle = style.subControlRect(QStyle.CC_Slider, option, QStyle.SC_SliderHandle, slider)
    span = groove.width() - handle.width()
    grab = handle.center() - handle.topLeft()

    def to(value: int) -> QPoint:
        x = groove.x() + QStyle.sliderPositionFromValue(slider.minimum(), slider.maximum(),
                                                        value, span)
        return QPoint(x + grab.x(), handle.center().y())
    return handle.center(), to


def drag_move(slider, pos: QPoint) -> None:
    """A mouse move with the left button held (QTest.mouseMove carries no buttons)."""
    QApplication.sendEvent(slider, QMouseEvent(QEvent.MouseMove, QPointF(pos), Qt.NoButton,
                                               Qt.LeftButton, Qt.NoModifier))


def tud_frame(tud_campus: Path, index: int) -> np.ndarray:
    return cv2.imread(str(tud_campus / "img1" / f"{index:06d}.jpg"))


def drop(window: MainWindow, path: Path) -> tuple[bool, bool]:
    """Drag ``path`` over the window and drop it; (enter accepted, drop accepted)."""
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(path))])
    pos = QPoint(window.width() // 2, window.height() // 2)
    enter = QDragEnterEvent(pos, Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier)
    QApplication.sendEvent(window, enter)
    dropped = QDropEvent(QPointF(pos), Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier)
    QApplication.sendEvent(window, dropped)
    return enter.isAccepted(), dropped.isAccepted()


# -- step back, go to frame, the slider ----------------------------------------------

def test_step_back_shows_the_previous_kept_frames(qtbot, open_active, tud) -> None:
    """Paused: Left and the '◀ Step' button show the kept frames one by one back, at
    once, with the status line naming the frame and 'reviewing'; nothing new is read.
    Right walks forward through them; Play (Space) leaves the review and the run
    plays on to its end."""
    window, recorder = open_active(tud(), paused=True)
    top = hold_at_least(qtbot, window, 6)
    for expected, back in ((top - 1, lambda: press(qtbot, window, Qt.Key_Left)),
                           (top - 2, lambda: qtbot.mouseClick(window.back_button,
                                                              Qt.LeftButton)),
                           (top - 3, lambda: press(qtbot, window, Qt.Key_Left))):
        back()
        assert window.output_view.last_index == expected
        assert state(window) == (str(expected), "reviewing")
    assert window.back_button.text() == "◀ Step"
    assert newest(window) == (top, top) and len(recorder.rows) == top
    for expected in (top - 2, top - 1):
        press(qtbot, window, Qt.Key_Right)
        assert window.output_view.last_index == expected
        assert state(window) == (str(expected), "reviewing")
    assert len(recorder.rows) == top  # stepping through kept frames reads nothing
    press(qtbot, window, Qt.Key_Space)
    assert window.play_button.text() == "Pause" and window.controller.state.reviewing is None
    qtbot.waitUntil(lambda: (window.output_view.last_index or 0) > top, timeout=WAIT)
    qtbot.waitUntil(lambda: not window.worker.alive
                    and window.output_view.last_index == 71, timeout=WAIT)
    assert [index for index, _, _ in recorder.rows] == list(range(1, 72))


def test_step_back_stops_at_the_first_kept_frame(qtbot, open_active, tud) -> None:
    window, _ = open_active(tud(), paused=True)
    hold_at_least(qtbot, window, 2)
    press(qtbot, window, Qt.Key_Left)
    assert window.output_view.last_index == 1
    assert not window.notice_label.isVisible()
    press(qtbot, window, Qt.Key_Left)  # nothing before frame 1
    assert window.output_view.last_index == 1
    assert window.notice_label.isVisible()
    assert window.notice_label.text() == "no earlier frame kept to step back to"


def test_go_to_frame_shows_a_kept_frame_or_restarts_there(qtbot, open_active,
                                                          tud) -> None:
    """Ctrl+G focuses the box; a kept frame typed + Enter shows at once (same run); a
    frame ahead of the run restarts it there, still paused, its output from that
    frame on."""
    window, recorder = open_active(tud(), paused=True)
    top = hold_at_least(qtbot, window, 6)
    press(qtbot, window, Qt.Key_G, Qt.ControlModifier)
    assert window.goto_spin.hasFocus()
    qtbot.keyClicks(window.goto_spin, "3")  # replaces the selected number
    qtbot.keyClick(window.goto_spin, Qt.Key_Return)
    assert window.output_view.last_index == 3 and state(window) == ("3", "reviewing")
    assert window.runs_started == 1 and len(recorder.rows) == top
    press(qtbot, window, Qt.Key_G, Qt.ControlModifier)
    qtbot.keyClicks(window.goto_spin, "50")
    qtbot.keyClick(window.goto_spin, Qt.Key_Return)
    qtbot.waitUntil(lambda: window.runs_started == 2, timeout=WAIT)
    assert settle(qtbot, window) == (50, 50)
    assert window.worker.paused and window.play_button.text() == "Play"
    qtbot.waitUntil(lambda: window.output_view.last_index == 50
                    and state(window) == ("50", "paused"), timeout=WAIT)
    assert [index for index, _, _ in recorder.rows] == [*range(1, top + 1), 50]


def test_leaving_the_go_to_box_does_not_go_there_again(qtbot, open_active, tud) -> None:
    window, _ = open_active(tud(Source_Fps=15), realtime=True)
    qtbot.waitUntil(lambda: newest(window)[1] >= 2, timeout=WAIT)
    press(qtbot, window, Qt.Key_G, Qt.ControlModifier)
    qtbot.keyClicks(window.goto_spin, "40")
    qtbot.keyClick(window.goto_spin, Qt.Key_Return)  # ahead: the run restarts at 40
    qtbot.waitUntil(lambda: window.runs_started == 2
                    and (window.output_view.last_index or 0) >= 42, timeout=WAIT)
    qtbot.keyClick(window.goto_spin, Qt.Key_Tab)  # the keyboard back to the window
    assert not window.controller.state.paused
    assert window.output_view.last_index >= 42


def test_dragging_the_slider_previews_and_release_goes_there(qtbot, open_active, tud,
                                                             tud_campus) -> None:
    window, recorder = open_active(tud(), paused=True)
    top = hold_at_least(qtbot, window, 3)
    slider = window.frame_slider
    qtbot.waitUntil(lambda: slider.maximum() == 71 and slider.value() == top
                    and caught_up(window), timeout=WAIT)
    moved: list[int] = []
    slider.sliderMoved.connect(moved.append)
    handle, to = slider_geometry(slider)
    QTest.mousePress(slider, Qt.LeftButton, Qt.NoModifier, handle)
    assert slider.isSliderDown()
    drag_move(slider, to(30))
    assert moved == [30] and slider.value() == 30
    assert window.input_view.last_index == 30 and window.frame_label.text() == "frame 30"
    shown = picture(window.input_view.canvas.image)
    height, width = shown.shape[:2]
    expected = scaled(tud_frame(tud_campus, 30), (width, height))
    below_caption = slice(height // 4, height)
    assert np.array_equal(shown[below_caption], expected[below_caption])  # frame 30
    other = scaled(tud_frame(tud_campus, top), (width, height))
    assert not np.array_equal(shown[below_caption], other[below_caption])
    qtbot.wait(300)  # held still: the preview stays, and no run was started
    assert window.input_view.last_index == 30
    assert window.runs_started == 1 and newest(window) == (top, top)
    assert window.output_view.last_index == top
    QTest.mouseRelease(slider, Qt.LeftButton, Qt.NoModifier, to(30))
    qtbot.waitUntil(lambda: window.runs_started == 2, timeout=WAIT)  # 30 was not kept
    assert settle(qtbot, window) == (30, 30) and window.worker.paused
    qtbot.waitUntil(lambda: window.output_view.last_index == 30
                    and window.input_view.last_index == 30, timeout=WAIT)
    assert [index for index, _, _ in recorder.rows] == [*range(1, top + 1), 30]


def test_the_slider_preview_stays_while_a_run_plays(qtbot, open_active, tud) -> None:
    window, _ = open_active(tud(Source_Fps=15), realtime=True)
    slider = window.frame_slider
    qtbot.waitUntil(lambda: slider.maximum() == 71 and newest(window)[0] >= 3, timeout=WAIT)
    handle, to = slider_geometry(slider)
    QTest.mousePress(slider, Qt.LeftButton, Qt.NoModifier, handle)
    drag_move(slider, to(60))
    assert window.input_view.last_index == 60
    try:
        qtbot.wait(400)  # the mouse held still on 60, the run playing
        assert window.input_view.last_index == 60
    finally:
        QTest.mouseRelease(slider, Qt.LeftButton, Qt.NoModifier, to(60))


def test_the_slider_preview_shows_where_the_drag_stopped(qtbot, open_active, tud) -> None:
    window, _ = open_active(tud(), paused=True)
    top = hold_at_least(qtbot, window, 2)
    slider = window.frame_slider
    qtbot.waitUntil(lambda: slider.maximum() == 71 and slider.value() == top, timeout=WAIT)
    handle, to = slider_geometry(slider)
    QTest.mousePress(slider, Qt.LeftButton, Qt.NoModifier, handle)
    try:
        drag_move(slider, to(20))
        drag_move(slider, to(25))  # straight on: within the preview's rate
        qtbot.wait(400)  # then held still on 25
        assert slider.value() == 25
        assert window.frame_label.text() == "frame 25"
        assert window.input_view.last_index == 25
    finally:
        QTest.mouseRelease(slider, Qt.LeftButton, Qt.NoModifier, to(25))


# -- speed and loop ------------------------------------------------------------------------

def test_speed_chosen_with_the_keyboard(qtbot, open_active, tud) -> None:
    """F4 opens the speed list, Down x4 and Enter choose '2×': the worker plays at 2×,
    its pipeline reading one frame per 1 / (2 × 15) s of the 15 FPS file; arrows on
    the closed list apply at once."""
    window, _ = open_active(tud(Source_Fps=15), paused=True)
    combo = window.speed_combo
    assert [combo.itemText(i) for i in range(combo.count())] == \
        ["fastest", "0.25×", "0.5×", "1×", "2×", "4×"]
    assert combo.currentText() == "fastest"
    qtbot.waitUntil(lambda: window.worker.opened_info() is not None, timeout=WAIT)
    assert window.worker.read_period is None  # fastest: unpaced
    combo.setFocus()
    qtbot.keyClick(combo, Qt.Key_F4)  # the list opens
    assert combo.view().isVisible()
    for _ in range(4):
        qtbot.keyClick(combo.view(), Qt.Key_Down)
    qtbot.keyClick(combo.view(), Qt.Key_Return)
    assert not combo.view().isVisible() and combo.currentText() == "2×"
    assert window.controller.state.speed == 2.0 and window.worker.speed == 2.0
    assert window.worker.read_period == pytest.approx(1 / 30)
    for _ in range(2):  # closed list: each arrow applies at once
        qtbot.keyClick(combo, Qt.Key_Up)
    assert combo.currentText() == "0.5×" and window.worker.speed == 0.5
    assert window.worker.read_period == pytest.approx(1 / 7.5)
    qtbot.mouseClick(window.play_button, Qt.LeftButton)
    assert window.play_button.text() == "Pause"
    combo.setFocus()
    for _ in range(3):
        qtbot.keyClick(combo, Qt.Key_Down)  # 1×, 2×, 4×
    assert combo.currentText() == "4×" and window.worker.speed == 4.0
    assert window.worker.read_period == pytest.approx(1 / 60)


def test_loop_plays_the_file_again_until_unchecked(qtbot, open_active, tud) -> None:
    window, recorder = open_active(tud(Source_MaxFrames=10), active=False)
    box = window.loop_box
    assert not box.isChecked()
    option_rect = box.rect()
    qtbot.mouseClick(box, Qt.LeftButton, pos=QPoint(8, option_rect.height() // 2))
    assert box.isChecked() and window.controller.state.loop
    qtbot.waitUntil(lambda: window.runs_started >= 3, timeout=WAIT)
    qtbot.mouseClick(box, Qt.LeftButton, pos=QPoint(8, option_rect.height() // 2))
    assert not box.isChecked() and not window.controller.state.loop
    runs = window.runs_started
    qtbot.waitUntil(lambda: not window.worker.alive
                    and (state(window)[1] or "").startswith("finished"), timeout=WAIT)
    qtbot.wait(300)  # several ticks after the end: no new run
    assert window.runs_started == runs and not window.worker.alive
    assert recorder.runs() == [list(range(1, 11))] * runs


# -- the track list and the overlays -------------------------------------------------

def edge_width(image: np.ndarray, obj, scale: float) -> int:
    """How many pixels wide the left edge of ``obj``'s box is drawn in its ID colour
    (the median over rows through the middle of the edge)."""
    x, y, w, h = (float(v) for v in obj.box)
    x0 = int(x * scale)
    colour = np.array(id_color(obj.id), np.uint8)
    widths = []
    for fraction in (0.35, 0.45, 0.55, 0.65):
        row = image[int((y + h * fraction) * scale), max(0, x0 - 6):x0 + 7]
        widths.append(int(np.all(row == colour, axis=1).sum()))
    return sorted(widths)[len(widths) // 2]


def test_clicking_a_track_row_highlights_its_box(qtbot, open_active, tud) -> None:
    window, _ = open_active(tud(), paused=True)
    top = hold_at_least(qtbot, window, 10)
    table = window.track_list
    result = window.output_view.source

    def listed() -> dict[int, tuple[int, str, int, float]]:
        return {int(table.item(r, 0).text()): (r, table.item(r, 1).text(),
                                               int(table.item(r, 2).text()),
                                               float(table.item(r, 3).text()))
                for r in range(table.rowCount())}

    # The list is redrawn at TRACK_LIST_RATE: it may show the frame before the Output
    # view's for one redraw period, then the shown frame's objects.
    def shows_the_frame() -> bool:
        rows = listed()
        return all(o.id in rows and abs(rows[o.id][3] - float(o.score)) <= 0.006
                   for o in result.objects)

    qtbot.waitUntil(shows_the_frame, timeout=WAIT)
    assert [table.horizontalHeaderItem(c).text() for c in range(4)] == \
        ["ID", "class", "age", "score"]
    rows = listed()
    assert result.index == top and result.objects
    for obj in result.objects:  # every object shown is listed, as of this frame
        _, label, age, score = rows[obj.id]
        assert label == obj.label == "person" and 1 <= age <= top
        assert score == pytest.approx(float(obj.score), abs=0.006)
    inside = [o for o in result.objects
              if o.box[0] > 10 and o.box[0] + o.box[2] < 630 and o.box[3] > 60]
    chosen = max(inside, key=lambda o: o.box[3])
    before_image = window.output_view.canvas.image
    before = picture(before_image)
    scale = before.shape[1] / result.image.shape[1]
    assert edge_width(before, chosen, scale) >= 1  # drawn in its colour, not selected
    width_before = edge_width(before, chosen, scale)
    row = rows[chosen.id][0]
    rect = table.visualRect(table.model().index(row, 0))
    qtbot.mouseClick(table.viewport(), Qt.LeftButton, pos=rect.center())
    assert table.selected_id == chosen.id
    after = redrawn(qtbot, window.output_view, before_image)
    assert window.output_view.source is result  # the same frame, drawn again
    assert edge_width(after, chosen, scale) >= 3  # thick now
    assert edge_width(after, chosen, scale) > width_before
    others = [o for o in inside if o.id != chosen.id]
    for obj in others:  # every other box thin
        assert edge_width(after, obj, scale) <= width_before
    qtbot.mouseClick(table.viewport(), Qt.LeftButton, pos=rect.center())  # let it go
    assert table.selected_id is None
    again = redrawn(qtbot, window.output_view, window.output_view.canvas.image)
    assert np.array_equal(again, before)


def test_view_menu_overlays_change_the_output_picture(qtbot, open_active, tud) -> None:
    """Labels, Scores and Trails from the View menu by keyboard (Alt+V, then the
    item's letter): each changes
    the Output picture of the same paused frame, and back gives the same picture."""
    window, _ = open_active(tud(), paused=True)
    hold_at_least(qtbot, window, 12)  # trails need a few frames
    view = window.output_view
    qtbot.waitUntil(lambda: view.canvas.image is not None, timeout=WAIT)
    ids = [o.id for o in view.source.objects]
    assert ids
    base = picture(view.canvas.image)
    base_colour = colour_pixels(base, ids)
    toggles = (("Scores", (Qt.Key_C,), "scores", True, lambda n: n > base_colour),
               ("Trails", (Qt.Key_R,), "trails", False, lambda n: n < base_colour),
               ("Labels", (Qt.Key_B,), "labels", False,
                lambda n: n < base_colour))
    for name, keys, field, now, fewer_or_more in toggles:
        menu_keys(qtbot, window, Qt.Key_V, *keys)
        assert getattr(window.overlay, field) is now, name
        assert window.actions[name].isChecked() is now
        qtbot.waitUntil(lambda: not np.array_equal(picture(view.canvas.image), base),
                        timeout=WAIT)
        toggled = picture(view.canvas.image)
        assert fewer_or_more(colour_pixels(toggled, ids)), name
        menu_keys(qtbot, window, Qt.Key_V, *keys)
        assert getattr(window.overlay, field) is not now, name
        qtbot.waitUntil(lambda: np.array_equal(picture(view.canvas.image), base),
                        timeout=WAIT)
    assert view.last_index == view.source.index and window.runs_started == 1


def test_menu_mnemonics_are_unique(qtbot, open_active, tud) -> None:
    window, _ = open_active(tud(Source_MaxFrames=2), active=False)
    clashes = {}
    for menu in window.menuBar().findChildren(QMenu):
        letters = [QKeySequence.mnemonic(a.text()).toString() for a in menu.actions()
                   if a.text() and not a.isSeparator()]
        letters = [letter for letter in letters if letter]
        repeated = sorted({letter for letter in letters if letters.count(letter) > 1})
        if repeated:
            clashes[menu.title()] = repeated
    assert clashes == {}


# -- view modes ----------------------------------------------------------------------------

def test_single_view_and_full_screen(qtbot, open_active, tud) -> None:
    window, _ = open_active(tud(Source_MaxFrames=3))
    views = window.views
    width = views["output"].canvas.width()
    qtbot.mouseDClick(views["output"], Qt.LeftButton)
    assert {name: v.isVisible() for name, v in views.items()} == \
        {"input": False, "output": True, "network": False, "tracker": False}
    qtbot.waitUntil(lambda: views["output"].canvas.width() > width, timeout=WAIT)
    press(qtbot, window, Qt.Key_Escape)
    assert all(v.isVisible() for v in views.values())
    press(qtbot, window, Qt.Key_F11)
    assert window.isFullScreen()
    press(qtbot, window, Qt.Key_Escape)
    assert not window.isFullScreen()
    press(qtbot, window, Qt.Key_F11)  # F11 toggles too
    assert window.isFullScreen()
    press(qtbot, window, Qt.Key_F11)
    assert not window.isFullScreen()
    qtbot.mouseDClick(views["tracker"], Qt.LeftButton)  # another view alone, and back
    assert [name for name, v in views.items() if v.isVisible()] == ["tracker"]
    qtbot.mouseDClick(views["tracker"], Qt.LeftButton)
    assert all(v.isVisible() for v in views.values())


def test_esc_leaves_full_screen_after_a_single_view(qtbot, open_active, tud) -> None:
    window, _ = open_active(tud(Source_MaxFrames=3))
    press(qtbot, window, Qt.Key_F11)
    qtbot.mouseDClick(window.output_view, Qt.LeftButton)
    qtbot.mouseDClick(window.output_view, Qt.LeftButton)
    assert window.isFullScreen() and all(v.isVisible() for v in window.views.values())
    press(qtbot, window, Qt.Key_Escape)
    assert not window.isFullScreen()


# -- files: output folder, drops, recent sources, export -----------------------------

def test_output_folder_chosen_in_the_dialog_restarts_there(qtbot, open_active, tud,
                                                           tmp_path) -> None:
    window, recorder = open_active(tud(Source_MaxFrames=8))
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=WAIT)
    assert (tmp_path / "out" / "results.txt").is_file()
    chosen = tmp_path / "chosen"
    chosen.mkdir()
    seen: list = []
    answer_file_dialog(chosen, seen)
    qtbot.mouseClick(window.settings_panel.output_button, Qt.LeftButton)  # the dialog runs
    [(mode, accept)] = seen  # a Qt dialog (not native), driven as a user would
    assert mode in (QFileDialog.Directory, QFileDialog.DirectoryOnly)
    assert accept == QFileDialog.AcceptOpen
    assert Path(window.config["Logger.Path"]) == chosen and window.config["Logger.Status"]
    assert window.settings_panel.output_label.text() == window.config["Logger.Path"]
    assert not window.error_label.isVisible()
    qtbot.waitUntil(lambda: window.runs_started == 2 and not window.worker.alive,
                    timeout=WAIT)
    assert (chosen / "results.txt").is_file()
    summary = yaml.safe_load((chosen / "summary.yml").read_text())
    assert summary["frames_out"] == 8 and summary["end_reason"] == "end_of_stream"
    assert recorder.runs() == [list(range(1, 9))] * 2


def test_dropping_a_folder_opens_it_and_a_model_loads_it(qtbot, open_active, tud_campus,
                                                         yolox_model, few_frames,
                                                         tmp_path) -> None:
    config = make_config(few_frames, yolox_model, tmp_path / "out", Source_MaxFrames=10)
    window, recorder = open_active(config)
    assert window.windowTitle() == "few — objecttracker"
    qtbot.waitUntil(lambda: not window.worker.alive, timeout=WAIT)
    assert drop(window, tud_campus) == (True, True)
    assert window.windowTitle() == "TUD-Campus — objecttracker"
    assert window.config["Source.Path"] == str(tud_campus)
    qtbot.waitUntil(lambda: window.runs_started == 2 and not window.worker.alive,
                    timeout=WAIT)
    assert recorder.runs() == [[1, 2, 3, 4], list(range(1, 11))]
    other = tmp_path / "models" / "other.onnx"
    other.parent.mkdir()
    shutil.copy(yolox_model, other)
    assert drop(window, other) == (True, True)
    assert window.config["Network.Model"] == str(other)
    assert window.settings_panel.model_label.text() == "other.onnx"
    assert window.runs_started == 2 and not window.error_label.isVisible()
    press(qtbot, window, Qt.Key_R, Qt.ControlModifier)  # Restart: a run with that model
    qtbot.waitUntil(lambda: window.runs_started == 3 and not window.worker.alive,
                    timeout=WAIT)
    summary = yaml.safe_load((tmp_path / "out" / "summary.yml").read_text())
    assert summary["config"]["Network"]["Model"] == str(other)
    assert summary["frames_out"] == 10 and summary["detections_run"] > 0


def test_recent_sources_are_listed_and_reopened(qtbot, open_active, tud, tud_campus,
                                                few_frames, tmp_path) -> None:
    window, recorder = open_active(tud(Source_MaxFrames=5))
    assert window.recent_sources() == []
    assert window.open_source(str(few_frames))
    qtbot.waitUntil(lambda: window.runs_started == 2 and not window.worker.alive,
                    timeout=WAIT)
    assert window.open_source(str(tud_campus))
    qtbot.waitUntil(lambda: window.runs_started == 3 and not window.worker.alive,
                    timeout=WAIT)
    menu_keys(qtbot, window, Qt.Key_F, Qt.Key_R, closes=False)  # File > Open recent
    recent = QApplication.activePopupWidget()
    assert recent is window.recent_menu
    assert [a.text() for a in recent.actions()] == [str(tud_campus), str(few_frames)]
    qtbot.keyClick(recent, Qt.Key_Down)  # the second entry
    assert recent.activeAction().text() == str(few_frames)
    qtbot.keyClick(recent, Qt.Key_Return)
    assert QApplication.activePopupWidget() is None
    assert window.windowTitle() == "few — objecttracker"
    qtbot.waitUntil(lambda: window.runs_started == 4 and not window.worker.alive,
                    timeout=WAIT)
    assert recorder.runs()[-1] == [1, 2, 3, 4]
    stored = QSettings(str(tmp_path / "gui-settings.ini"), QSettings.IniFormat)
    assert stored.value("recent_sources") == [str(few_frames), str(tud_campus)]


def test_export_refused_while_running_then_written_after_the_end(qtbot, open_active, tud,
                                                                 tmp_path) -> None:
    window, recorder = open_active(tud(Source_MaxFrames=12), paused=True)
    settle(qtbot, window)
    press(qtbot, window, Qt.Key_E, Qt.ControlModifier)  # File > Export (Ctrl+E)
    assert window.error_label.isVisible()
    assert window.error_label.text() == \
        "error: the run is still going: stop it or let it finish, then export"
    assert window.export_thread is None and QApplication.activeModalWidget() is None
    press(qtbot, window, Qt.Key_Space)
    qtbot.waitUntil(lambda: not window.worker.alive
                    and (state(window)[1] or "").startswith("finished"), timeout=WAIT)
    destination = tmp_path / "export.mp4"
    seen: list = []
    answer_file_dialog(destination, seen)
    press(qtbot, window, Qt.Key_E, Qt.ControlModifier)
    assert seen == [(QFileDialog.AnyFile, QFileDialog.AcceptSave)]
    assert window.export_thread is not None
    qtbot.waitUntil(lambda: window.notice_label.text().startswith("exported"), timeout=WAIT)
    assert window.notice_label.text() == f"exported 12 frames to {destination}"
    capture = cv2.VideoCapture(str(destination))
    try:
        assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
        frames = 0
        while capture.read()[0]:
            frames += 1
    finally:
        capture.release()
    assert frames == 12 == len(recorder.rows)


# -- detection -----------------------------------------------------------------------------

def test_run_continuous_toggled_with_d_and_run_now_with_r(qtbot, open_active, tud) -> None:
    window, recorder = open_active(tud(), paused=True)
    button = window.continuous_button
    assert button.text() == "Run continuous" and button.isChecked()
    assert settle(qtbot, window) == (1, 1)
    assert recorder.rows[0][1] == "network"  # detection on: the first frame is detected
    press(qtbot, window, Qt.Key_D)
    assert not button.isChecked() and not window.worker.continuous
    for _ in range(6):  # Interval 4 would detect on frame 5
        press(qtbot, window, Qt.Key_Right)
    qtbot.waitUntil(lambda: newest(window) == (7, 7), timeout=WAIT)
    assert [source for _, source, _ in recorder.rows[1:]] == ["tracker"] * 6
    press(qtbot, window, Qt.Key_R)  # Run now: one detection, on the next frame
    for _ in range(4):
        press(qtbot, window, Qt.Key_Right)
    qtbot.waitUntil(lambda: newest(window) == (11, 11), timeout=WAIT)
    assert [source for _, source, _ in recorder.rows[7:]] == \
        ["network", "tracker", "tracker", "tracker"]
    assert window.worker.mailbox.detections == 2
    press(qtbot, window, Qt.Key_D)  # on again: scheduled detection resumes
    assert button.isChecked() and window.worker.continuous
    for _ in range(5):
        press(qtbot, window, Qt.Key_Right)
    qtbot.waitUntil(lambda: newest(window) == (16, 16), timeout=WAIT)
    assert "network" in [source for _, source, _ in recorder.rows[11:]]


# -- closing -------------------------------------------------------------------------------

def test_closing_while_a_restart_waits_leaves_no_pipeline_running(qtbot, open_active,
                                                                  tud) -> None:
    gate = Gate()
    gate.arm()  # the first detection is held: the run cannot end before the close
    window, _ = open_active(tud(), detector_factory=gate.factory)
    qtbot.waitUntil(gate.entered.is_set, timeout=WAIT)
    assert window.seek(40) and window.controller.stopping
    releaser = threading.Timer(0.3, gate.open)  # the close waits for the run's end
    releaser.start()
    try:
        window.close()
        assert not window.controller.alive
        assert pipeline_threads() == []
    finally:
        releaser.join()
        gate.open()
        window.controller.stop()  # what the window should have done
        window.controller.join(30.0)
