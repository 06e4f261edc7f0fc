"""The adaptive scheduler and the input-size ladder: rules on constructed track states,
the buffer's plan-then-decide order, and both on real frames end to end."""

from __future__ import annotations

import threading
from dataclasses import replace

import cv2
import numpy as np
import pytest
import yaml

from objecttracker.core.types import FrameResult
from objecttracker.logger.writers import RunWriter
from objecttracker.pipeline.buffer import DelayedRealTimeBuffer
from objecttracker.pipeline.policies import (ARRIVAL, INPUT_SIZE, KEY_FRAME, PLAN_HORIZON,
                                             TRACKER_ALARM, AdaptivePolicy, Decision,
                                             IntervalPolicy, Observation, choose_input_size,
                                             decide_input_side, input_budget_ms, replay,
                                             thumbnail)
from objecttracker.pipeline.replay import replay_run
from objecttracker.pipeline.runner import Pipeline, build_detector
from objecttracker.tracker.geometry import iou_matrix
from objecttracker.tracker.multi import MultiObjectTracker, TrackMotion
from tests.test_pipeline import assert_every_frame_once, make_config
from tests.test_policies import observation

FRAME = (640, 480)
RNG = np.random.default_rng(7)
BACKGROUND = RNG.integers(60, 200, (240, 320, 3), dtype=np.uint8)


def track(x: float, y: float, vx: float = 0.0, vy: float = 0.0, *, w: float = 40.0,
          h: float = 80.0, confirmed: bool = True, velocity_std: float = 0.2,
          acceleration: float = 0.0) -> TrackMotion:
    return TrackMotion(x, y, w, h, vx, vy, 2.0, velocity_std, acceleration,
                       5 if confirmed else 1, confirmed)


def plan(policy: AdaptivePolicy, *tracks: TrackMotion, **values) -> Decision:
    return policy.decide(observation(event=KEY_FRAME, since_key=0, tracks=tracks,
                                     frame_size=FRAME, **values))


# -- the plan, on constructed track states ----------------------------------------------
def test_two_converging_tracks_are_detected_as_they_touch_before_they_meet():
    policy = AdaptivePolicy(max_interval=30)
    left, right = track(100, 100, vx=3), track(220, 100, vx=-3)  # 80 px apart, 6 px/frame
    decision = plan(policy, left, right)
    assert decision.reason == "occlusion" and not decision.detect
    gap = decision.next_in

    def boxes(ahead: int) -> np.ndarray:
        return np.array([[100 + 3 * ahead, 100, 40, 80], [220 - 3 * ahead, 100, 40, 80]],
                        float)

    assert iou_matrix(boxes(gap - 1), boxes(gap - 1))[0, 1] < policy.limits.overlap_iou
    assert policy.limits.overlap_iou <= iou_matrix(boxes(gap), boxes(gap))[0, 1] < 0.2
    assert gap == 14  # contact (IoU 0.05) at 3.8 px of overlap: (80 + 3.8) / 6


def test_tracks_in_contact_are_detected_again_once_they_come_apart():
    policy = AdaptivePolicy(max_interval=30)
    decision = plan(policy, track(100, 100, vx=-2), track(130, 100, vx=2))
    # 10 px of overlap, parting at 4 px a frame: under IoU 0.05 (3.8 px) 2 frames on.
    assert (decision.reason, decision.next_in) == ("separation", 2)
    # Two people walking together stay in contact: nothing to wait for.
    assert plan(AdaptivePolicy(max_interval=8), track(100, 100, vx=2),
                track(130, 100, vx=2)) == Decision(False, "max_interval", 8)


def test_an_isolated_track_at_constant_speed_grows_the_interval_to_its_maximum():
    policy = AdaptivePolicy(max_interval=8)
    assert plan(policy, track(300, 200, vx=0.5, vy=0.2)) == Decision(False, "max_interval", 8)
    assert plan(policy) == Decision(False, "empty", 8)
    # Faster, it reaches a box width (MotionLimit 1) before that: 40 px at 8 px/frame.
    assert plan(policy, track(300, 200, vx=8)) == Decision(False, "motion", 5)


