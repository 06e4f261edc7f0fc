"""The timeline (objecttracker.gui.timeline): the data without a display, the frame log
fed by a real pipeline run on TUD-Campus, and the pyqtgraph widget drawing under Qt's
``offscreen`` platform (set before Qt starts)."""

from __future__ import annotations

import math
import os
import threading

os.environ["QT_QPA_PLATFORM"] = "offscreen"  # before any QApplication exists

import numpy as np
import pytest

pytest.importorskip("PyQt5.QtWidgets")
pytest.importorskip("pyqtgraph")

from PyQt5.QtCore import QRectF  # noqa: E402
from PyQt5.QtGui import QImage  # noqa: E402
from PyQt5.QtWidgets import QApplication  # noqa: E402

from objecttracker.core.types import FrameResult  # noqa: E402
from objecttracker.gui.timeline import (INITIAL_CAPACITY, KIND_COLORS, KINDS,  # noqa: E402
                                        FrameLog, Timeline, TimelineRecord, TimelineWidget,
                                        strip_image)

PATTERN = ("network", "tracker", "tracker", "tracker", "dropped")


def records(first: int, count: int) -> list[TimelineRecord]:
    """Frames ``first ..`` with a repeating kind and FPS figures that depend on the index."""
    return [TimelineRecord(i, PATTERN[i % len(PATTERN)], 10.0 + i % 7, 30.0 - i % 3,
                           0.5 * (i % 50)) for i in range(first, first + count)]


def as_tuples(items: list[TimelineRecord]) -> list[tuple]:
    return [(r.index, r.kind, r.fps_network, r.fps_tracker, r.fps_pipeline) for r in items]


# -- the data (no Qt objects) ----------------------------------------------------------------

def test_one_entry_per_frame_with_its_kind_and_fps() -> None:
    timeline = Timeline()
    given = records(1, 40)
    assert timeline.add(given[:15]) == 15
    for record in given[15:]:  # one at a time, as a display tick may
        timeline.add(record)
    assert len(timeline) == 40
    assert as_tuples(timeline.entries()) == as_tuples(given)  # the FPS values are exact in float32
    assert list(timeline.indices) == list(range(1, 41))
    assert [KINDS[k] for k in timeline.kinds] == [r.kind for r in given]
    assert timeline.fps.shape == (40, 3)
    assert timeline.counts() == {"network": 8, "tracker": 24, "dropped": 8}


def test_growth_past_the_initial_capacity_keeps_every_entry() -> None:
    timeline = Timeline(capacity=8)
    given = records(1, 1000)
    timeline.add(given[:500])
    timeline.add(given[500:])
    assert len(timeline) == 1000 and timeline.capacity == 1024  # 8 doubled 7 times
    assert as_tuples(timeline.entries()) == as_tuples(given)

    default = Timeline()
    default.add(records(1, INITIAL_CAPACITY * 3 + 1))
    assert len(default) == INITIAL_CAPACITY * 3 + 1 and default.capacity == INITIAL_CAPACITY * 4
    assert [r.index for r in default.entries()] == list(range(1, INITIAL_CAPACITY * 3 + 2))


def test_a_frame_again_replaces_its_entry_and_a_late_frame_is_inserted() -> None:
    timeline = Timeline(capacity=4)
    timeline.add([TimelineRecord(1, "network", 1, 1, 1), TimelineRecord(2, "tracker", 2, 2, 2),
                  TimelineRecord(5, "tracker", 5, 5, 5), TimelineRecord(6, "dropped", 6, 6, 6)])
    timeline.add(TimelineRecord(2, "dropped", 9, 9, 9))  # the same frame: the newer wins
    timeline.add(TimelineRecord(4, "network", 4, 4, 4))  # late: inserted (and the buffer grows)
    assert as_tuples(timeline.entries()) == [
        (1, "network", 1, 1, 1), (2, "dropped", 9, 9, 9), (4, "network", 4, 4, 4),
        (5, "tracker", 5, 5, 5), (6, "dropped", 6, 6, 6)]


def test_unknown_fps_is_nan_and_an_unknown_kind_is_refused() -> None:
    timeline = Timeline()
    timeline.add(TimelineRecord(3, "tracker"))
    (entry,) = timeline.entries()
    assert entry.index == 3 and entry.kind == "tracker"
    assert all(math.isnan(v) for v in (entry.fps_network, entry.fps_tracker, entry.fps_pipeline))
    with pytest.raises(ValueError, match="unknown frame kind 'detected'"):
        timeline.add(TimelineRecord(4, "detected"))
    assert len(timeline) == 1


def test_clear_forgets_everything_and_bumps_the_version() -> None:
    timeline = Timeline()
    timeline.add(records(1, 10))
    version = timeline.version
    timeline.clear()
    assert len(timeline) == 0 and timeline.entries() == [] and timeline.version > version
    timeline.add(records(1, 3))  # a new run may start again at frame 1
    assert [r.index for r in timeline.entries()] == [1, 2, 3]


