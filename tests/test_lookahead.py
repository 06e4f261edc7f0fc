"""Look-ahead bridging: held frames corrected by the next detection, unit and end to end."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from objecttracker.tracker.lookahead import LookaheadBridge, interpolate
from objecttracker.pipeline.runner import Pipeline
from tests.test_pipeline import assert_every_frame_once, make_config, run_collect
from objecttracker.core.types import TrackedObject


@dataclass
class Result:
    """The fields of :class:`objecttracker.logger.writers.FrameResult` the bridge reads and writes."""

    index: int
    source: str = "tracker"
    objects: list[TrackedObject] = field(default_factory=list)
    captured_at: float = 0.0
    lookahead: dict | None = None


def obj(track_id: int, box: tuple[float, float, float, float], score: float = 0.9) -> TrackedObject:
    return TrackedObject(track_id, box, score, 0, "person")


def boxes(result: Result) -> dict[int, tuple[float, ...]]:
    return {o.id: tuple(o.box) for o in result.objects}


def test_track_detected_at_both_ends_is_interpolated() -> None:
    bridge = LookaheadBridge(max_age=30, max_held=8)
    first = Result(1, "network", [obj(1, (0, 0, 10, 20))])
    assert bridge.push(first, first.objects) == [first]
    # The visual tracker drifted: every bridged box sits at x = 50.
    gap = [Result(i, objects=[obj(1, (50, 0, 10, 20), 0.9 * 0.95 ** (i - 1))])
           for i in (2, 3, 4)]
    for held in gap:
        assert bridge.push(held) == []
    second = Result(5, "network", [obj(1, (40, 8, 14, 24))])
    released = bridge.push(second, second.objects)
    assert [r.index for r in released] == [2, 3, 4, 5]
    for held in gap:
        fraction = (held.index - 1) / 4
        expected = (40 * fraction, 8 * fraction, 10 + 4 * fraction, 20 + 4 * fraction)
        assert boxes(held)[1] == pytest.approx(expected)
        assert held.objects[0].score == pytest.approx(0.9 * 0.95 ** (held.index - 1))
    assert boxes(second)[1] == (40, 8, 14, 24)  # the detection frame itself is untouched


def test_live_hold_ends_when_one_more_frame_would_pass_the_latency_budget() -> None:
    """Fake clock: frames every 40 ms, a 100 ms budget; a held result leaves (as bridged)
    at the first frame after which it could no longer leave in time."""
    bridge = LookaheadBridge(max_age=30, max_held=32, max_wait=0.100, frame_period=0.040)
    first = Result(1, "network", [obj(1, (0, 0, 10, 10))], captured_at=0.0)
    assert bridge.push(first, first.objects, now=0.010) == [first]
    left, released = {}, {}
    for index in range(2, 8):
        captured = (index - 1) * 0.040
        for out in bridge.push(Result(index, captured_at=captured), now=captured + 0.010):
            left[out.index], released[out.index] = index, out
    # Frame 2 (captured at 40 ms) can wait until 140 ms: still held when frame 3 is
    # processed at 90 ms (90 + 40 <= 140), released with frame 4 (130 + 40 > 140).
    assert left == {2: 4, 3: 5, 4: 6, 5: 7}
    assert released[2].lookahead == {"left": "due", "age_ms": 90.0, "corrected": False}
    assert LookaheadBridge(30, 32, max_wait=0.030, frame_period=0.040).push(
        Result(2, captured_at=0.0), now=0.001) == [Result(2, captured_at=0.0)]  # no anchor


def test_each_held_result_leaves_with_why_and_whether_a_detection_reached_it() -> None:
    """Batch (no clock), no recovery frames, at most 2 held: frame 1 leaves with its
    own detection; frame 2 when two frames wait behind it (``full``); frames 3 and 4
    with detection frame 5, which corrected them, and 5 itself; 6-8 full; 9 and 10 at
    the end of the stream."""
    bridge = LookaheadBridge(max_age=30, max_held=2)
    results = [Result(i, "network" if i in (1, 5) else "tracker", [obj(1, (i, 0, 10, 10))])
               for i in range(1, 11)]
    out = {}
    for result in results:
        detected = result.objects if result.source == "network" else None
        for r in bridge.push(result, detected):
            out[r.index] = r.lookahead
    for r in bridge.flush():
        out[r.index] = r.lookahead
    assert {i: (x["left"], x["corrected"]) for i, x in out.items()} == {
        1: ("detection", False), 2: ("full", False), 3: ("detection", True),
        4: ("detection", True), 5: ("detection", False),
        6: ("full", False), 7: ("full", False), 8: ("full", False),
        9: ("flushed", False), 10: ("flushed", False)}
    assert all(x["age_ms"] is None for x in out.values())  # no clock given


def test_track_confirmed_by_its_second_detection_is_filled_in() -> None:
    bridge = LookaheadBridge(max_age=30, max_held=8)
    # Track 2 is tentative on frame 1 (detected, not shown); the gap shows only track 1.
    first = Result(1, "network", [obj(1, (0, 0, 10, 10))])
    bridge.push(first, [*first.objects, obj(2, (100, 0, 10, 10), 0.7)])
    gap = [Result(i, objects=[obj(1, (0, 0, 10, 10))]) for i in (2, 3)]
    for held in gap:
        bridge.push(held)
    second = Result(4, "network", [obj(1, (0, 0, 10, 10)), obj(2, (130, 0, 10, 10))])
    bridge.push(second, second.objects)
    assert [boxes(r)[2] for r in gap] == [pytest.approx((110, 0, 10, 10)),
                                          pytest.approx((120, 0, 10, 10))]
    assert [o.id for o in gap[0].objects] == [1, 2]
    assert gap[0].objects[1].score == pytest.approx(0.7)  # its detection's score


def test_track_not_detected_again_keeps_its_bridged_boxes() -> None:
    bridge = LookaheadBridge(max_age=30, max_held=8)
    first = Result(1, "network", [obj(1, (0, 0, 10, 10)), obj(2, (50, 0, 10, 10))])
    bridge.push(first, first.objects)
    held = Result(2, objects=[obj(1, (3, 0, 10, 10)), obj(2, (57, 1, 10, 10))])
    bridge.push(held)
    second = Result(3, "network", [obj(1, (4, 0, 10, 10))])  # track 2 lost here
    bridge.push(second, second.objects)
    assert boxes(held) == {1: pytest.approx((2, 0, 10, 10)), 2: (57, 1, 10, 10)}


def test_dropped_frames_stay_dropped_and_order_is_kept() -> None:
    bridge = LookaheadBridge(max_age=30, max_held=8)
    first = Result(1, "network", [obj(1, (0, 0, 10, 10))])
    bridge.push(first, first.objects)
    dropped = Result(2, "dropped")
    kept = Result(3, objects=[obj(1, (0, 0, 10, 10))])
    bridge.push(dropped)
    bridge.push(kept)
    second = Result(4, "network", [obj(1, (9, 0, 10, 10))])
    assert bridge.push(second, second.objects) == [dropped, kept, second]
    assert dropped.objects == []
    assert boxes(kept)[1] == pytest.approx((6, 0, 10, 10))


def test_frames_before_any_detection_pass_straight_through() -> None:
    bridge = LookaheadBridge(max_age=30, max_held=8)
    early = Result(1)
    assert bridge.push(early) == [early]


def test_hold_is_bounded_and_flush_releases_the_rest() -> None:
    # Detection switched off (GUI): frames leave uncorrected once max_held wait.
    bridge = LookaheadBridge(max_age=30, max_held=3)
    first = Result(1, "network", [obj(1, (0, 0, 10, 10))])
    bridge.push(first, first.objects)
    out = [r.index for i in range(2, 8) for r in bridge.push(Result(i))]
    assert out == [2, 3, 4]
    assert [r.index for r in bridge.flush()] == [5, 6, 7]
    assert bridge.flush() == []


def test_anchor_older_than_max_age_is_forgotten() -> None:
    bridge = LookaheadBridge(max_age=2, max_held=8)
    bridge.push(Result(1, "network", [obj(1, (0, 0, 10, 10))]), [obj(1, (0, 0, 10, 10))])
    bridge.push(Result(2, "network"), [])
    # Frame 1's anchor is 4 frames old on frame 5; track 2's is fresh.
    bridge.push(Result(5, "network"), [obj(2, (50, 0, 10, 10))])
    held = Result(6)
    assert bridge.push(held) == []
    later = Result(7, "network", [obj(1, (70, 0, 10, 10))])
    assert bridge.push(later, later.objects) == [held, later]
    assert held.objects == []  # not filled in from the stale anchor


def test_interpolate_endpoints() -> None:
    assert interpolate((0, 0, 2, 2), (10, 20, 4, 6), 0.0) == (0, 0, 2, 2)
    assert interpolate((0, 0, 2, 2), (10, 20, 4, 6), 1.0) == (10, 20, 4, 6)


def test_pipeline_with_lookahead_on_real_frames(tud_campus, yolox_model) -> None:
    """Every frame once, in order; a track detected on frames k and k+4 lies on the
    straight line between its two detected boxes on the three frames in between."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Scheduler": "interval", "Tracker.Interval": 4, "Tracker.Lookahead": True})
    results, summary = run_collect(Pipeline(config))
    assert_every_frame_once(results, summary, 71)
    by_index = {r.index: {o.id: np.array(o.box) for o in r.objects} for r in results}
    key_frames = [r.index for r in results if r.source == "network"]
    assert key_frames[:3] == [1, 5, 9]
    checked = 0
    for first, second in zip(key_frames, key_frames[1:]):
        for track_id in by_index[first].keys() & by_index[second].keys():
            for i in range(first + 1, second):
                fraction = (i - first) / (second - first)
                expected = by_index[first][track_id] + fraction * (
                    by_index[second][track_id] - by_index[first][track_id])
                assert np.allclose(by_index[i][track_id], expected), (track_id, i)
                checked += 1
    assert checked > 100
    # Without the look-ahead the bridged boxes are the visual trackers' own.
    plain, _ = run_collect(Pipeline(config.with_overrides({"Tracker.Lookahead": False})))
    assert any(not np.allclose(o.box, by_index[r.index].get(o.id, -1))
               for r in plain if r.source == "tracker" for o in r.objects)


