"""The threaded pipeline on real frames: frame accounting, schedulers, regimes, threads."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from objecttracker.core.types import FrameResult
from objecttracker.network.base import Detector
from objecttracker.core.types import Detection
from objecttracker.pipeline.config import Config, load_config
from tests.faults import Fault, faulty_visual_factory
from objecttracker.pipeline.runner import Pipeline, build_detector, lookahead_horizon

STAGE_NAMES = {"camera", "network", "tracker"}
TUD_FRAMES = 71


def make_config(source: Path, model: Path, **overrides) -> Config:
    values = {"Source.Path": str(source), "Network.Model": str(model),
              "Logger.Status": False}
    values.update(overrides)
    return load_config(None).with_overrides(values)


class SlowedDetector(Detector):
    """The real detector, made slower on purpose to push the pipeline into the slow regime."""

    def __init__(self, inner: Detector, delay: float) -> None:
        self.inner, self.delay = inner, delay
        self.calls = 0

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        self.calls += 1
        time.sleep(self.delay)
        return self.inner.detect(frame, frame_index)

    def close(self) -> None:
        self.inner.close()


def run_collect(pipeline: Pipeline) -> tuple[list[FrameResult], dict]:
    results: list[FrameResult] = []
    summary = pipeline.run([results.append])
    return results, summary


def assert_every_frame_once(results: list[FrameResult], summary: dict, total: int) -> None:
    """The accounting invariant: each input frame exactly once, in order, drops marked."""
    assert [r.index for r in results] == list(range(1, total + 1))
    assert summary["frames_in"] == summary["frames_out"] == total
    dropped = [r for r in results if r.source == "dropped"]
    assert summary["frames_dropped"] == len(dropped)
    assert all(not r.objects and r.drop_reason for r in dropped)
    assert all(r.source in ("network", "tracker", "dropped") for r in results)
    assert summary["detections_run"] == sum(r.source == "network" for r in results) \
        + summary["detection_errors"]
    assert not [t for t in threading.enumerate() if t.name in STAGE_NAMES and t.is_alive()]


@pytest.mark.parametrize("scheduler,interval", [
    ("interval", 4), ("interval", 1), ("every_frame", 1), ("buffer", 1)])
def test_batch_run_accounts_for_every_frame(tud_campus, yolox_model, scheduler, interval):
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Scheduler": scheduler, "Tracker.Interval": interval})
    results, summary = run_collect(Pipeline(config))
    assert_every_frame_once(results, summary, TUD_FRAMES)
    assert summary["frames_dropped"] == 0  # batch over a file: every frame processed
    if scheduler == "interval":
        keys = [r.index for r in results if r.source == "network"]
        assert keys == list(range(1, TUD_FRAMES + 1, interval))
    if scheduler == "every_frame":
        assert summary["detections_run"] == TUD_FRAMES
    if scheduler == "buffer":
        assert results[0].source == "network"  # the thesis: frame 1 goes to the network
    assert any(r.objects for r in results)


def test_interval_run_is_deterministic(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Tracker.Interval": 3})
    first, _ = run_collect(Pipeline(config))
    second, _ = run_collect(Pipeline(config))
    assert [(r.source, [(o.id, o.box) for o in r.objects]) for r in first] == \
        [(r.source, [(o.id, o.box) for o in r.objects]) for r in second]


@pytest.mark.parametrize("scheduler", ["interval", "buffer", "every_frame"])
def test_slowed_detector_widens_the_interval_without_losing_frames(
        tud_campus, yolox_model, scheduler):
    """Live, a network slower than the camera: detections never queue behind each
    other (a due one waits for the network: ``network_busy``), and what the camera
    delivers meanwhile beyond the buffer is dropped, counted, every frame accounted for."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Scheduler": scheduler, "Tracker.Interval": 2,
        "Tracker.Regime.SamplePeriod": 0.1, "Source.BufferSize": 8})
    # 0.5 s per detection: the tracker waits that long at a key frame, while the 25 fps
    # camera delivers 12 frames into a buffer of 8 (at 0.3 s, 7.5 frames, drops depended
    # on the timing).
    detector = SlowedDetector(build_detector(config), delay=0.5)
    pipeline = Pipeline(config, realtime=True, detector=detector)
    assert pipeline.regime_enabled and pipeline.live
    results, summary = run_collect(pipeline)
    assert_every_frame_once(results, summary, TUD_FRAMES)
    assert summary["frames_dropped"] > 0
    reasons = {r.drop_reason for r in results if r.source == "dropped"}
    assert reasons <= {"slow_regime", "buffer_full"} and "buffer_full" in reasons
    decided = [d for r in results for d in r.decisions]
    assert any(d["reason"] == "network_busy" and d.get("network_busy") for d in decided)
    # At most one detection in flight: no decision chose a frame while one was queued.
    assert not any(d["detect"] and d.get("network_busy") for d in decided
                   if d["event"] == "arrival" and d.get("since_key") is not None)