def test_the_plan_looks_at_most_its_horizon_ahead_however_long_the_longest_gap():
    still = track(300, 200, velocity_std=0.0)  # nothing will ever go wrong with it
    assert plan(AdaptivePolicy(max_interval=1_000_000), still) == \
        Decision(False, "horizon", PLAN_HORIZON)  # then it plans again from there
    assert plan(AdaptivePolicy(max_interval=PLAN_HORIZON), still) == \
        Decision(False, "max_interval", PLAN_HORIZON)


def test_a_track_heading_out_of_the_frame_is_detected_when_it_reaches_the_border():
    policy = AdaptivePolicy(max_interval=8)
    assert plan(policy, track(560, 200, vx=10)) == Decision(False, "border", 4)  # 600 -> 640
    assert plan(policy, track(600, 200)) == Decision(False, "max_interval", 8)  # standing there


def test_a_track_whose_motion_is_uncertain_is_detected_before_it_may_have_gone_astray():
    policy = AdaptivePolicy(max_interval=8, uncertainty_limit=0.5)
    # Speed known to 4 px a frame: 20 px (half of its 40 px width) off after 5 frames.
    assert plan(policy, track(300, 200, velocity_std=4.0)) == Decision(False, "uncertain", 5)
    assert plan(policy, track(300, 200, velocity_std=0.5)).reason == "max_interval"
    # Speeding up by 1.5 px a frame each frame: 0.75 k² reaches 20 px 6 frames on.
    assert plan(policy, track(300, 200, acceleration=1.5)) == Decision(False, "uncertain", 6)


def test_a_new_track_is_confirmed_by_a_detection_soon():
    policy = AdaptivePolicy(max_interval=8, confirm_interval=2)
    assert plan(policy, track(300, 200), track(100, 100, confirmed=False)) == \
        Decision(False, "new_track", 2)


def test_an_exhausted_budget_allows_no_detection_before_the_longest_gap():
    policy = AdaptivePolicy(max_interval=8, target_fps=20)
    costs = dict(detect_ms=100.0, track_ms=60.0)  # tracking alone exceeds 50 ms a frame
    assert policy.min_interval(observation(**costs)) == 8
    for since in range(1, 8):
        assert policy.decide(observation(since_key=since, alarm="track_lost", border_change=99.0,
                                         planned=1, **costs)) == Decision(False, "budget")
    assert policy.decide(observation(since_key=8, planned=8, plan_reason="budget",
                                     **costs)).detect
    assert plan(policy, track(100, 100, vx=3), track(160, 100, vx=-3), **costs) == \
        Decision(False, "budget", 8)  # they touch 4 frames on: too soon for the budget
    budgeted = AdaptivePolicy(max_interval=8, target_fps=20)
    assert budgeted.min_interval(observation(detect_ms=100.0, track_ms=10.0)) == 3


def test_arrival_follows_the_plan_and_the_signals_of_the_frame():
    policy = AdaptivePolicy(max_interval=8)
    assert policy.decide(observation(since_key=None)) == Decision(True, "first_frame")
    assert policy.decide(observation(since_key=2, planned=3, plan_reason="occlusion")) == \
        Decision(False, "planned")
    assert policy.decide(observation(since_key=3, planned=3, plan_reason="occlusion")) == \
        Decision(True, "occlusion")
    assert policy.decide(observation(since_key=2, planned=5, border_change=30.0)) == \
        Decision(True, "border_change")
    assert policy.decide(observation(since_key=2, planned=5, alarm="track_lost")) == \
        Decision(True, "track_lost", anchor=False)  # an extra detection: the plan stands
    assert policy.decide(observation(since_key=2)) == Decision(False, "no_plan")


