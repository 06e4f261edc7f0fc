"""The tracks panel (objecttracker.gui.tracks) and the track overlays (render.draw_tracks).

The history is fed the real results of the real pipeline (YOLOX-nano) on the whole
TUD-Campus sequence, and checked against those results; the list widget runs under
Qt's ``offscreen`` platform (set before Qt starts) and is driven by real mouse clicks.
"""

from __future__ import annotations

import os
import threading
from collections import defaultdict
from dataclasses import replace

os.environ["QT_QPA_PLATFORM"] = "offscreen"  # before any QApplication exists

import numpy as np
import pytest

from tests.conftest import shared_path

pytest.importorskip("PyQt5.QtWidgets")
pytest.importorskip("pytestqt")

from PyQt5.QtCore import QPoint, Qt  # noqa: E402

from objecttracker.core.types import FrameResult, TrackedObject  # noqa: E402
from objecttracker.gui.render import (DIMMED_THICKNESS, HIGHLIGHT_THICKNESS,  # noqa: E402
                                      TrackStyle, draw_tracks, id_color)
from objecttracker.gui.track_list import TrackListWidget  # noqa: E402
from objecttracker.gui.tracks import (MAX_ROWS, MAX_TRACKS, TRAIL_FRAMES,  # noqa: E402
                                      TrackHistory, TrackRow)


# -- a real run ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def real_run() -> tuple[list[FrameResult], TrackHistory]:
    """TUD-Campus (71 frames, more than a trail) through the real pipeline, with a
    TrackHistory among its sinks; the results as the sinks got them."""
    from objecttracker.pipeline.config import load_config
    from objecttracker.pipeline.runner import Pipeline

    sequence = shared_path("data", "mot15", "TUD-Campus")
    config = load_config(None).with_overrides({
        "Source.Path": str(sequence),
        "Network.Model": str(shared_path("models", "yolox_nano.onnx")),
        "Logger.Status": False}, origin="test")
    results: list[FrameResult] = []
    history = TrackHistory()
    summary = Pipeline(config).run([results.append, history])
    assert summary["frames_out"] == len(results) == len(list((sequence / "img1").glob("*.jpg")))
    return results, history


def sightings(results: list[FrameResult]) -> dict[int, list[tuple[int, TrackedObject]]]:
    """ID -> (frame, object) on every frame the ID was reported, in frame order."""
    seen: dict[int, list[tuple[int, TrackedObject]]] = defaultdict(list)
    for result in results:
        for obj in result.objects:
            seen[obj.id].append((result.index, obj))
    return seen


def feet(obj: TrackedObject) -> tuple[float, float]:
    x, y, w, h = obj.box
    return x + w / 2, y + h


def expected_rows(results: list[FrameResult], frame: int,
                  window: int = TRAIL_FRAMES) -> list[TrackRow]:
    """The rows as of ``frame``, computed from the results alone.  The score is the
    one on the last frame seen, while that frame is among the last ``window`` frames
    the track was seen on (the trail the history keeps), else the newest score."""
    on_frame = {o.id for r in results if r.index == frame for o in r.objects}
    every = sightings(results)
    rows = []
    for track_id, seen in sightings([r for r in results if r.index <= frame]).items():
        (first, _), (last, obj) = seen[0], seen[-1]
        kept = every[track_id][-window:]
        score = obj.score if last >= kept[0][0] else kept[-1][1].score
        rows.append(TrackRow(track_id, obj.label, last - first + 1, score, first, last,
                             track_id in on_frame))
    return sorted((r for r in rows if r.on_screen), key=lambda r: r.id) + sorted(
        (r for r in rows if not r.on_screen), key=lambda r: (-r.last_frame, r.id))


def test_rows_match_the_real_results(real_run) -> None:
    results, history = real_run
    newest = results[-1].index
    assert history.newest_frame == newest
    rows = history.rows()
    assert rows == expected_rows(results, newest)
    assert len(rows) == len(sightings(results)) == len(history)
    assert [r.on_screen for r in rows] == sorted((r.on_screen for r in rows), reverse=True)
    assert {r.id for r in rows if r.on_screen} == {o.id for o in results[-1].objects}
    assert any(not r.on_screen for r in rows)  # TUD-Campus: some people have left
    assert all(r.label == "person" and 0 < r.last_score <= 1 for r in rows)