def test_slow_tracking_enters_the_slow_regime_and_drops_frames(tud_campus, yolox_model):
    """Tracking alone slower than the camera: the slow regime drops non-key frames
    while newer ones wait (``slow_regime``); key frames are never dropped."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Interval": 4, "Tracker.Type": "MOSSE", "Tracker.Regime.SamplePeriod": 0.1,
        "Tracker.Regime.FpsBuffer": 2, "Tracker.Regime.SlowCount": 1,
        "Source.BufferSize": 64})
    slow = Fault("slow", probability=1.0, seconds=0.03)  # per visual tracker update
    pipeline = Pipeline(config, realtime=True, visual_factory=faulty_visual_factory(slow))
    results, summary = run_collect(pipeline)
    assert_every_frame_once(results, summary, TUD_FRAMES)
    dropped = [r for r in results if r.source == "dropped"]
    assert any(r.regime == "slow" for r in results)
    assert any(r.drop_reason == "slow_regime" for r in dropped)
    assert not any(r.schedule and any(d["detect"] for d in r.decisions) for r in dropped
                   if r.drop_reason == "slow_regime")


def test_fast_regime_spends_spare_capacity_on_detections(tud_campus, yolox_model):
    """Live with a network that keeps up: once fast, every frame the network is free
    for is detected (``spare_capacity``), and no frame waits behind another."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Type": "MOSSE", "Tracker.Interval": 8, "Source.Fps": 5.0,
        "Source.MaxFrames": 30, "Tracker.Regime.SamplePeriod": 0.1,
        "Tracker.Regime.FpsBuffer": 1, "Tracker.Regime.SlowFps": 0.5,
        "Tracker.Regime.FastFps": 1, "Live.MaxLatency": 1000})
    results, summary = run_collect(Pipeline(config, realtime=True))
    assert_every_frame_once(results, summary, 30)
    assert summary["frames_dropped"] == 0
    fast = [r for r in results if r.regime == "fast"]
    assert len(fast) > 20
    # Once the regime is fast (seen by the frame after), every frame is a key frame.
    later = results[results.index(fast[0]) + 1:]
    assert all(r.source == "network" for r in later)
    assert "spare_capacity" in {r.schedule for r in later}
    assert all(r.buffer_len == 0 for r in later)


