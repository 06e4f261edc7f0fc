"""Scheduling policies: their rules as pure functions, and replay of recorded real runs.

The replay tests run the real pipeline on TUD-Campus with each policy, in batch and
``--realtime`` runs, write the frame files, and then feed every recorded observation
to a fresh policy built from the run's ``summary.yml`` — no frames, threads or clock
in the replay — which must reproduce every decision.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
import yaml

from objecttracker.core.errors import UserError
from objecttracker.logger.writers import RunWriter
from objecttracker.pipeline.policies import (ARRIVAL, KEY_FRAME, NETWORK_FREE, AdaptivePolicy,
                                             Decision, IntervalPolicy, LatencyFirstPolicy,
                                             NetworkFreePolicy, Observation)
from objecttracker.pipeline.replay import load_frames, replay_run
from objecttracker.pipeline.runner import Pipeline
from objecttracker.tracker.multi import TrackMotion
from tests.test_pipeline import assert_every_frame_once, make_config

TUD_FRAMES = 40


def observation(**values) -> Observation:
    defaults = dict(frame=10, event=ARRIVAL, since_key=2, network_busy=False, backlog=1,
                    regime="normal", detect_ms=15.0, track_ms=4.0)
    return Observation(**{**defaults, **values})


def test_interval_detects_every_nth_frame_from_the_last_key():
    policy = IntervalPolicy(4)
    assert policy.decide(observation(since_key=None)) == Decision(True, "interval")
    assert [policy.decide(observation(since_key=k)).detect for k in range(1, 6)] == \
        [False, False, False, True, True]


def test_gui_commands_come_before_any_rule():
    for policy in (IntervalPolicy(4), NetworkFreePolicy(), AdaptivePolicy(8)):
        assert policy.decide(observation(requested=True, paused=True)) == \
            Decision(True, "requested")
        assert policy.decide(observation(since_key=100, paused=True)) == \
            Decision(False, "paused")


def test_thesis_rule_takes_a_frame_only_when_the_network_is_free():
    policy = NetworkFreePolicy()
    assert policy.decide(observation(network_busy=True)) == Decision(False, "network_busy")
    assert policy.decide(observation(event=NETWORK_FREE)) == Decision(True, "network_free")


def test_latency_first_spends_spare_capacity_on_detections():
    policy = LatencyFirstPolicy(IntervalPolicy(4), max_latency_ms=50, frame_period_ms=40)
    assert policy.decide(observation(regime="fast")) == Decision(True, "spare_capacity")
    # Not in the normal or slow regime, not while the network works, and not when one
    # detection and one tracked frame exceed the budget or a detection the frame period.
    assert policy.decide(observation(regime="normal")) == Decision(False, "between_detections")
    assert policy.decide(observation(regime="slow")).detect is False
    assert policy.decide(observation(regime="fast", network_busy=True)).detect is False
    assert policy.decide(observation(regime="fast", detect_ms=48.0)).detect is False
    assert LatencyFirstPolicy(IntervalPolicy(4), 500, 40).decide(
        observation(regime="fast", detect_ms=45.0)).detect is False
    assert policy.decide(observation(regime="fast", detect_ms=None)).detect is False


def test_a_budget_that_holds_the_whole_look_ahead_is_spent_on_it_not_on_detections():
    """12 held frames at 40 ms: the look-ahead wants 13 periods and a detection (520 +
    30 ms).  Below that the spare capacity buys detections; from it on the live run
    detects as the configuration does offline (every 4th frame), and without a
    look-ahead (0 frames) or a known frame period there is nothing to hold."""
    fast = observation(regime="fast", detect_ms=30.0, track_ms=5.0)
    for budget, frames, period, detect in [(549, 12, 40, True), (550, 12, 40, False),
                                           (5000, 12, 40, False), (5000, 0, 40, True),
                                           (5000, 12, None, True)]:
        policy = LatencyFirstPolicy(IntervalPolicy(4), budget, period, frames)
        assert policy.decide(fast).detect is detect, (budget, frames, period)
    assert LatencyFirstPolicy(IntervalPolicy(4), 550, 40, 12).decide(
        replace(fast, since_key=4)) == Decision(True, "interval")


def test_latency_first_defers_a_due_detection_while_the_network_is_busy():
    policy = LatencyFirstPolicy(IntervalPolicy(4), max_latency_ms=50, frame_period_ms=33)
    assert policy.decide(observation(since_key=4, network_busy=True)) == \
        Decision(False, "network_busy")
    assert policy.decide(observation(since_key=5)) == Decision(True, "interval")
    assert policy.decide(observation(since_key=None, network_busy=True)).detect is True


def test_observation_survives_its_frame_file_record():
    obs = observation(alarm="track_lost", border_change=3.25, paused=True, planned=4,
                      plan_reason="occlusion")
    assert Observation.from_record({**obs.as_record(), "detect": True, "reason": "x"}) == obs
    plan = observation(event=KEY_FRAME, frame_size=(640, 480),
                       tracks=(TrackMotion(10.5, 20.0, 30.0, 60.0, 1.25, -0.5, 3.0, 0.75, 0.1, 3, True),))
    record = yaml.safe_load(yaml.safe_dump({**plan.as_record(), "next_in": 3}))
    assert Observation.from_record(record) == plan


def test_an_alarm_detection_does_not_anchor_and_says_so_in_its_record():
    policy = AdaptivePolicy(8)
    alarm = policy.decide(observation(alarm="track_lost", planned=6))
    planned = policy.decide(observation(since_key=6, planned=6, plan_reason="motion"))
    assert alarm == Decision(True, "track_lost", anchor=False)
    assert planned == Decision(True, "motion") and planned.anchor
    for decision in (alarm, planned, Decision(False, "occlusion", 3)):
        record = yaml.safe_load(yaml.safe_dump({**observation().as_record(),
                                                **decision.as_record()}))
        assert Decision.from_record(record) == decision


SCHEDULES = [
    ("interval", {}), ("every_frame", {}), ("buffer", {}),
    ("adaptive", {"Tracker.Adaptive.MaxInterval": 6}),
    ("adaptive", {"Tracker.TargetFps": 40, "Tracker.Type": "MOSSE"}),
]


@pytest.mark.parametrize("realtime", [False, True], ids=["batch", "realtime"])
@pytest.mark.parametrize("scheduler,extra", SCHEDULES,
                         ids=[f"{s}{'-' + '-'.join(map(str, e.values())) if e else ''}"
                              for s, e in SCHEDULES])
def test_replay_reproduces_every_recorded_decision(tmp_path, tud_campus, yolox_model,
                                                   scheduler, extra, realtime):
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Scheduler": scheduler, "Source.MaxFrames": TUD_FRAMES,
        "Tracker.Regime.SamplePeriod": 0.1, **extra})
    writer = RunWriter(tmp_path)
    results = []
    summary = Pipeline(config, realtime=realtime).run([writer.write_frame, results.append])
    writer.close(summary)
    assert_every_frame_once(results, summary, TUD_FRAMES)
    frames = load_frames(tmp_path)
    recorded = [d for f in frames for d in f["schedule"]["decisions"]]
    # Every frame was decided about at least once, and the key frames are the
    # frames some decision chose.
    assert {d["frame"] for d in recorded} == set(range(1, TUD_FRAMES + 1))
    chosen = {d["frame"] for d in recorded if d["detect"]}
    assert chosen == {f["frame"] for f in frames if f["source"] == "network"}
    report = replay_run(tmp_path)
    assert report.decisions == len(recorded) and report.mismatches == []


def test_replay_tells_a_different_policy_apart(tmp_path, tud_campus, yolox_model):
    """The replay can fail: the same observations under another interval disagree."""
    config = make_config(tud_campus, yolox_model, **{"Source.MaxFrames": 20})
    writer = RunWriter(tmp_path)
    writer.close(Pipeline(config).run([writer.write_frame]))
    assert replay_run(tmp_path).mismatches == []
    changed = replay_run(tmp_path, {"Tracker.Interval": 3}).mismatches
    assert [frame for frame, _, _ in changed] == [4, 8, 12, 16, 20]  # since_key 3


@pytest.mark.parametrize("max_latency, other", [(0, 320), (320, 5000)])
def test_the_dial_s_look_ahead_releases_are_recorded_and_replay(tmp_path, tud_campus,
                                                                yolox_model, max_latency,
                                                                other):
    """``Live.MaxLatency`` is the dial: every frame the look-ahead held says in its frame
    file why it left and how old it was then, and the replay derives each release's
    due-ness again from that age, the setting and the frame period.

    At 0 ms every held frame leaves ``due`` before any later detection reaches it; at
    320 ms (8 frame periods at 25 FPS: a 4-frame interval and its detection fit) frames
    wait for the detection that corrects them (and then for the recovery frames, until
    due).  The same record replayed under another setting (320 ms: the early releases
    of 0 would not have been due; 5 s: those at 280 ms neither) disagrees, so the
    replay can fail."""
    config = make_config(tud_campus, yolox_model, **{"Live.MaxLatency": max_latency})
    writer = RunWriter(tmp_path)
    summary = Pipeline(config, realtime=True).run([writer.write_frame])
    writer.close(summary)
    frames = load_frames(tmp_path)
    left = [f["lookahead"]["left"] for f in frames if "lookahead" in f]
    assert len(left) >= TUD_FRAMES - 1  # all but the frames before the first detection
    assert all(f["lookahead"]["age_ms"] >= 0 for f in frames if "age_ms" in f.get("lookahead", {}))
    corrected = [f["lookahead"]["corrected"] for f in frames if "lookahead" in f]
    if max_latency == 0:
        assert set(left) <= {"due", "flushed"} and not any(corrected[:-1])
    else:
        assert sum(corrected) > len(corrected) / 2
    report = replay_run(tmp_path)
    assert report.releases == sum(1 for x in left if x != "flushed") > 0
    assert report.release_mismatches == []
    assert replay_run(tmp_path, {"Live.MaxLatency": other}).release_mismatches


def test_replay_refuses_a_run_that_did_not_finish(tmp_path, tud_campus, yolox_model):
    """A writer abandoned mid-run leaves the incomplete marker: nothing to replay."""
    config = make_config(tud_campus, yolox_model, **{"Source.MaxFrames": 5})
    writer = RunWriter(tmp_path)
    Pipeline(config).run([writer.write_frame])
    writer.abandon()
    with pytest.raises(UserError, match="did not finish"):
        replay_run(tmp_path)