@pytest.mark.parametrize("back", [1, 15, 30, 50])
def test_rows_of_an_older_frame_are_as_they_were_then(real_run, back: int) -> None:
    results, history = real_run
    frame = results[-1].index - back
    rows = history.rows(frame)
    assert rows == expected_rows(results, frame)
    assert all(r.first_frame <= r.last_frame <= frame for r in rows)


def test_trails_are_the_feet_up_to_the_frame_asked(real_run) -> None:
    results, history = real_run
    seen = sightings(results)
    assert max(len(s) for s in seen.values()) > TRAIL_FRAMES  # a trail had to be cut
    for result in results[-30:]:
        trails = history.trails(result.index)
        assert set(trails) == {o.id for o in result.objects}
        for track_id, points in trails.items():
            kept = seen[track_id][-TRAIL_FRAMES:]  # the window the history keeps
            assert points == [feet(o) for f, o in kept if f <= result.index]
            assert 1 <= len(points) <= TRAIL_FRAMES
    assert history.trails(results[-1].index + 1) == {}  # no frame yet: nobody on it


def test_a_short_trail_window_forgets_older_frames(real_run) -> None:
    results, _ = real_run
    history = TrackHistory(trail_frames=10)
    for result in results:
        history(result)
    seen = sightings(results)
    for result in results:
        trails = history.trails(result.index)
        for track_id in {o.id for o in result.objects}:
            kept = seen[track_id][-10:]
            if result.index in [f for f, _ in kept]:
                assert trails[track_id] == [feet(o) for f, o in kept if f <= result.index]
            else:  # the window no longer reaches back to that frame
                assert track_id not in trails
    assert all(len(p) <= 10 for p in history.trails(results[-1].index).values())
    for frame in (results[-1].index, results[-1].index - 5, results[-1].index - 30):
        assert history.rows(frame) == expected_rows(results, frame, window=10)


def test_dropped_results_add_nothing(real_run) -> None:
    results, _ = real_run
    history = TrackHistory()
    for result in results[:20]:
        history(result)
    rows, trails = history.rows(), history.trails(20)
    somebody = results[19].objects[0]
    history(FrameResult(21, 0.0, "dropped", "normal", 0, 0.0, [somebody],
                        drop_reason="buffer full"))
    history(FrameResult(22, 0.0, "dropped", "normal", 0, 0.0, drop_reason="buffer full"))
    assert history.newest_frame == 20
    assert history.rows() == rows and history.trails(20) == trails
    assert history.trails(21) == {}
    for result in results[20:]:  # the run goes on past the dropped frames
        history(result)
    assert history.rows() == expected_rows(results, results[-1].index)


def test_a_frame_back_starts_a_new_history_and_clear_forgets(real_run) -> None:
    results, _ = real_run
    history = TrackHistory()
    for result in results[:30]:
        history(result)
    for result in results[:5]:  # a seek back: a new run, whose IDs are not the old ones
        history(result)
    assert history.rows() == expected_rows(results[:5], 5)
    history.clear()
    assert history.rows() == [] and history.trails(5) == {} and len(history) == 0
    assert history.newest_frame is None
    # The window asks for the rows of the frame it shows, which a restart has just
    # cleared away: none, not an error.
    assert history.rows(12) == [] and TrackHistory().rows(3) == []


# -- bounds (synthetic IDs) ------------------------------------------------------------------

def person(track_id: int, frame: int, score: float = 0.5) -> TrackedObject:
    return TrackedObject(track_id, (float(frame), 10.0, 20.0, 40.0), score, 0, "person")


def crowd(frame: int, ids: list[int]) -> FrameResult:
    return FrameResult(frame, 0.0, "tracker", "normal", 0, 0.0, [person(i, frame) for i in ids])


def test_memory_is_bounded_forgetting_the_tracks_unseen_longest() -> None:
    history = TrackHistory(max_tracks=100)
    for frame in range(1, 501):  # 7 new IDs a frame, and ID 1 all along
        history(crowd(frame, [1] + [frame * 10 + k for k in range(7)]))
    assert len(history) == 100
    rows = history.rows(limit=1000)
    assert len(rows) == 100
    assert rows[0] == TrackRow(1, "person", 500, 0.5, 1, 500, True)
    newcomers = [frame * 10 + k for frame in range(1, 501) for k in range(7)]
    assert {r.id for r in rows} == {1, *newcomers[-99:]}  # the 99 seen last stay
    assert len(history.trails(500)) == 8