def test_batch_runs_keep_the_configured_schedule(tud_campus, yolox_model):
    """Latency-first is for live runs only: a batch run detects exactly every N-th frame."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Regime.Enabled": True, "Tracker.Regime.FastFps": 1,
        "Tracker.Regime.SlowFps": 0.5})
    results, summary = run_collect(Pipeline(config))
    assert [r.index for r in results if r.source == "network"] == list(range(1, 72, 4))


def test_regime_can_be_enabled_for_batch_runs(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Tracker.Regime.Enabled": True})
    assert Pipeline(config).regime_enabled
    config = make_config(tud_campus, yolox_model)
    assert not Pipeline(config).regime_enabled


def test_max_frames_stops_early(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Source.MaxFrames": 10})
    results, summary = run_collect(Pipeline(config))
    assert_every_frame_once(results, summary, 10)


def test_detector_error_on_a_frame_is_logged_and_tracking_continues(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Tracker.Interval": 4})

    class FailsOnSecondCall(SlowedDetector):
        def detect(self, frame, frame_index=None):
            if self.calls == 1:
                self.calls += 1
                raise RuntimeError("injected failure")
            return super().detect(frame, frame_index)

    pipeline = Pipeline(config, detector=FailsOnSecondCall(build_detector(config), 0.0))
    results, summary = run_collect(pipeline)
    assert_every_frame_once(results, summary, TUD_FRAMES)
    failed = results[4]  # frame 5, the second key frame
    assert failed.source == "tracker" and "injected failure" in failed.error
    assert summary["detection_errors"] == 1
    assert failed.objects  # tracked on from frame 1's detections


def test_consumer_interrupt_stops_every_thread(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Tracker.Scheduler": "every_frame"})
    pipeline = Pipeline(config)
    seen: list[int] = []

    def interrupt_at_five(result: FrameResult) -> None:
        seen.append(result.index)
        if result.index == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        pipeline.run([interrupt_at_five])
    assert seen == [1, 2, 3, 4, 5]
    assert pipeline.summary()["end_reason"] == "interrupted"
    assert not [t for t in threading.enumerate() if t.name in STAGE_NAMES and t.is_alive()]


def test_track_ids_persist_across_detections(tud_campus, yolox_model):
    """IDs continue through tracked frames and across the next detection."""
    config = make_config(tud_campus, yolox_model, **{"Tracker.Interval": 4})
    results, _ = run_collect(Pipeline(config))
    ids_on = {r.index: {o.id for o in r.objects} for r in results}
    # Most identities seen at the first detection are still there after the second.
    assert len(ids_on[1] & ids_on[5]) >= len(ids_on[1]) // 2
    # Tracked frames carry the identities of the key frame before them.
    assert ids_on[2] <= ids_on[1] and ids_on[4] <= ids_on[1]


def test_detection_can_be_paused_and_requested(tud_campus, yolox_model):
    """GUI controls: detection off -> tracking only; Run now -> exactly one detection."""
    config = make_config(tud_campus, yolox_model, **{"Tracker.Interval": 4})
    pipeline = Pipeline(config)
    pipeline.set_detection_enabled(False)
    results: list[FrameResult] = []

    def run_now_at_frame_10(result: FrameResult) -> None:
        results.append(result)
        if result.index == 10:
            pipeline.request_detection()

    summary = pipeline.run([run_now_at_frame_10])
    assert_every_frame_once(results, summary, TUD_FRAMES)
    keys = [r.index for r in results if r.source == "network"]
    assert len(keys) == 1 and keys[0] > 10
    assert not any(r.objects for r in results[:keys[0] - 1])  # nothing before the detection
    assert results[keys[0]].objects  # the next tracker frame carries its boxes


def test_headless_results_release_their_images(tud_campus, yolox_model):
    """Only display sinks keep frames: a headless run's results hold no image, so the
    frames in memory are the buffer's (docs/architecture.md, memory bound)."""
    config = make_config(tud_campus, yolox_model, **{"Source.MaxFrames": 12})
    results, _ = run_collect(Pipeline(config))
    assert all(r.image is None for r in results)
    shown, _ = run_collect(Pipeline(config, keep_images=True))
    assert all(r.image is not None and r.image.shape == (480, 640, 3) for r in shown)


def test_lookahead_horizon_is_capped_at_the_buffer_size(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Interval": 100000, "Tracker.MaxAge": 100000, "Source.BufferSize": 16})
    assert lookahead_horizon(config) == 16
    results, summary = run_collect(Pipeline(config))
    assert_every_frame_once(results, summary, TUD_FRAMES)
    assert summary["detections_run"] == 1