# -- the buffer: plans first, then decisions in frame order -----------------------------
def scene(block_x: int | None = None) -> np.ndarray:
    """The static background, optionally with a bright 40x80 block at ``block_x``."""
    frame = BACKGROUND.copy()
    if block_x is not None:
        frame[80:160, max(block_x, 0):block_x + 40] = 255
    return frame


def scheduled(policy: AdaptivePolicy, frames: list[np.ndarray], tracks: list[TrackMotion],
              *, ahead: bool, lost_after: frozenset[int] = frozenset()
              ) -> list[tuple[int, bool, str]]:
    """Run ``frames`` through a buffer with a network thread (no detections) and this
    thread as the tracker, which reports ``tracks`` after every key frame, and a lost
    track after tracking each frame of ``lost_after``.  ``ahead``: the camera puts
    every frame before the tracker starts (else one frame at a time, after the tracker
    has taken the previous one).  Returns every decision on arrival or alarm."""
    buffer = DelayedRealTimeBuffer(len(frames) + 1, policy)

    def network() -> None:
        while (job := buffer.next_detection_job()) is not None:
            buffer.post_detections(job, [])

    worker = threading.Thread(target=network)
    worker.start()
    decided = []
    pending = list(enumerate(frames, start=1))

    def put_next() -> None:
        index, frame = pending.pop(0)
        buffer.put(index, index / 25, frame, thumbnail(frame))
        if not pending:
            buffer.finish()

    while pending and (ahead or not decided):
        put_next()
        if not ahead:
            break
    while (slot := buffer.next_frame()[0]) is not None:
        if slot.key:
            buffer.report_key_frame(slot, tracks, FRAME)
        decided += [(d["frame"], d["detect"], d["reason"]) for d in slot.decisions
                    if d["event"] in (ARRIVAL, TRACKER_ALARM)]
        buffer.release(slot)
        buffer.report_tracking(0.001, "normal",
                               "track_lost" if slot.index in lost_after else None)
        if pending:
            put_next()
    worker.join(5)
    return decided


@pytest.mark.parametrize("ahead", [True, False], ids=["camera-ahead", "camera-in-step"])
def test_decisions_follow_the_plans_whatever_the_timing(ahead):
    policy = AdaptivePolicy(max_interval=8, border_threshold=255)
    converging = [track(100, 100, vx=3), track(160, 100, vx=-3)]  # touch 4 frames on
    decided = scheduled(policy, [scene()] * 20, converging, ahead=ahead)
    keys = [frame for frame, detect, _ in decided if detect]
    assert keys == [1, 5, 9, 13, 17]
    assert [frame for frame, _, _ in decided] == list(range(1, 21))  # each once, in order
    assert {reason for _, detect, reason in decided if detect} == {"first_frame", "occlusion"}


def test_an_alarm_adds_a_detection_without_moving_the_plan_whatever_the_timing():
    policy = AdaptivePolicy(max_interval=8, border_threshold=255)
    converging = [track(100, 100, vx=3), track(160, 100, vx=-3)]  # plans 4 frames on
    runs = [scheduled(policy, [scene()] * 20, converging, ahead=ahead,
                      lost_after=frozenset({2})) for ahead in (True, False)]
    keys = [sorted({frame for frame, detect, _ in run if detect}) for run in runs]
    assert keys[0] == keys[1] == [1, 3, 5, 9, 13, 17]  # 3: the alarm; 5: frame 1's plan
    assert (3, True, "track_lost") in runs[0] and (3, True, "track_lost") in runs[1]


def test_a_static_scene_without_tracks_is_detected_every_longest_gap():
    decided = scheduled(AdaptivePolicy(max_interval=8), [scene()] * 20, [], ahead=True)
    assert [frame for frame, detect, _ in decided if detect] == [1, 9, 17]
    assert {reason for _, detect, reason in decided if detect} == {"first_frame", "empty"}