def test_the_default_bounds() -> None:
    history = TrackHistory()
    for frame in range(1, 3001):  # two new IDs a frame, each seen once
        history(crowd(frame, [2 * frame, 2 * frame + 1]))
    assert len(history) == MAX_TRACKS
    rows = history.rows()
    assert len(rows) == MAX_ROWS
    assert [r.id for r in rows[:2]] == [6000, 6001] and all(r.on_screen for r in rows[:2])
    assert [r.last_frame for r in rows[2:]] == sorted((r.last_frame for r in rows[2:]),
                                                      reverse=True)
    long_lived = TrackHistory()
    for frame in range(1, 201):
        long_lived(crowd(frame, [7]))
    assert len(long_lived.trails(200)[7]) == TRAIL_FRAMES


def test_rows_of_any_frame_with_a_limit_match_the_results() -> None:
    """People coming and going at random (fixed seed), with gaps: every frame's rows,
    cut to a few, are the first rows computed from the results alone."""
    generator = np.random.default_rng(7)
    results = [crowd(frame, sorted({int(i) for i in generator.integers(1, 60, 12)}))
               for frame in range(1, 121)]
    history = TrackHistory()
    for result in results:
        history(result)
    for frame in range(1, 122):
        for limit in (5, 30, MAX_ROWS):
            assert history.rows(frame, limit=limit) == expected_rows(results, frame)[:limit]


def test_reading_while_the_worker_writes() -> None:
    """The GUI thread reads while the worker thread writes: no error, and the rows
    read are consistent with one state (every on-screen row seen on that frame)."""
    history = TrackHistory(max_tracks=50)
    errors: list[BaseException] = []
    done = threading.Event()

    def write() -> None:
        try:
            for frame in range(1, 3001):
                history(crowd(frame, [frame % 97, frame % 89 + 100, frame % 13 + 200]))
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)
        finally:
            done.set()

    writer = threading.Thread(target=write)
    writer.start()
    reads = 0
    while not done.is_set() or reads == 0:
        rows = history.rows()
        newest = max((r.last_frame for r in rows), default=None)
        assert all(r.last_frame == newest for r in rows if r.on_screen)
        if newest is not None:
            history.trails(newest)
        reads += 1
    writer.join()
    assert not errors and len(history) == 50


# -- drawing ---------------------------------------------------------------------------------

