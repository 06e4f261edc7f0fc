"""The threaded pipeline on real frames: frame accounting, schedulers, regimes, threads."""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from objecttracker.camera.sources import FrameSource, open_source
from objecttracker.core.types import FrameResult
from objecttracker.network.base import Detector
from objecttracker.core.types import Detection
from objecttracker.pipeline.config import Config, load_config
from tests.faults import Fault, faulty_visual_factory
from objecttracker.tracker.single import VisualTracker, create_visual_tracker
from objecttracker.pipeline.runner import Pipeline, build_detector, lookahead_horizon
from objecttracker.pipeline.schedulers import scheduler_names
from tests.conftest import sparse_schedulers

STAGE_NAMES = {"camera", "network", "network-2", "tracker"}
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


#: Longest a test's gate waits for the event it is ordered after; reached only when the
#: order is broken (the test then fails on ``timed_out``), never in a passing run.
GATE_LIMIT = 30.0


class OrderedSource(FrameSource):
    """TUD-Campus (its first ``frames`` frames) as a *live* source whose arrivals are
    ordered by events, not by a clock.

    ``lockstep``: frame *i* is read only once the result of frame *i - 1* has reached
    the sink (:meth:`result` is that sink), so every frame arrives with the network
    free and nothing in the buffer.  ``all_read`` is set when the camera asks for the
    frame after the last, i.e. once every frame is in the buffer.  ``fps`` is the rate
    the source claims (the live frame period the policies budget against).
    """

    def __init__(self, folder: Path, frames: int, *, fps: float, live: bool,
                 lockstep: bool = False) -> None:
        self.inner = open_source(folder)
        self.info = dataclasses.replace(self.inner.info, fps=fps, is_live=live,
                                        frame_count=frames)
        self.frames, self.lockstep = frames, lockstep
        self.read_count = 0
        self.all_read = threading.Event()
        self.timed_out = False
        self._emitted = 0
        self._cond = threading.Condition()
        self.results: list[FrameResult] = []

    def read(self) -> np.ndarray | None:
        if self.read_count >= self.frames:
            self.all_read.set()
            return None
        if self.lockstep:
            with self._cond:
                if not self._cond.wait_for(lambda: self._emitted >= self.read_count,
                                           GATE_LIMIT):
                    self.timed_out = True
        self.read_count += 1
        return self.inner.read()

    def result(self, result: FrameResult) -> None:
        self.results.append(result)
        with self._cond:
            self._emitted += 1
            self._cond.notify_all()

    def close(self) -> None:
        self.inner.close()


class GatedDetector(Detector):
    """The real detector; its first call on a frame waits until ``gate`` is set."""

    def __init__(self, inner: Detector, gate: threading.Event) -> None:
        self.inner, self.gate = inner, gate
        self.timed_out = False
        self._waited = False

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        if frame_index and not self._waited:
            self._waited = True
            self.timed_out = not self.gate.wait(GATE_LIMIT)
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


def test_every_frame_on_two_network_threads_gives_one_thread_s_results(tud_campus, yolox_model):
    """Two network threads detect frames side by side (both seen running), and the
    output is the same, frame for frame, as with one: the tracker takes the detections
    in frame order whichever thread finished first."""
    base = make_config(tud_campus, yolox_model, **{"Tracker.Scheduler": "every_frame"})
    runs = {}
    for workers in (1, 2):
        seen: set[str] = set()
        results: list[FrameResult] = []

        def sink(result: FrameResult) -> None:
            results.append(result)
            seen.update(t.name for t in threading.enumerate())

        summary = Pipeline(base.with_overrides({"Network.Workers": workers})).run([sink])
        assert_every_frame_once(results, summary, TUD_FRAMES)
        assert summary["network_workers"] == workers
        assert summary["detections_run"] == TUD_FRAMES
        assert ("network-2" in seen) is (workers == 2)
        runs[workers] = [(r.source, [(o.id, o.box) for o in r.objects]) for r in results]
    assert runs[1] == runs[2]