def test_an_object_entering_at_the_border_is_detected_on_its_first_frame():
    frames = [scene()] * 5 + [scene(block_x=0)]
    decided = scheduled(AdaptivePolicy(max_interval=30), frames, [], ahead=True)
    assert decided[5] == (6, True, "border_change")
    assert not any(detect for _, detect, _ in decided[1:5])


def test_buffer_turns_a_tracker_alarm_into_the_next_key_frame():
    buffer = DelayedRealTimeBuffer(16, AdaptivePolicy(30))
    for index in range(1, 6):
        buffer.put(index, 0.0, scene(), thumbnail(scene()))
    buffer.post_detections(buffer.next_detection_job(), [])
    first, _, _ = buffer.next_frame()
    buffer.report_key_frame(first, [track(300, 200)], FRAME)  # plan: 30 frames on
    second, _, _ = buffer.next_frame()
    assert (first.index, first.key, second.key) == (1, True, False)
    assert second.schedule_reason == "planned"
    buffer.report_tracking(0.01, "normal", "track_lost")  # lost while tracking frame 2
    job = buffer.next_detection_job()  # the network is handed frame 3 at once
    assert job.index == 3 and job.schedule_reason == "track_lost"
    assert [d["event"] for d in job.decisions] == [ARRIVAL, TRACKER_ALARM]


def test_network_stays_for_an_alarm_raised_after_the_stream_ended():
    """A key frame marked after end of stream (tracker alarm) still gets detected."""
    buffer = DelayedRealTimeBuffer(16, AdaptivePolicy(30))
    for index in range(1, 4):
        buffer.put(index, 0.0, scene(), thumbnail(scene()))
    buffer.finish()
    buffer.post_detections(buffer.next_detection_job(), [])
    jobs: list = []
    network = threading.Thread(target=lambda: jobs.append(buffer.next_detection_job()))
    network.start()
    first, _, _ = buffer.next_frame()
    buffer.report_key_frame(first, [track(300, 200)], FRAME)
    buffer.release(first)
    buffer.report_tracking(0.01, "normal", "track_lost")
    network.join(5)
    assert not network.is_alive() and jobs[0] is not None and jobs[0].index == 2