def mask_of(canvas: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    return np.all(canvas == np.array(color, np.uint8), axis=2)


def test_a_box_line_no_longer_covers_a_label() -> None:
    """A's label sits above A's box; B's left and top edges cross it.  The label's box
    must stay A's colour and text, with no pixel of B's colour."""
    a = TrackedObject(1, (20.0, 60.0, 60.0, 80.0), 0.9, 0, "person")
    b = TrackedObject(2, (40.0, 30.0, 90.0, 120.0), 0.8, 0, "person")
    canvas = draw_tracks(np.zeros((200, 200, 3), np.uint8), [a, b], 1.0)
    label = mask_of(canvas, id_color(1))[40:59, 20:80]  # A's label: above y=59
    assert label.any()
    rows = np.nonzero(mask_of(canvas, id_color(1))[:59, 20:80].any(axis=1))[0]
    top, bottom = rows.min(), rows.max()
    assert top > 30  # the label is A's, below B's top edge (y=30)
    region = canvas[top:bottom + 1, 20:80]
    assert not mask_of(region, id_color(2)).any()  # B's vertical line (x=40) is under it
    assert mask_of(region, (0, 0, 0)).any()  # the text
    without_labels = draw_tracks(np.zeros((200, 200, 3), np.uint8), [a, b], 1.0, labels=False)
    assert mask_of(without_labels[top:bottom + 1, 20:80], id_color(2)).any()  # B crosses there


def colored(canvas: np.ndarray, track_id: int) -> int:
    return int(mask_of(canvas, id_color(track_id)).sum())


def test_highlight_draws_the_followed_box_thick_and_the_others_thin() -> None:
    a = TrackedObject(3, (20.0, 20.0, 60.0, 100.0), 0.9, 0, "person")
    b = TrackedObject(4, (120.0, 20.0, 60.0, 100.0), 0.9, 0, "person")

    def drawn(**options) -> np.ndarray:
        return draw_tracks(np.zeros((160, 220, 3), np.uint8), [a, b], 1.0, labels=False,
                           **options)

    plain, followed = drawn(), drawn(highlight=3)
    assert colored(plain, 3) == colored(plain, 4)
    assert colored(followed, 3) > colored(plain, 3) > colored(followed, 4)
    row = 70  # the left edge of each box, halfway down
    thick = mask_of(followed, id_color(3))[row, :60].sum()
    default = mask_of(plain, id_color(3))[row, :60].sum()
    thin = mask_of(followed, id_color(4))[row, 100:160].sum()
    assert thick > default > thin == DIMMED_THICKNESS  # OpenCV: an even width w is w + 1 px
    assert thick >= HIGHLIGHT_THICKNESS
    assert np.array_equal(drawn(highlight=99)[:, :, 0] > 0, drawn(thickness=1)[:, :, 0] > 0)


def test_trails_draw_the_id_colour_along_the_path() -> None:
    trail = [(20.0, 100.0), (120.0, 100.0), (120.0, 200.0)]  # image pixels
    canvas = draw_tracks(np.zeros((150, 150, 3), np.uint8), [], 0.5, trails={5: trail})
    mask = mask_of(canvas, id_color(5))
    assert mask[50, 10:61].all() and mask[50:101, 60].all()  # scaled by 0.5
    assert mask.sum() == len(range(10, 61)) + len(range(51, 101))  # and nothing else
    assert not draw_tracks(np.zeros((50, 50, 3), np.uint8), [], 1.0, trails={5: []}).any()


def test_scores_widen_the_label() -> None:
    obj = TrackedObject(7, (20.0, 40.0, 10.0, 30.0), 0.83, 0, "person")

    def label_right_edge(**options) -> int:
        canvas = draw_tracks(np.zeros((100, 200, 3), np.uint8), [obj], 1.0, **options)
        return int(np.nonzero(mask_of(canvas[:39], id_color(7)).any(axis=0))[0].max())

    assert label_right_edge(scores=True) > label_right_edge() > 30  # past the box
    assert label_right_edge(style=TrackStyle(scores=True)) == label_right_edge(scores=True)
    with pytest.raises(TypeError):
        draw_tracks(np.zeros((10, 10, 3), np.uint8), [obj], 1.0, score=True)  # a typo


def test_the_real_trails_are_drawn(real_run) -> None:
    results, history = real_run
    result = results[-1]
    canvas = draw_tracks(np.zeros((480, 640, 3), np.uint8), result.objects, 0.5,
                         labels=False, trails=history.trails(result.index))
    for track_id, points in history.trails(result.index).items():
        x, y = points[0]  # the oldest point: away from the box
        near = mask_of(canvas, id_color(track_id))[int(y / 2) - 1:int(y / 2) + 2,
                                                   int(x / 2) - 1:int(x / 2) + 2]
        assert near.any(), track_id


# -- the list widget (pytest-qt, offscreen, real clicks) -------------------------------------

def click(qtbot, table: TrackListWidget, pos: QPoint) -> None:
    qtbot.mouseClick(table.viewport(), Qt.LeftButton, pos=pos)


def row_center(table: TrackListWidget, track_id: int) -> QPoint:
    number = next(n for n in range(table.rowCount()) if table.item(n, 0).text() == str(track_id))
    return table.visualItemRect(table.item(number, 1)).center()


def selected_ids(table: TrackListWidget) -> list[int]:
    return [int(table.item(index.row(), 0).text())
            for index in table.selectionModel().selectedRows()]


@pytest.fixture
def table(qtbot) -> TrackListWidget:
    widget = TrackListWidget()
    qtbot.addWidget(widget)
    widget.resize(270, 400)
    widget.show()
    qtbot.waitExposed(widget)
    return widget


def test_a_click_follows_a_track_and_a_second_click_lets_it_go(qtbot, table, real_run) -> None:
    results, history = real_run
    rows = history.rows()
    assert table.show_rows(rows) and not table.show_rows(list(rows))  # the same: no work
    assert [table.item(n, 0).text() for n in range(table.rowCount())] == [str(r.id) for r in rows]
    chosen = next(r for r in rows if r.on_screen).id
    with qtbot.waitSignal(table.track_selected) as blocker:
        click(qtbot, table, row_center(table, chosen))
    assert blocker.args == [chosen] and table.selected_id == chosen
    assert selected_ids(table) == [chosen]

    older = history.rows(results[-1].index - 40)  # new data, other order
    assert [r.id for r in older] != [r.id for r in rows]
    with qtbot.assertNotEmitted(table.track_selected):
        assert table.show_rows(older)
    assert table.selected_id == chosen and selected_ids(table) == [chosen]

    with qtbot.waitSignal(table.track_selected) as blocker:
        click(qtbot, table, row_center(table, chosen))
    assert blocker.args == [None] and table.selected_id is None and selected_ids(table) == []


def test_a_click_below_the_rows_clears_and_another_row_switches(qtbot, table, real_run) -> None:
    _, history = real_run
    rows = history.rows()
    table.show_rows(rows)
    first, second = rows[0].id, rows[1].id
    click(qtbot, table, row_center(table, first))
    with qtbot.waitSignal(table.track_selected) as blocker:
        click(qtbot, table, row_center(table, second))
    assert blocker.args == [second] and selected_ids(table) == [second]
    below = table.visualItemRect(table.item(table.rowCount() - 1, 1)).center() + QPoint(0, 60)
    assert not table.indexAt(below).isValid()
    with qtbot.waitSignal(table.track_selected) as blocker:
        click(qtbot, table, below)
    assert blocker.args == [None] and table.selected_id is None
    with qtbot.assertNotEmitted(table.track_selected):
        click(qtbot, table, below)  # nothing selected: nothing to say


def test_rows_off_screen_are_greyed_and_cells_update_in_place(table, real_run) -> None:
    _, history = real_run
    rows = history.rows()
    table.show_rows(rows)
    colors = {r.on_screen: table.item(n, 2).foreground().color().name()
              for n, r in enumerate(rows)}
    assert colors[True] != colors[False]
    item = table.item(0, 3)
    aged = [replace(r, age=r.age + 1, last_score=0.5) for r in rows]
    assert table.show_rows(aged)
    assert table.item(0, 3) is item and item.text() == "0.50"  # the same cell, new text
    assert table.item(0, 2).text() == str(rows[0].age + 1)
    table.show_rows(aged[:2])
    assert table.rowCount() == 2


def test_the_selection_follows_its_id_and_the_setter(qtbot, table) -> None:
    rows = [TrackRow(i, "person", 10, 0.9, 1, 10, True) for i in (1, 2, 3)]
    table.show_rows(rows)
    with qtbot.waitSignal(table.track_selected) as blocker:
        table.selected_id = 2
    assert blocker.args == [2] and selected_ids(table) == [2]
    with qtbot.assertNotEmitted(table.track_selected):
        table.show_rows(rows[::2])  # 2 is not listed: still followed, nothing selected
        assert table.selected_id == 2 and selected_ids(table) == []
        table.show_rows(rows[::-1])  # back, elsewhere: selected again
    assert selected_ids(table) == [2]
    with qtbot.waitSignal(table.track_selected) as blocker:
        table.selected_id = None
    assert blocker.args == [None] and selected_ids(table) == []


def test_no_horizontal_scrollbar_at_270_pixels(qtbot, table) -> None:
    rows = [TrackRow(10000 + i, "traffic light", 99999, 0.99, 1, 99999, i % 2 == 0)
            for i in range(60)]  # enough for a vertical scrollbar
    table.show_rows(rows)
    qtbot.wait(10)  # the layout settles
    assert table.verticalScrollBar().maximum() > 0
    assert table.horizontalScrollBar().maximum() == 0
    assert table.horizontalHeader().length() <= table.viewport().width()


def test_the_follow_window_keeps_the_track_centred_inside_the_frame() -> None:
    """View → Follow: three times the box around it, the frame's aspect ratio, never
    less than a third of the frame, never outside it (a box at the edge moves off
    centre instead)."""
    from objecttracker.gui.render import follow_window

    x1, y1, x2, y2 = follow_window((768, 576), (300, 200, 40, 100))
    assert (x2 - x1) / (y2 - y1) == pytest.approx(768 / 576, rel=0.01)
    assert ((x1 + x2) / 2, (y1 + y2) / 2) == pytest.approx((320, 250), abs=1)
    assert y2 - y1 == pytest.approx(300, abs=1)  # 3 x the box's height
    small = follow_window((768, 576), (10, 10, 4, 4))
    assert small == (0, 0, 256, 192)  # a third of the frame, kept inside it
    edge = follow_window((768, 576), (740, 500, 28, 76))
    assert edge[2] == 768 and edge[3] == 576 and edge[0] > 0
    assert follow_window((640, 480), (0, 0, 640, 480)) == (0, 0, 640, 480)