def test_auto_network_workers_only_where_throughput_is_all() -> None:
    from objecttracker.pipeline.runner import (MAX_AUTO_WORKERS, inference_threads,
                                               network_workers, usable_cores)

    every = load_config(None).with_overrides({"Tracker.Scheduler": "every_frame"})
    many = max(1, min(usable_cores(), MAX_AUTO_WORKERS))
    assert network_workers(every, live=False) == many
    assert inference_threads(every, many) == (max(1, usable_cores() // many) if many > 1 else 0)
    assert network_workers(every, live=True) == 1  # live: each detection soon
    assert network_workers(every.with_overrides({"Network.InputSize": "auto"}), live=False) == 1
    for scheduler in sparse_schedulers():
        sparse = every.with_overrides({"Tracker.Scheduler": scheduler})
        assert network_workers(sparse, live=False) == 1
    assert network_workers(every.with_overrides({"Network.Workers": 3}), live=True) == 3


def test_interval_run_is_deterministic(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Tracker.Interval": 3})
    first, _ = run_collect(Pipeline(config))
    second, _ = run_collect(Pipeline(config))
    assert [(r.source, [(o.id, o.box) for o in r.objects]) for r in first] == \
        [(r.source, [(o.id, o.box) for o in r.objects]) for r in second]


@pytest.mark.parametrize("scheduler", [n for n in scheduler_names() if n != "adaptive"])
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


def test_slow_regime_drops_waiting_frames_but_never_key_frames(tud_campus, yolox_model):
    """In the slow regime the tracker drops each non-key frame that has newer frames
    waiting behind it (``slow_regime``); key frames are always processed, and a frame
    with nothing behind it is tracked.

    No clock decides the outcome.  The first detection is held until every one of the
    20 frames is in the buffer (a batch run with a 32-frame buffer, regime on), so
    from frame 2 on every frame but the last has frames waiting.  Every tracked frame
    costs at least 2 ms (a 2 ms sleep per visual update), so the measured capacity
    is at most 500 FPS, below ``SlowFps`` 5000: one sample (after frame 2, sample
    period 1 us) makes the regime slow.  Catches dropping key frames, dropping with
    nothing waiting, or never dropping in the slow regime."""
    frames = 20
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Interval": 4, "Tracker.Regime.Enabled": True,
        "Tracker.Regime.SamplePeriod": 1e-6, "Tracker.Regime.FpsBuffer": 1,
        "Tracker.Regime.SlowCount": 1, "Tracker.Regime.SlowFps": 5000,
        "Tracker.Regime.FastFps": 10000, "Source.BufferSize": 32})
    source = OrderedSource(tud_campus, frames, fps=25.0, live=False)
    detector = GatedDetector(build_detector(config), source.all_read)
    slow = Fault("slow", probability=1.0, seconds=0.002)  # per visual tracker update
    pipeline = Pipeline(config, source=source, detector=detector,
                        visual_factory=faulty_visual_factory(slow))
    assert not pipeline.live
    results, summary = run_collect(pipeline)
    assert not detector.timed_out
    assert_every_frame_once(results, summary, frames)
    keys = list(range(1, frames + 1, 4))  # 1, 5, 9, 13, 17: a batch run's schedule
    expected = {1: "network", 2: "tracker", frames: "tracker"}
    for r in results[2:-1]:
        expected[r.index] = "network" if r.index in keys else "dropped"
    assert [(r.index, r.source) for r in results] == sorted(expected.items())
    assert [r.regime for r in results[:2]] == ["normal", "normal"]
    assert all(r.regime == "slow" for r in results[2:])
    dropped = [r for r in results if r.source == "dropped"]
    assert len(dropped) == 13 and {r.drop_reason for r in dropped} == {"slow_regime"}
    assert all(r.buffer_len > 0 for r in dropped) and results[-1].buffer_len == 0


def test_fast_regime_spends_spare_capacity_on_detections(tud_campus, yolox_model):
    """Live with a network that keeps up: once fast, every frame the network is free
    for is detected (``spare_capacity``), and no frame waits behind another.

    No clock decides the outcome: the live source delivers each frame only once the
    previous result is out (the network is free at every arrival), and the budgets
    are too wide to miss: the thresholds are ``auto``, relative to the source's
    0.1 FPS (fast above 0.125 FPS: a frame busy for less than 8 s), a 10 s frame
    period and ``Live.MaxLatency`` 60 s.  The regime is fast after the
    first sample (frame 2; sample period 1 us), so frame 1 is the first detection,
    frame 2 is tracked and frames 3 to 30 are all detected.  Catches a fast regime
    that does not detect frames the network is free for, or detects outside it."""
    frames = 30
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Type": "MOSSE", "Tracker.Interval": 8, "Tracker.Lookahead": False,
        "Tracker.Regime.SamplePeriod": 1e-6, "Tracker.Regime.FpsBuffer": 1,
        "Tracker.Regime.SlowFps": "auto", "Tracker.Regime.FastFps": "auto",
        "Live.MaxLatency": 60_000})
    source = OrderedSource(tud_campus, frames, fps=0.1, live=True, lockstep=True)
    pipeline = Pipeline(config, source=source)
    assert pipeline.live and pipeline.regime_enabled
    summary = pipeline.run([source.result])
    assert summary["regime_fps"] == [0.1, 0.125]
    results = source.results
    assert not source.timed_out
    assert_every_frame_once(results, summary, frames)
    assert [r.source for r in results] == ["network", "tracker"] + ["network"] * (frames - 2)
    assert [r.regime for r in results] == ["normal"] * 2 + ["fast"] * (frames - 2)
    assert results[1].schedule == "between_detections"
    assert {r.schedule for r in results[2:]} == {"spare_capacity"}
    assert all(r.buffer_len == 0 for r in results)