# -- end to end on real frames ------------------------------------------------------------
def test_pipeline_plans_from_real_tracks_and_the_run_replays(tmp_path, tud_campus,
                                                             yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Tracker.Scheduler": "adaptive"})
    writer = RunWriter(tmp_path)
    results: list[FrameResult] = []
    summary = Pipeline(config).run([results.append, writer.write_frame])
    writer.close(summary)
    assert_every_frame_once(results, summary, 71)
    keys = [r.index for r in results if r.source == "network"]
    gaps = np.diff(keys)
    assert keys[0] == 1 and gaps.max() <= config["Tracker.Adaptive.MaxInterval"]
    plans = [d for r in results for d in r.decisions if d["event"] == KEY_FRAME]
    assert len(plans) == len(keys)  # one plan per key frame, from its tracks
    assert any(p["tracks"] for p in plans) and {p["reason"] for p in plans} - {"max_interval"}
    logged = yaml.safe_load((tmp_path / "frames" / f"{keys[1]:06d}.yml").read_text())
    plan_record = next(d for d in logged["schedule"]["decisions"] if d["event"] == KEY_FRAME)
    assert plan_record["frame_size"] == [640, 480] and len(plan_record["tracks"][0]) == 11
    report = replay_run(tmp_path)
    assert report.mismatches == [] and report.decisions >= 71 + len(keys)


def test_input_side_is_the_largest_that_fits_the_budget():
    costs = {320: 8.0, 416: 14.0, 640: 35.0}
    assert choose_input_size((320, 416, 640), costs, 40.0, 416) == (640, "fits")
    assert choose_input_size((320, 416, 640), costs, 20.0, 416) == (416, "fits")
    assert choose_input_size((320, 416, 640), costs, 5.0, 416) == (320, "over_budget")
    assert choose_input_size((320, 416, 640), costs, None, 416) == (416, "no_budget")


def test_input_size_auto_records_replayable_choices(tmp_path, tud_campus, yolox_model):
    """Each key frame's input side is an ``input_size`` decision among the frame's
    decisions, with every input (sides, costs, period, track cost, gap) recorded, and
    it replays; a tampered record is caught."""
    config = make_config(tud_campus, yolox_model, **{
        "Network.InputSize": "auto", "Tracker.TargetFps": 30})
    writer = RunWriter(tmp_path)
    results: list[FrameResult] = []
    summary = Pipeline(config).run([results.append, writer.write_frame])
    writer.close(summary)
    chosen = [next(d for d in r.decisions if d["event"] == INPUT_SIZE)
              for r in results if r.source == "network"]
    assert len(chosen) == summary["detections_run"]
    assert {c["input_side"] for c in chosen} <= {320, 416, 640}
    assert all(c["sides"] == [320, 416, 640] and c["period_ms"] == 33.333 for c in chosen)
    assert [r.input_side for r in results if r.source == "network"] == \
        [c["input_side"] for c in chosen]
    report = replay_run(tmp_path)
    assert report.sizes == len(chosen) and report.mismatches == []
    tampered = {**chosen[0], "input_side": 123}
    frames = [{"frame": 1, "schedule": {"decisions": [tampered]}}]
    [(frame, recorded, replayed)] = replay(IntervalPolicy(1), frames)
    assert (frame, recorded.input_side, replayed.input_side) == (1, 123, chosen[0]["input_side"])


def test_the_input_side_budget_is_the_one_budget_model():
    """``input_size`` decides from the recorded frame period, tracking cost and gap:
    3 periods of 33.3 ms less 2 tracked frames of 5 ms leave 90 ms, within a live cap."""
    base = Observation(frame=9, event=INPUT_SIZE, since_key=3, network_busy=False,
                       backlog=0, regime="normal", detect_ms=None, track_ms=5.0,
                       sides=(320, 416, 640), side_ms=(10.0, 20.0, 60.0), own_side=416,
                       period_ms=33.333)
    assert input_budget_ms(base) == 89.999
    assert decide_input_side(base) == Decision(True, "fits", input_side=640)
    capped = replace(base, max_latency_ms=40.0)
    assert decide_input_side(capped) == Decision(True, "fits", input_side=416)
    assert decide_input_side(replace(base, period_ms=None)).input_side == 416  # no budget


def test_changing_the_input_side_between_detections_keeps_identities(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Network.InputSize": "auto",
                                                     "Network.Confidence": 0.3})
    ladder = build_detector(config)
    frames = [cv2.imread(str(p)) for p in sorted((tud_campus / "img1").glob("*.jpg"))[:40]]
    try:
        assert ladder.input_sizes == (320, 416, 640) and ladder.own_side == 416

        def identities(sides: list[int]) -> set[int]:
            mot = MultiObjectTracker(kind="MEDIANFLOW", iou_threshold=0.2,
                                     iou_buffer=0.5, high_score=0.65)
            seen: set[int] = set()
            for i, frame in enumerate(frames):
                objects = mot.update(frame, ladder.detect_at(frame, i + 1, sides[i // 4 % 2])) \
                    if i % 4 == 0 else mot.track(frame)
                seen |= {o.id for o in objects}
            return seen

        fixed = max(len(identities([320, 320])), len(identities([640, 640])))
        assert len(identities([320, 640])) <= fixed  # alternating sides adds no identity
        # Boxes come back in the frame's pixels at every side.
        small = ladder.detect_at(frames[0], 1, 320)
        large = [d for d in ladder.detect_at(frames[0], 1, 640) if d.score >= 0.65]
        overlap = iou_matrix(np.array([d.box for d in large]), np.array([d.box for d in small]))
        assert (overlap.max(axis=1) >= 0.5).mean() >= 0.8
    finally:
        ladder.close()