def test_the_views_of_the_buffers_are_read_only() -> None:
    timeline = Timeline()
    timeline.add(records(1, 5))
    with pytest.raises(ValueError):
        timeline.fps[0, 0] = 99.0
    with pytest.raises(ValueError):
        timeline.kinds[0] = 2


def test_strip_counts_per_frame_and_binned() -> None:
    timeline = Timeline()
    timeline.add(records(1, 20))
    first, span, counts = timeline.strip(columns=100)  # fewer frames than columns: one each
    assert (first, span, counts.shape) == (1, 20, (20, 3))
    assert [KINDS[int(np.argmax(row))] for row in counts] == [PATTERN[i % 5] for i in range(1, 21)]
    assert counts.sum() == 20 and set(counts.sum(axis=1)) == {1}

    first, span, counts = timeline.strip(columns=4)  # binned: five frames a column
    assert (first, span, counts.shape) == (1, 20, (4, 3))
    assert counts.tolist() == [[1, 3, 1]] * 4

    gaps = Timeline()
    gaps.add([TimelineRecord(10, "network"), TimelineRecord(14, "dropped")])
    first, span, counts = gaps.strip()
    assert (first, span) == (10, 5) and counts.sum(axis=1).tolist() == [1, 0, 0, 0, 1]
    assert Timeline().strip()[1] == 0


def test_strip_image_lights_one_lane_per_kind_held() -> None:
    counts = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0], [0, 9, 1]])
    image = strip_image(counts)
    assert image.shape == (5, 3, 4) and image.dtype == np.uint8
    lane = {kind: len(KINDS) - 1 - code for code, kind in enumerate(KINDS)}  # network on top
    for column, kind in enumerate(KINDS):
        assert image[column, lane[kind], 3] == 255
        assert tuple(image[column, lane[kind], :3]) == KIND_COLORS[kind]
        assert image[column, :, 3].tolist().count(0) == 2  # the other lanes transparent
    assert not image[3, :, 3].any()  # no frame: nothing drawn
    assert image[4, lane["dropped"], 3] > 0 and image[4, lane["network"], 3] == 0
    assert image[4, lane["dropped"], 3] < image[4, lane["tracker"], 3]  # opacity by share


# -- the frame log, fed by a real run ------------------------------------------------------

def result(index: int, source: str) -> FrameResult:
    return FrameResult(index=index, timestamp=index / 25, source=source, regime="normal",
                       buffer_len=0, latency_ms=0.0)


def test_frame_log_drains_in_order_from_another_thread() -> None:
    log = FrameLog()
    writer = threading.Thread(target=lambda: [log(result(i, PATTERN[i % 5]))
                                              for i in range(1, 2001)])
    writer.start()
    drained: list[tuple[int, str]] = []
    while writer.is_alive():
        drained += log.drain()
    writer.join()
    drained += log.drain()
    assert drained == [(i, PATTERN[i % 5]) for i in range(1, 2001)] and log.lost == 0


def test_frame_log_is_bounded() -> None:
    log = FrameLog(limit=10)
    for i in range(1, 26):
        log(result(i, "tracker"))
    assert [i for i, _ in log.drain()] == list(range(16, 26)) and log.lost == 15
    assert log.drain() == []


def test_a_real_run_gives_one_entry_per_frame(tud_campus, yolox_model) -> None:
    """TUD-Campus through the real pipeline (YOLOX-nano, interval 4) with a FrameLog
    among its sinks: the timeline gets every frame once, with the result's source."""
    from objecttracker.pipeline.config import load_config
    from objecttracker.pipeline.runner import Pipeline

    config = load_config(None).with_overrides({
        "Source.Path": str(tud_campus), "Network.Model": str(yolox_model),
        "Logger.Status": False, "Tracker.Scheduler": "interval", "Tracker.Interval": 4})
    log = FrameLog()
    results: list[FrameResult] = []
    summary = Pipeline(config).run([results.append, log])
    timeline = Timeline(capacity=16)  # grows on the way
    timeline.add(TimelineRecord(index, kind, summary["fps_network"], summary["fps_tracker"],
                                summary["fps_pipeline"]) for index, kind in log.drain())
    frames = len(list((tud_campus / "img1").glob("*.jpg")))
    assert len(timeline) == summary["frames_out"] == frames == len(results)
    assert [(r.index, r.kind) for r in timeline.entries()] == \
        [(r.index, r.source) for r in results]
    assert timeline.counts()["network"] == summary["detections_run"] - summary["detection_errors"]
    assert TimelineRecord.of(results[0], (1.0, 2.0, 3.0)) == \
        TimelineRecord(results[0].index, results[0].source, 1.0, 2.0, 3.0)


# -- the widget (pytest-qt, offscreen) -------------------------------------------------------

def painted(widget: TimelineWidget) -> np.ndarray:
    """The widget as Qt paints it: a copy, HxWx4 (B, G, R, A in memory)."""
    image = widget.grab().toImage().convertToFormat(QImage.Format_ARGB32)
    bits = image.constBits()
    bits.setsize(image.sizeInBytes())
    rows = np.frombuffer(bits, np.uint8).reshape(image.height(), image.bytesPerLine())
    return rows[:, :image.width() * 4].reshape(image.height(), image.width(), 4).copy()