#: Regime settings that make any run fast at its first FPS sample (after frame 2): a
#: capacity above 0.01 FPS is a frame busy for less than 100 s.
FAST_AT_ONCE = {"Tracker.Regime.SamplePeriod": 1e-6, "Tracker.Regime.FpsBuffer": 1,
                "Tracker.Regime.SlowFps": 0.005, "Tracker.Regime.FastFps": 0.01}


def test_batch_runs_keep_the_configured_schedule(tud_campus, yolox_model):
    """Latency-first is for live runs only: a batch run detects exactly every N-th
    frame, even in the fast regime (which it is in from frame 3)."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Regime.Enabled": True, **FAST_AT_ONCE})
    results, summary = run_collect(Pipeline(config))
    assert [r.regime for r in results] == ["normal"] * 2 + ["fast"] * (TUD_FRAMES - 2)
    assert [r.index for r in results if r.source == "network"] == list(range(1, 72, 4))


@pytest.mark.parametrize("enabled, realtime, controlled", [
    ("auto", False, False), (True, False, True), ("auto", True, True), (False, True, False)])
def test_regime_control_follows_the_setting(tud_campus, yolox_model, enabled, realtime,
                                            controlled):
    """``Tracker.Regime.Enabled``: ``auto`` is off for a batch run and on for a live
    (``--realtime``) one; ``true`` and ``false`` force it.  With settings that make a
    controlled run fast at its first sample, a controlled run's frames are fast from
    frame 3 on, an uncontrolled run's all normal.  Catches the setting not reaching
    the tracker thread, or ``auto`` resolved the wrong way."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Regime.Enabled": enabled, "Source.MaxFrames": 12, **FAST_AT_ONCE})
    results, summary = run_collect(Pipeline(config, realtime=realtime))
    assert_every_frame_once(results, summary, 12)
    expected = ["normal"] * 2 + ["fast"] * 10 if controlled else ["normal"] * 12
    assert [r.regime for r in results] == expected
    assert summary["regime_enabled"] is controlled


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
    assert results[keys[0] - 1].schedule == "requested"
    assert results[keys[0] - 1].objects  # the detected frame itself shows its objects
    assert results[keys[0]].objects  # and the next tracker frame carries its boxes


class SwitchingSource(FrameSource):
    """A batch source that calls ``before_frame(n)`` in the camera thread just before
    it reads frame ``n``, i.e. after frame ``n - 1`` was put into the buffer and
    decided on (so ``set_detection_enabled(False)`` at ``n = 2`` leaves exactly frame
    1 to the scheduler)."""

    def __init__(self, folder: Path, before_frame) -> None:
        self.inner = open_source(folder)
        self.info = self.inner.info
        self.before_frame = before_frame
        self.read_count = 0

    def read(self) -> np.ndarray | None:
        self.before_frame(self.read_count + 1)
        frame = self.inner.read()
        self.read_count += frame is not None
        return frame

    def close(self) -> None:
        self.inner.close()


class RecordingVisual(VisualTracker):
    """A real visual tracker that records its seed box and the ``ok`` of every update;
    ``fail_on`` (1-based update number) makes that one update report the target lost."""

    def __init__(self, inner: VisualTracker, fail_on: int | None) -> None:
        super().__init__()
        self.inner, self.fail_on = inner, fail_on
        self.lib, self.kind = inner.lib, inner.kind
        self.seed_box = None
        self.oks: list[bool] = []

    def init(self, frame: np.ndarray, box) -> None:
        self.seed_box = tuple(box)
        super().init(frame, box)

    def _start(self, frame: np.ndarray, box) -> None:
        self.inner.init(frame, box)

    def _step(self, frame: np.ndarray):
        update = self.inner.update(frame)
        found = update.ok and len(self.oks) + 1 != self.fail_on
        self.oks.append(found)
        return found, update.box, update.confidence if found else 0.0