def test_recovery_fills_a_track_missed_on_detection_frames_and_found_again() -> None:
    """Every frame a detection frame: track 1 is missed on frames 2 and 3 and found on 4;
    with ``recovery`` 3 the results of 2 and 3 are still held and get the interpolation,
    and they leave in frame order."""
    bridge = LookaheadBridge(max_age=30, max_held=8, recovery=3)
    out: list[Result] = []
    for index, x in ((1, 0.0), (2, None), (3, None), (4, 30.0), (5, 40.0)):
        found = [obj(1, (x, 0, 10, 20))] if x is not None else []
        result = Result(index, "network", list(found))
        out += bridge.push(result, found)
    out += bridge.flush()
    assert [r.index for r in out] == [1, 2, 3, 4, 5]
    assert [boxes(r)[1][0] for r in out] == [0.0, 10.0, 20.0, 30.0, 40.0]


def test_without_recovery_a_gap_between_detection_frames_stays_empty() -> None:
    bridge = LookaheadBridge(max_age=30, max_held=8)
    released = []
    for index, x in ((1, 0.0), (2, None), (3, 20.0)):
        found = [obj(1, (x, 0, 10, 20))] if x is not None else []
        released += bridge.push(Result(index, "network", list(found)), found)
    assert [r.index for r in released] == [1, 2, 3]
    assert boxes(released[1]) == {}


def test_recovery_shows_a_new_track_from_its_first_detection() -> None:
    """A tentative track (detected on frame 1, not shown) confirmed on frame 2 is added
    to frame 1 while frame 1 is still held."""
    bridge = LookaheadBridge(max_age=30, max_held=8, recovery=2)
    first = Result(1, "network", [])
    assert bridge.push(first, [obj(7, (5, 5, 10, 20), 0.7)]) == []
    second = Result(2, "network", [obj(7, (6, 5, 10, 20))])
    bridge.push(second, second.objects)
    released = bridge.flush()
    assert [r.index for r in released] == [1, 2]
    assert boxes(released[0]) == {7: (5, 5, 10, 20)}


def test_recovery_never_holds_more_than_max_held() -> None:
    bridge = LookaheadBridge(max_age=30, max_held=2, recovery=10)
    released = []
    for index in range(1, 7):
        found = [obj(1, (index, 0, 10, 20))]
        released += bridge.push(Result(index, "network", list(found)), found)
    assert [r.index for r in released] == [1, 2, 3, 4]
    assert [r.index for r in bridge.flush()] == [5, 6]
