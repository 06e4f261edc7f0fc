"""The adaptive detection scheduler: its rules on constructed cases, and in the pipeline."""

from __future__ import annotations

import threading

import cv2
import numpy as np
import yaml

from objecttracker.logger.writers import RunWriter
from objecttracker.core.types import FrameResult
from objecttracker.pipeline.buffer import DelayedRealTimeBuffer
from objecttracker.pipeline.policies import ARRIVAL, TRACKER_ALARM, AdaptivePolicy, Decision, thumbnail
from objecttracker.pipeline.runner import Pipeline
from tests.test_pipeline import assert_every_frame_once, make_config
from tests.test_policies import observation

RNG = np.random.default_rng(7)
BACKGROUND = RNG.integers(60, 200, (240, 320, 3), dtype=np.uint8)


def scene(block_x: int | None = None) -> np.ndarray:
    """The static background, optionally with a bright 40x80 block at ``block_x``."""
    frame = BACKGROUND.copy()
    if block_x is not None:
        frame[80:160, max(block_x, 0):block_x + 40] = 255
    return frame


def decisions(policy: AdaptivePolicy, frames: list[np.ndarray]) -> list[tuple[bool, str]]:
    """The buffer's arrival decisions for ``frames`` (key frames detected at once)."""
    buffer = DelayedRealTimeBuffer(len(frames) + 1, policy)
    for index, frame in enumerate(frames, start=1):
        buffer.put(index, index / 25, frame, thumbnail(frame))
    buffer.finish()

    def network() -> None:
        while (job := buffer.next_detection_job()) is not None:
            buffer.post_detections(job, [])

    worker = threading.Thread(target=network)
    worker.start()
    slots = []
    while (slot := buffer.next_frame()[0]) is not None:
        slots.append((slot.key, slot.schedule_reason))
        buffer.release(slot)
    worker.join(5)
    return slots


def test_static_scene_grows_the_interval_to_the_maximum():
    made = decisions(AdaptivePolicy(max_interval=8), [scene()] * 20)
    assert [i for i, (detect, _) in enumerate(made, 1) if detect] == [1, 9, 17]
    assert made[0][1] == "first_frame" and made[8][1] == "max_interval"
    assert {reason for detect, reason in made if not detect} == {"static"}


def test_object_entering_at_the_border_triggers_a_detection_on_that_frame():
    frames = [scene()] * 5 + [scene(block_x=0)]
    made = decisions(AdaptivePolicy(max_interval=30), frames)
    assert made[5] == (True, "border_change")
    assert not any(detect for detect, _ in made[1:5])


def test_change_in_the_middle_is_a_scene_change_not_a_border_change():
    frames = [scene()] * 3 + [scene(block_x=140)]
    made = decisions(AdaptivePolicy(max_interval=30, change_threshold=2.0), frames)
    assert made[3] == (True, "scene_change")


def test_a_lost_track_asks_for_a_detection_on_the_next_frame():
    policy = AdaptivePolicy(max_interval=30)
    assert policy.decide(observation(alarm="track_lost", detect_ms=None)) == \
        Decision(True, "track_lost")
    assert policy.decide(observation(change=0.5, border_change=0.5)) == Decision(False, "static")


def test_budget_spaces_detections_by_measured_costs():
    policy = AdaptivePolicy(max_interval=8, target_fps=20)
    costs = observation(detect_ms=100.0, track_ms=10.0)
    assert policy.min_interval(costs) == 3  # ceil((0.1 - 0.01) / (0.05 - 0.01)) = ceil(2.25)
    assert policy.decide(observation(since_key=2, detect_ms=100.0, track_ms=10.0,
                                     border_change=50.0)) == Decision(False, "budget")
    assert policy.min_interval(observation(detect_ms=100.0, track_ms=200.0)) == 8


def test_buffer_turns_a_tracker_alarm_into_the_next_key_frame():
    buffer = DelayedRealTimeBuffer(16, AdaptivePolicy(30))
    for index in range(1, 6):
        buffer.put(index, 0.0, scene(), thumbnail(scene()))
    buffer.post_detections(buffer.next_detection_job(), [])
    first, _, _ = buffer.next_frame()
    second, _, _ = buffer.next_frame()
    assert (first.index, first.key, second.key) == (1, True, False)
    buffer.report_tracking(0.01, "normal", "track_lost")  # lost while tracking frame 2
    job = buffer.next_detection_job()  # the network is handed frame 3 at once
    assert job.index == 3 and job.schedule_reason == "track_lost"
    assert [d["event"] for d in job.decisions] == [ARRIVAL, TRACKER_ALARM]


def test_pipeline_logs_every_decision(tmp_path, yolox_model):
    """A static scene into which an object walks from the left border, end to end."""
    folder = tmp_path / "frames"
    folder.mkdir()
    for index in range(1, 41):
        block = None if index < 25 else 6 * (index - 25)  # steps in at the left border
        cv2.imwrite(str(folder / f"{index:06d}.png"), scene(block))
    config = make_config(folder, yolox_model, **{"Tracker.Scheduler": "adaptive",
                                                 "Tracker.Adaptive.MaxInterval": 10})
    writer = RunWriter(tmp_path / "out")
    results: list[FrameResult] = []
    summary = Pipeline(config).run([results.append, writer.write_frame])
    writer.close(summary)
    assert_every_frame_once(results, summary, 40)
    keys = {r.index: r.schedule for r in results if r.source == "network"}
    assert keys[1] == "first_frame" and keys[11] == "max_interval" and keys[21] == "max_interval"
    assert 25 in keys and keys[25] == "border_change"  # the block's first frame
    logged = yaml.safe_load((tmp_path / "out" / "frames" / "000012.yml").read_text())
    assert (logged["schedule"]["detect"], logged["schedule"]["reason"]) == (False, "static")
    decision = logged["schedule"]["decisions"][0]
    assert decision["event"] == ARRIVAL and decision["since_key"] == 1
    assert decision["change"] < config["Tracker.Adaptive.ChangeThreshold"]
    assert all(r.schedule for r in results)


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
    buffer.release(first)
    buffer.report_tracking(0.01, "normal", "track_lost")
    network.join(5)
    assert not network.is_alive() and jobs[0] is not None and jobs[0].index == 2