def detection_off_after_frame_1(tud_campus: Path, yolox_model: Path, max_age: int,
                                fail_first_on: int | None = None):
    """TUD-Campus, MEDIANFLOW, detection switched off once frame 1 is scheduled (Run
    continuous off).  The first visual tracker built reports a loss on its update
    ``fail_first_on``.  Returns the results, the summary and the visual trackers."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Type": "MEDIANFLOW", "Tracker.MaxAge": max_age})
    visuals: list[RecordingVisual] = []

    def factory(lib: str, kind: str, **kwargs) -> VisualTracker:
        visual = RecordingVisual(create_visual_tracker(lib, kind, **kwargs),
                                 fail_first_on if not visuals else None)
        visuals.append(visual)
        return visual

    holder: list[Pipeline] = []
    source = SwitchingSource(
        tud_campus, lambda n: holder[0].set_detection_enabled(False) if n == 2 else None)
    pipeline = Pipeline(config, source=source, visual_factory=factory)
    holder.append(pipeline)
    results, summary = run_collect(pipeline)
    return results, summary, visuals


@pytest.mark.parametrize("max_age", [30, 5])
def test_detection_off_keeps_every_track_its_visual_tracker_holds(
        tud_campus, yolox_model, max_age):
    """Issue 14: with detection off, a track lives as long as its visual tracker holds
    it (to the last frame, same ID), not MaxAge frames after the last detection; a
    track whose visual tracker fails on frame f is shown up to frame f + MaxAge - 1
    (on its motion model) and gone from frame f + MaxAge, or from the frame its motion
    model carries its box wholly out of the picture (issue 28: off-screen tracks are
    lost)."""
    results, summary, visuals = detection_off_after_frame_1(
        tud_campus, yolox_model, max_age, fail_first_on=9)
    assert_every_frame_once(results, summary, TUD_FRAMES)
    assert [r.index for r in results if r.source == "network"] == [1]
    first = {o.box: o.id for o in results[0].objects}
    assert len(first) >= 4
    # Each track's visual tracker, from the box it was seeded with on frame 1; every
    # one was built on frame 2 and updated from there (update k is on frame k + 1).
    assert sorted(first[v.seed_box] for v in visuals) == sorted(first.values())
    shown = {r.index: {o.id for o in r.objects} for r in results}
    assert all(ids <= set(first.values()) for ids in shown.values())  # no new IDs
    held = []
    for visual in visuals:
        track = first[visual.seed_box]
        failed = visual.oks.index(False) + 2 if False in visual.oks else None
        if failed is None:
            held.append(track)
            assert len(visual.oks) == TUD_FRAMES - 1
            last_shown = TUD_FRAMES
        else:
            last_shown = min(failed + max_age - 1, TUD_FRAMES)
        on = [f for f, ids in shown.items() if track in ids]
        if failed is not None and failed <= len(on) < last_shown:  # it left the picture
            boxes = {r.index: o.box for r in results for o in r.objects if o.id == track}
            (x, y, w, h), (x0, y0, _, _) = boxes[len(on)], boxes[len(on) - 1]
            x, y = 2 * x - x0, 2 * y - y0  # one more step of its last motion
            assert x >= 640 or y >= 480 or x + w <= 0 or y + h <= 0, (track, boxes)
            last_shown = len(on)
        assert on == list(range(1, last_shown + 1)), (track, failed)
    assert visuals[0].oks[8] is False  # the injected failure, on frame 10
    assert held and set(held) <= shown[TUD_FRAMES]  # followed to the last frame
    assert shown[TUD_FRAMES] <= set(held) | {
        first[v.seed_box] for v in visuals if False in v.oks
        and v.oks.index(False) + 2 + max_age > TUD_FRAMES}


def test_run_now_after_the_tracks_expired_shows_its_objects_on_its_frame(
        tud_campus, yolox_model):
    """Issue 14: the tracks of the first detection have expired (motion model only,
    detection off); one Run now puts the objects it detects into the result of the
    very frame it detected on, though new tracks otherwise wait for MinHits (2)."""
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Type": "NONE", "Tracker.MaxAge": 4, "Tracker.MinHits": 2})
    holder: list[Pipeline] = []
    source = SwitchingSource(
        tud_campus, lambda n: holder[0].set_detection_enabled(False) if n == 2 else None)
    pipeline = Pipeline(config, source=source)
    holder.append(pipeline)
    results: list[FrameResult] = []

    def run_now_once_expired(result: FrameResult) -> None:
        results.append(result)
        if result.index == 10:
            assert not result.objects  # expired: MaxAge 4 frames after frame 1
            pipeline.request_detection()

    summary = pipeline.run([run_now_once_expired])
    assert_every_frame_once(results, summary, TUD_FRAMES)
    keys = [r.index for r in results if r.source == "network"]
    assert len(keys) == 2 and keys[0] == 1 and keys[1] > 10
    first_ids = {o.id for o in results[0].objects}
    requested = results[keys[1] - 1]
    assert requested.schedule == "requested"
    assert requested.objects, "Run now must show what it detected on its own frame"
    assert not {o.id for o in requested.objects} & first_ids  # new tracks, new IDs
    assert {o.id for o in results[keys[1]].objects} == {o.id for o in requested.objects}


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