def test_the_widget_draws_the_strip_the_lines_and_the_marker(qtbot) -> None:
    widget = TimelineWidget(max_rate=None)
    qtbot.addWidget(widget)
    widget.resize(800, 220)
    widget.show()
    qtbot.waitExposed(widget)
    empty = painted(widget)
    assert widget.refresh()  # the first refresh draws the (empty) state
    assert not widget.refresh()  # nothing changed: no redraw

    given = records(1, INITIAL_CAPACITY + 500)
    assert widget.add(given) == len(given)
    widget.set_current(700)
    assert widget.stale and widget.refresh() and not widget.stale
    assert as_tuples(widget.entries()) == as_tuples(given)
    x, _ = widget.curves["pipeline"].getData()
    assert len(x) == len(given)
    assert widget.markers[0].isVisible() and widget.markers[0].value() == 700
    frame = painted(widget)
    assert frame.shape == empty.shape and not np.array_equal(frame, empty)
    for kind in KINDS:  # each kind's colour somewhere in the strip (BGRA in memory)
        b, g, r = KIND_COLORS[kind][2], KIND_COLORS[kind][1], KIND_COLORS[kind][0]
        assert ((frame[..., 0] == b) & (frame[..., 1] == g) & (frame[..., 2] == r)).any(), kind

    widget.clear()
    assert widget.entries() == [] and widget.refresh()
    assert not widget.markers[0].isVisible()
    x, _ = widget.curves["network"].getData()
    assert x is None or len(x) == 0


def test_the_widget_follows_the_latest_frames_in_window_mode(qtbot) -> None:
    widget = TimelineWidget(window=100, max_rate=None)
    qtbot.addWidget(widget)
    widget.resize(600, 200)
    widget.show()
    qtbot.waitExposed(widget)
    for start in range(1, 1001, 50):  # batches, as display ticks would bring them
        widget.add(records(start, 50))
        widget.refresh()
    view = widget.fps_plot.getViewBox()
    low, high = view.viewRange()[0]
    assert 895 <= low <= 905 and 999 <= high <= 1002
    widget.grab()
    assert len(widget.entries()) == 1000

    widget.strip_plot.getViewBox().sigRangeChangedManually.emit([True, False])  # a pan
    assert not widget.following
    widget.add(records(1001, 50))
    widget.refresh()
    assert view.viewRange()[0] == [low, high]  # the user's range stays
    view.enableAutoRange(x=True)  # the "A" button
    widget.add(records(1051, 50))
    widget.refresh()
    low, high = view.viewRange()[0]
    assert widget.following and 995 <= low <= 1005 and 1099 <= high <= 1102


def test_refresh_is_throttled_to_max_rate_and_no_change_is_lost(qtbot) -> None:
    now = [100.0]
    widget = TimelineWidget(max_rate=4.0, clock=lambda: now[0])  # at most every 0.25 s
    qtbot.addWidget(widget)
    widget.add(records(1, 5))
    assert widget.refresh() and widget.refreshes == 1
    widget.add(records(6, 5))
    now[0] += 0.125
    assert not widget.refresh() and widget.stale  # too soon: kept for later
    now[0] += 0.125
    assert widget.refresh() and not widget.stale
    assert len(widget.curves["tracker"].getData()[0]) == 10
    widget.add(records(11, 1))
    assert widget.refresh(force=True) and widget.refreshes == 3  # the end of a run
    now[0] += 1.0
    assert not widget.refresh()  # nothing new


@pytest.mark.parametrize("width, height", [(800, 130), (1200, 220), (480, 130)])
def test_the_legend_never_covers_the_plots(qtbot, width: int, height: int) -> None:
    """The legend has a row of its own above the plots: its scene rectangle meets
    neither plot's data area (its view box, where the curves and the strip are drawn),
    at the GUI's height (130 px) and at other sizes; narrow, it takes more rows rather
    than push the plots out of the widget.  It still names the three FPS curves and
    the three kinds."""
    widget = TimelineWidget(max_rate=None)
    qtbot.addWidget(widget)
    widget.resize(width, height)
    widget.show()
    qtbot.waitExposed(widget)
    widget.add(records(1, 400))
    assert widget.refresh()
    QApplication.processEvents()  # the layout settles
    legend = widget.legend.sceneBoundingRect()
    inside = QRectF(0, 0, width, height)
    assert not legend.isEmpty() and inside.contains(legend)
    for plot in (widget.fps_plot, widget.strip_plot):
        area = plot.getViewBox().sceneBoundingRect()
        assert not legend.intersects(area), (legend, area)
        assert inside.contains(area) and area.height() >= 15, area
    view = widget.fps_plot.getViewBox().sceneBoundingRect()
    for curve in widget.curves.values():  # what each line draws: clipped to its view box
        line = curve.curve
        drawn = line.mapRectToScene(line.boundingRect()).intersected(view)
        assert not drawn.isEmpty() and not legend.intersects(drawn), curve.name()
    assert [label.text for _, label in widget.legend.items] == [
        "network FPS", "tracker FPS", "pipeline FPS", "detected", "tracked", "dropped"]
