"""A run that goes on with other settings (pipeline.continuation): the same source,
tracks and output, on the real PETS09-S2L1 video and TUD-Campus."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from objecttracker.core.types import FrameResult
from objecttracker.logger.writers import RunWriter
from objecttracker.pipeline.assembly import open_run
from objecttracker.pipeline.config import load_config
from objecttracker.pipeline.continuation import (Segment, changed_keys, continue_run,
                                                 merged_summary, needs_restart,
                                                 segment_after, segment_configs)
from tests.conftest import demo_video


def iou(a, b) -> float:
    ax, ay, aw, ah = a
    bx, by, bw, bh = b
    w = min(ax + aw, bx + bw) - max(ax, bx)
    h = min(ay + ah, by + bh) - max(ay, by)
    inter = max(0.0, w) * max(0.0, h)
    return inter / (aw * ah + bw * bh - inter) if inter else 0.0


def run_with_changes(config, out: Path, changes: dict[int, dict]) -> tuple[list[FrameResult], dict]:
    """A headless run into ``out``: when frame N of ``changes`` comes out, the run
    hands over and goes on with those settings.  Every result, and the summary."""
    opened = open_run(config)
    pipeline, writer = opened.pipeline, opened.writer
    assert isinstance(writer, RunWriter)
    results: list[FrameResult] = []
    segments: list[Segment] = []
    segment = Segment(1, {}, {})

    def sink(result: FrameResult) -> None:
        results.append(result)
        if result.index in changes:
            pipeline.hand_over()

    while True:
        summary = pipeline.run([writer.write_frame, sink])
        segments.append(replace(segment, summary=summary))
        if not pipeline.handed_over:
            break
        done = results[-1].index
        # The frames the camera had read are tracked before the run hands over.
        assert done == pipeline.source.info.first_index - 1 + pipeline.frames_read
        overrides = next(c for frame, c in changes.items()
                         if segment.first_frame <= frame <= done)
        previous, config = pipeline, config.with_overrides(overrides, origin="test")
        pipeline = continue_run(previous, config)
        segment = segment_after(previous, pipeline, {})
        assert segment.first_frame == done + 1
    merged = merged_summary(segments)
    writer.close(merged)
    return results, merged


def mot_rows(out: Path) -> np.ndarray:
    return np.loadtxt(out / "results.txt", delimiter=",", ndmin=2)


def test_changing_the_tracker_at_frame_400_keeps_the_ids_and_writes_each_frame_once(
        tmp_path, yolox_model) -> None:
    """PETS09-S2L1 (795 frames), as the GUI runs it (no look-ahead): MEDIANFLOW, then
    KCF from frame ~400.  Frames 1-795 are written once each; every person the
    unchanged run carries from the last frame before the change to the first frame
    after it keeps its ID, at the same place.  (KCF, not CSRT, for the suite's time:
    CSRT on the 395 frames after the change took 70 s of the test's 105.)  The
    unchanged run is compared only up to 10 frames after the change, so it stops
    there."""
    video = demo_video()
    config = load_config(None).with_overrides(
        {"Source.Path": str(video), "Network.Model": str(yolox_model),
         "Logger.Path": str(tmp_path / "changed"), "Tracker.Lookahead": False},
        origin="test")
    changed, summary = run_with_changes(config, tmp_path / "changed",
                                        {400: {"Tracker.Type": "KCF"}})
    ahead = 2 * config.settings.source.buffer_size
    reference, _ = run_with_changes(
        config.with_overrides({"Logger.Path": str(tmp_path / "ref"),
                               "Source.MaxFrames": 401 + ahead + 10}, origin="test"),
        tmp_path / "ref", {})
    assert [r.index for r in changed] == list(range(1, 796))
    frames = sorted(int(p.stem) for p in (tmp_path / "changed" / "frames").glob("*.yml"))
    assert frames == list(range(1, 796))
    rows = mot_rows(tmp_path / "changed")
    assert set(rows[:, 0].astype(int)) <= set(range(1, 796))
    assert summary["frames_out"] == 795 and summary["end_reason"] == "end_of_stream"
    [change] = summary["settings_changes"]
    boundary = change["frame"]  # the first frame tracked with KCF
    # It applies from the next frame the camera reads: the frames already read (at most
    # a buffer of them, and a buffer of results not yet written) are tracked as before.
    assert change["set"] == {"Tracker.Type": "KCF"} and 400 < boundary <= 401 + ahead
    assert summary["config"]["Tracker"]["Type"] == "KCF"
    # Before the change both runs are the same run.
    by_frame = {r.index: r for r in changed}
    ref_frame = {r.index: r for r in reference}
    for index in range(1, boundary):
        assert [(o.id, o.box) for o in by_frame[index].objects] == \
            [(o.id, o.box) for o in ref_frame[index].objects]
    before = {o.id: o.box for o in by_frame[boundary - 1].objects}
    kept_by_reference = {o.id for o in ref_frame[boundary].objects} & set(before)
    after = {o.id: o.box for o in by_frame[boundary].objects}
    assert len(kept_by_reference) >= 2  # people on screen across the boundary
    for track_id in kept_by_reference:
        assert track_id in after, track_id
        assert iou(before[track_id], after[track_id]) > 0.5, track_id
    # And they stay theirs a while: the IDs on screen 10 frames on are mostly the same.
    later = {o.id for o in by_frame[boundary + 10].objects}
    ref_later = {o.id for o in ref_frame[boundary + 10].objects}
    assert len(later & ref_later) >= 0.8 * len(ref_later)


def test_a_model_that_cannot_load_leaves_the_run_untouched(tmp_path, yolox_model,
                                                           tud_campus) -> None:
    """continue_run with a model that does not load raises, and the run goes on with
    its own parts (the GUI's fallback): no frame lost, the tracker kept."""
    from objecttracker.core.errors import UserError

    broken = tmp_path / "broken.onnx"
    broken.write_bytes(b"not a model")
    config = load_config(None).with_overrides(
        {"Source.Path": str(tud_campus), "Network.Model": str(yolox_model),
         "Logger.Status": False}, origin="test")
    opened = open_run(config)
    pipeline = opened.pipeline
    results: list[FrameResult] = []

    def sink(result: FrameResult) -> None:
        results.append(result)
        if result.index == 10:
            pipeline.hand_over()

    pipeline.run([sink])
    assert pipeline.handed_over
    tracker = pipeline.tracker
    with pytest.raises(UserError):
        continue_run(pipeline, config.with_overrides({"Network.Model": str(broken)},
                                                     origin="test"))
    following = continue_run(pipeline, config)
    assert following.tracker is tracker and following.detector is pipeline.detector
    following.run([results.append])
    assert [r.index for r in results] == list(range(1, 72))


def test_which_changes_continue_and_which_restart() -> None:
    base = load_config(None)
    assert not needs_restart(base, base.with_overrides({"Tracker.Type": "KCF",
                                                        "Network.Confidence": 0.5}))
    assert needs_restart(base, base.with_overrides({"Source.Path": "elsewhere.avi"}))
    assert needs_restart(base, base.with_overrides({"Logger.Path": "other"}))
    assert changed_keys(base, base.with_overrides({"Tracker.Interval": 2})) == \
        {"Tracker.Interval": 2}


def test_a_merged_summary_sums_the_counts_and_keeps_the_rates_honest() -> None:
    def part(first, frames, dropped, detections, fps_net, fps_trk, wall, paused):
        return {"first_frame": first, "frames_in": frames, "frames_out": frames,
                "frames_dropped": dropped, "detections_run": detections,
                "detection_errors": 0, "first_detection_error": None,
                "fps_network": fps_net, "fps_tracker": fps_trk, "wall_seconds": wall,
                "paused_seconds": paused, "end_reason": "handover", "config": {}}

    a = part(1, 100, 0, 25, 20.0, 50.0, 4.0, 1.0)
    b = {**part(101, 50, 10, 10, 10.0, 40.0, 3.0, 0.0), "end_reason": "end_of_stream"}
    merged = merged_summary([Segment(1, {}, a), Segment(101, {"Tracker.Type": "KCF"}, b)])
    assert merged["frames_out"] == 150 and merged["frames_dropped"] == 10
    assert merged["first_frame"] == 1 and merged["end_reason"] == "end_of_stream"
    # 35 detections in 25/20 + 10/10 = 2.25 s busy; 140 tracked frames in 2 + 1 s.
    assert merged["fps_network"] == round(35 / 2.25, 2)
    assert merged["fps_tracker"] == round(140 / 3.0, 2)
    assert merged["fps_pipeline"] == round(150 / 6.0, 2)  # paused time left out
    assert merged["settings_changes"] == [{"frame": 101, "set": {"Tracker.Type": "KCF"},
                                           "was": {}}]


def test_a_run_whose_interval_changed_replays_segment_by_segment(tmp_path, yolox_model,
                                                                 tud_campus) -> None:
    """Interval 4, then 2 from frame ~20 on: the replay rebuilds each segment's policy
    from settings_changes and reproduces every decision; the last segment's policy
    alone would not."""
    from objecttracker.pipeline.replay import load_frames, policy_for_run, replay, replay_run

    out = tmp_path / "out"
    config = load_config(None).with_overrides(
        {"Source.Path": str(tud_campus), "Network.Model": str(yolox_model),
         "Logger.Path": str(out), "Tracker.Lookahead": False}, origin="test")
    results, summary = run_with_changes(config, out, {20: {"Tracker.Interval": 2}})
    assert [r.index for r in results] == list(range(1, 72))
    [change] = summary["settings_changes"]
    assert change["set"] == {"Tracker.Interval": 2} and change["was"] == {"Tracker.Interval": 4}
    assert segment_configs(summary)[0][1]["Tracker.Interval"] == 4
    report = replay_run(out)
    assert report.decisions > 20 and report.mismatches == []
    assert replay(policy_for_run(summary), load_frames(out))  # one policy: wrong
