"""The buffer's scheduling and synchronisation, and the regime state machine, in isolation."""

from __future__ import annotations

import re
import sys
import threading
from typing import Callable

import numpy as np
import pytest

from objecttracker.pipeline.buffer import DelayedRealTimeBuffer
from objecttracker.pipeline.slots import FrameSlot
from objecttracker.pipeline.watchdog import StageStalled, Watchdog
from objecttracker.pipeline.policies import IntervalPolicy, NetworkFreePolicy
from objecttracker.pipeline.regime import Regime, RegimeController, regime_thresholds

FRAME = np.zeros((4, 4, 3), np.uint8)


def fill(buffer: DelayedRealTimeBuffer, first: int, last: int) -> None:
    for index in range(first, last + 1):
        assert buffer.put(index, index / 10, FRAME)


#: Polls (of 1 ms) before :func:`blocked_in` gives up: reached only when the thread
#: never blocks, a failing run.
POLLS = 10_000


class Stage(threading.Thread):
    """Runs ``call`` on its own thread between two events: ``reached`` is set just
    before the call, ``passed`` once it has returned (``value``: what it returned)."""

    def __init__(self, call: Callable[[], object]) -> None:
        super().__init__(daemon=True)
        self.call = call
        self.reached, self.passed = threading.Event(), threading.Event()
        self.value: object = None

    def run(self) -> None:
        self.reached.set()
        self.value = self.call()
        self.passed.set()


def blocked_in(stage: Stage, method: str) -> bool:
    """Whether ``stage`` is blocked inside ``DelayedRealTimeBuffer.<method>``, waiting on
    its condition.  Waits until the stage has either returned (``False``) or sits in
    ``threading.Condition.wait`` called from ``method`` (``True``): it then stays there
    until notified, so the answer does not depend on how fast the thread ran."""
    assert stage.reached.wait(POLLS / 1000), "the stage thread never started"
    for _ in range(POLLS):
        if stage.passed.is_set():
            return False
        frame = sys._current_frames().get(stage.ident)
        if frame is not None and frame.f_code.co_name == "wait" \
                and frame.f_code.co_filename == threading.__file__ \
                and frame.f_back is not None and frame.f_back.f_code.co_name == method:
            return True
        stage.passed.wait(0.001)
    return False


def test_interval_marks_key_frames_on_arrival():
    buffer = DelayedRealTimeBuffer(capacity=20, policy=IntervalPolicy(3))
    fill(buffer, 1, 10)
    buffer.finish()
    jobs = []
    for _ in range(4):
        job = buffer.next_detection_job()
        jobs.append(job.index)
        buffer.post_detections(job, [])
    assert jobs == [1, 4, 7, 10]
    while (slot := buffer.next_frame()[0]) is not None:  # the tracker takes every frame
        buffer.release(slot)
    assert buffer.next_detection_job() is None  # only then does the network stop


def test_tracker_waits_at_a_key_frame_until_its_detections_arrive():
    """The tracker blocks in ``next_frame`` at key frame 1 until its detections are
    posted (ordered by events: it is seen waiting on the buffer's condition, and has
    not returned), then gets frame 1.  Catches a tracker handed a key frame before
    its detections."""
    buffer = DelayedRealTimeBuffer(capacity=20, policy=IntervalPolicy(2))
    fill(buffer, 1, 3)
    job = buffer.next_detection_job()
    assert job.index == 1
    tracker = Stage(lambda: buffer.next_frame()[0])
    tracker.start()
    try:
        assert blocked_in(tracker, "next_frame")  # blocked on frame 1's detections
        assert not tracker.passed.is_set()
    finally:
        buffer.post_detections(job, [])
    assert tracker.passed.wait(POLLS / 1000)
    assert tracker.value.index == 1 and tracker.value.detections == []
    slot, _, backlog = buffer.next_frame()
    assert slot.index == 2 and not slot.key and backlog == 1


def test_batch_put_blocks_at_capacity_until_the_tracker_releases():
    """A batch put into a full buffer blocks (seen waiting on the buffer's condition,
    not returned) until the tracker releases a frame, then stores its frame.  Catches
    a put that overfills the buffer or drops the frame."""
    buffer = DelayedRealTimeBuffer(capacity=2, policy=IntervalPolicy(5))
    fill(buffer, 1, 2)
    camera = Stage(lambda: buffer.put(3, 0.3, FRAME))
    camera.start()
    assert blocked_in(camera, "put")
    assert not camera.passed.is_set() and len(buffer) == 2
    buffer.post_detections(buffer.next_detection_job(), [])
    slot, _, _ = buffer.next_frame()
    assert slot.index == 1 and not camera.passed.is_set()  # taken, not yet released
    buffer.release(slot)
    assert camera.passed.wait(POLLS / 1000) and camera.value is True
    assert len(buffer) == 2
    buffer.finish()
    rest = [buffer.next_frame()[0] for _ in range(2)]
    assert [(s.index, s.image is FRAME, s.drop_reason) for s in rest] == [
        (2, True, None), (3, True, None)]


def test_live_put_never_blocks_and_marks_overflow_dropped():
    buffer = DelayedRealTimeBuffer(capacity=2, policy=IntervalPolicy(5), live=True)
    fill(buffer, 1, 4)
    buffer.finish()
    buffer.post_detections(buffer.next_detection_job(), [])
    slots = []
    while (slot := buffer.next_frame()[0]) is not None:
        slots.append(slot)
        buffer.release(slot)
    assert [s.index for s in slots] == [1, 2, 3, 4]
    assert [s.drop_reason for s in slots] == [None, None, "buffer_full", "buffer_full"]
    assert slots[2].image is None


def test_live_drops_are_counted_records_not_held_slots():
    """A blocked tracker: 1000 arrivals into a buffer of 3 keep 3 images and at most 4
    records (three frames and one run of drops), yet every frame still comes out."""
    buffer = DelayedRealTimeBuffer(capacity=3, policy=IntervalPolicy(4), live=True)
    fill(buffer, 1, 1000)
    buffer.finish()
    assert buffer.records <= 4 and buffer.dropped_on_arrival == 997 and len(buffer) == 1000
    buffer.post_detections(buffer.next_detection_job(), [])
    slots = []
    while (slot := buffer.next_frame()[0]) is not None:
        slots.append((slot.index, slot.drop_reason, slot.timestamp))
        buffer.release(slot)
    assert [s[0] for s in slots] == list(range(1, 1001))
    assert all(reason == "buffer_full" for _, reason, _ in slots[3:])
    assert [ts for _, _, ts in slots] == pytest.approx([i / 10 for i in range(1, 1001)])


def test_buffer_scheduler_gives_the_network_the_newest_frame_when_it_is_free():
    buffer = DelayedRealTimeBuffer(capacity=20, policy=NetworkFreePolicy())
    fill(buffer, 1, 1)
    first = buffer.next_detection_job()
    assert first.index == 1  # the free network takes the first frame
    fill(buffer, 2, 6)  # the camera fills the buffer meanwhile
    buffer.post_detections(first, [])
    second = buffer.next_detection_job()
    assert second.index == 6  # the last buffered frame goes to the network again
    indices = []
    for _ in range(5):
        slot, _, _ = buffer.next_frame()
        indices.append((slot.index, slot.key))
        buffer.release(slot)
    assert indices == [(1, True), (2, False), (3, False), (4, False), (5, False)]


def test_two_network_threads_detect_two_key_frames_at_once():
    """With ``network_workers=2`` each thread takes its own key frame while the other is
    still out; the tracker still gets the frames in order, each once its own detections
    are in, whichever finishes first; the network counts as busy only with both out."""
    buffer = DelayedRealTimeBuffer(capacity=20, policy=NetworkFreePolicy(), network_workers=2)
    fill(buffer, 1, 1)
    first = buffer.next_detection_job()
    assert first.index == 1
    fill(buffer, 2, 2)  # one thread busy: the network is not, so frame 2 is a key frame
    second = buffer.next_detection_job()
    assert second.index == 2
    fill(buffer, 3, 4)  # both out: frames 3 and 4 wait for the network
    assert not any(s.key for s in list(buffer._slots)[2:])
    tracker = Stage(lambda: buffer.next_frame()[0])
    tracker.start()
    buffer.post_detections(second, [])  # frame 2 done first: the tracker still waits for 1
    assert blocked_in(tracker, "next_frame")
    buffer.post_detections(first, [])
    assert tracker.passed.wait(POLLS / 1000) and tracker.value.index == 1
    buffer.release(tracker.value)
    slot, _, _ = buffer.next_frame()
    assert slot.index == 2 and slot.detection_done


def test_watchdog_names_each_network_thread_s_frame():
    buffer = DelayedRealTimeBuffer(capacity=8, policy=IntervalPolicy(1), network_workers=2)
    fill(buffer, 1, 2)
    first, second = buffer.next_detection_job(), buffer.next_detection_job()
    assert (first.index, second.index) == (1, 2)
    buffer.post_detections(first, [])
    stalled = buffer.stalled_stage(limit=0.1, now=1e9)
    assert stalled is not None and "detecting frame 2 for" in stalled


def test_abort_wakes_every_waiting_stage():
    """Each stage is first seen blocked on the buffer's condition (network, tracker,
    consumer); one abort wakes them all with ``None``.  Catches a stage an abort
    leaves waiting (it would not return)."""
    buffer = DelayedRealTimeBuffer(capacity=2)
    stages = {"next_detection_job": Stage(buffer.next_detection_job),
              "next_frame": Stage(lambda: buffer.next_frame()[0]),
              "next_result": Stage(buffer.next_result)}
    for stage in stages.values():
        stage.start()
    for method, stage in stages.items():
        assert blocked_in(stage, method), method
    buffer.abort("interrupted")
    buffer.close_output()  # the tracker stage does this when it returns
    for method, stage in stages.items():
        assert stage.passed.wait(POLLS / 1000), method
        assert stage.value is None, method
    assert buffer.put(1, 0.0, FRAME) is False
    assert buffer.end_reason == "interrupted"


def test_results_come_out_in_order_and_survive_an_abort():
    buffer = DelayedRealTimeBuffer(capacity=4)
    assert buffer.emit("a") and buffer.emit("b")
    buffer.abort("interrupted")
    assert buffer.emit("c") is False
    buffer.close_output()
    assert [buffer.next_result(), buffer.next_result(), buffer.next_result()] == ["a", "b", None]


def test_watchdog_names_a_key_frame_no_stage_will_detect():
    """A scheduling bug (a key frame lost between the stages) is reported as such, not
    blamed on an idle network."""
    buffer = DelayedRealTimeBuffer(capacity=4, policy=IntervalPolicy(4))
    fill(buffer, 1, 2)
    buffer._pending.clear()  # the bug: frame 1's job vanishes before the network takes it
    tracker = threading.Thread(target=buffer.next_frame, daemon=True)
    tracker.start()
    # (however long it waited: the figure is only a number)
    with pytest.raises(StageStalled, match=r"the tracker has waited \d+\.\d s for the "
                       r"detections of frame 1, which no stage is working on"):
        buffer.next_result(watchdog=0.2)
    buffer.abort("stalled")
    tracker.join(5)


def test_watchdog_stays_quiet_while_stages_only_wait():
    """Nobody works on a frame (the camera is between frames): no stall, however long."""
    buffer = DelayedRealTimeBuffer(capacity=4, policy=IntervalPolicy(4))
    fill(buffer, 1, 1)
    buffer.post_detections(buffer.next_detection_job(), [])
    buffer.release(buffer.next_frame()[0])  # tracker done with frame 1, waits for frame 2
    assert buffer.stalled_stage(limit=0.1, now=1e9) is None


def feed(controller: RegimeController, fps: float, seconds: float, start: float = 0.0) -> float:
    """Report frames processed at ``fps`` (busy the whole time) for ``seconds``."""
    now = start
    for _ in range(int(fps * seconds)):
        now += 1.0 / fps
        controller.record(now, 1.0 / fps)
    return now


def test_regime_waits_for_a_full_fps_buffer_and_slow_count_before_slowing():
    controller = RegimeController(fps_buffer=3, slow_fps=10, fast_fps=25, slow_count=3,
                                  sample_period=1.0)
    now = feed(controller, fps=5, seconds=2.9)  # 2 samples: buffer not yet full
    assert controller.regime is Regime.NORMAL
    now = feed(controller, fps=5, seconds=2.0, start=now)  # full buffer, streak 2
    assert controller.regime is Regime.NORMAL
    now = feed(controller, fps=5, seconds=1.0, start=now)  # third consecutive slow sample
    assert controller.regime is Regime.SLOW
    feed(controller, fps=15, seconds=4.0, start=now)
    assert controller.regime is Regime.NORMAL


def test_regime_goes_fast_above_the_fast_threshold():
    controller = RegimeController(sample_period=0.5)
    feed(controller, fps=60, seconds=2.0)
    assert controller.regime is Regime.FAST
    assert controller.average_fps == pytest.approx(60, rel=0.05)


def test_capacity_not_output_rate_decides():
    """A fast pipeline fed by a slow camera (idle most of the time) is not 'slow'."""
    controller = RegimeController(sample_period=1.0)
    now = 0.0
    for _ in range(40):  # 7 frames per second arrive, each takes 10 ms of work
        now += 1 / 7
        controller.record(now, 0.010)
    assert controller.regime is Regime.FAST


def test_thresholds_must_be_ordered():
    with pytest.raises(ValueError):
        RegimeController(slow_fps=30, fast_fps=25)


@pytest.mark.parametrize("slow, fast, reference, expected", [
    ("auto", "auto", 30.0, (30.0, 37.5)),  # relative: below the source's rate is slow
    ("auto", "auto", 7.0, (7.0, 8.75)),
    ("auto", "auto", None, (10.0, 25.0)),  # no rate to be relative to: the thesis's
    (12, "auto", 25.0, (12.0, 31.25)),  # a number is absolute
    (5, 50, 25.0, (5.0, 50.0)),
])
def test_auto_thresholds_follow_the_source_rate(slow, fast, reference, expected):
    assert regime_thresholds(slow, fast, reference) == expected


def test_auto_threshold_against_a_number_must_leave_a_normal_band():
    with pytest.raises(ValueError, match=r"\(30 >= 25 FPS\)"):
        regime_thresholds(30, "auto", None)
    assert regime_thresholds(30, "auto", 30.0) == (30.0, 37.5)


def test_a_20_fps_pipeline_is_slow_for_a_30_fps_camera_and_fast_for_a_7_fps_one():
    """The issue's case: the same capacity (20 FPS of busy time) under the relative
    thresholds of two cameras; the absolute thesis thresholds call both normal."""
    for reference, regime in ((30.0, Regime.SLOW), (7.0, Regime.FAST), (None, Regime.NORMAL)):
        controller = RegimeController(3, *regime_thresholds("auto", "auto", reference),
                                      slow_count=1, sample_period=1.0)
        now = 0.0
        for _ in range(100):  # frames keep arriving; each takes 50 ms of work
            now += 0.05
            controller.record(now, 0.05)
        assert controller.regime is regime, reference


def test_paused_camera_waits_for_a_step_and_an_abort_releases_it() -> None:
    """Playback: paused, the camera's next read waits; one step lets exactly one read
    through; a long frame period holds the next one; abort ends the wait with False."""
    import threading

    buffer = DelayedRealTimeBuffer(4)
    buffer.set_playback(paused=True, frame_period=None)
    turns: list[bool] = []
    waiting = threading.Event()

    def camera() -> None:
        for _ in range(3):
            waiting.set()
            turns.append(buffer.wait_for_turn())

    thread = threading.Thread(target=camera, daemon=True)
    thread.start()
    waiting.wait(10)
    assert turns == []  # paused: no read
    buffer.step()
    for _ in range(1000):
        if len(turns) == 1:
            break
        threading.Event().wait(0.01)
    assert turns == [True]
    buffer.set_playback(paused=False, frame_period=3600.0)  # one frame an hour
    for _ in range(1000):
        if len(turns) == 2:
            break
        threading.Event().wait(0.01)
    assert turns == [True, True]  # the first paced read goes at once, the next is due later
    buffer.abort("stopped")
    thread.join(10)
    assert turns == [True, True, False] and not thread.is_alive()


def test_playback_paces_frames_steps_when_paused_and_never_bursts_after_a_stall():
    """The camera's turns under the GUI's transport, on a fake clock."""
    from objecttracker.pipeline.buffer import Playback

    playback = Playback()
    assert playback.turn(0.0) == 0.0  # no pace: read at once
    playback.set(False, 0.1, now=10.0)
    assert playback.turn(10.0) == 0.0 and playback.turn(10.0) == pytest.approx(0.1)
    assert playback.turn(10.1) == 0.0
    # 5 s late (a slow stage): one frame now, the next a period on, not 49 at once.
    assert playback.turn(15.0) == 0.0 and playback.turn(15.0) == pytest.approx(0.1)
    playback.set(True, 0.1, now=16.0)
    assert playback.turn(16.0) is None  # paused: wait for a change
    assert playback.step() and playback.turn(16.0) == 0.0 and playback.turn(16.0) is None
    playback.set(False, None, now=18.5)
    assert not playback.step() and playback.turn(19.0) == 0.0
    # Played again after a 2 s pause (a real-time replay's pace): the next read is one
    # period after the first, not the frames "due" during the pause at once.
    playback.set(False, 0.1, now=20.0)
    assert playback.turn(20.0) == 0.0
    playback.set(True, 0.1, now=20.05)
    playback.set(False, 0.1, now=22.05)
    assert playback.turn(22.05) == 0.0 and playback.turn(22.06) == pytest.approx(0.09)
    # A replay standing in for a camera catches up after a slow stage (the frames a
    # camera would have sent meanwhile), but still not after a pause.
    playback = Playback()
    playback.set(False, 0.1, now=30.0, catch_up=True)
    assert playback.turn(30.0) == 0.0
    assert [playback.turn(30.35) for _ in range(4)] == [0.0, 0.0, 0.0, pytest.approx(0.05)]
    playback.set(True, 0.1, now=31.0, catch_up=True)
    playback.set(False, 0.1, now=35.0, catch_up=True)
    assert playback.turn(35.0) == 0.0 and playback.turn(35.0) == pytest.approx(0.1)


def test_playback_counts_the_time_spent_paused():
    """Paused time is not the pipeline's (its FPS leaves it out), on a fake clock."""
    from objecttracker.pipeline.buffer import Playback

    playback = Playback()
    playback.set(True, None, now=2.0)
    assert playback.paused_seconds(5.0) == pytest.approx(3.0)
    playback.set(True, 0.1, now=6.0)  # another pace while paused: still paused
    playback.set(False, None, now=7.0)
    assert playback.paused_seconds(100.0) == pytest.approx(5.0)
    playback.set(True, None, now=101.0)
    assert playback.paused_seconds(102.5) == pytest.approx(6.5)


def test_watchdog_gives_a_read_the_source_s_frame_period_and_says_when_to_look_again():
    """On its own, with explicit times: a read may take the limit plus the read slack;
    before that the watchdog says when to look again; an idle camera is never stuck."""
    watch = Watchdog(read_slack=0.5)
    watch.reading(7, now=10.0)
    assert watch.stalled(10.9, 1.0, None, ()) == (None, 11.5)
    report, _ = watch.stalled(11.5, 1.0, None, ())
    assert report == ("pipeline stalled: the camera stage has been waiting 1.5 s for frame 7 "
                      "from the source (Watchdog.Seconds: 1)")
    watch.reading(None, 0.0)
    assert watch.stalled(100.0, 1.0, None, ()) == (None, 101.0)


def test_a_stopped_process_is_not_a_stalled_stage():
    """With explicit times: the network has detected frame 2 for 65 s of the clock, 60 of
    them with the process stopped (a tick 60 s late): no stall; a tick on time does not
    excuse a real one.  Until the ticker has run after a gap, nothing is reported."""
    slot = FrameSlot(2, 0.0, 0.0, None)
    watch = Watchdog()
    watch.ticked(0.0, 0.0)
    watch.detecting_started(slot, now=0.0)
    assert watch.stalled(65.0, 5.0, None, ())[0] is None  # ticker behind: perhaps continued
    watch.ticked(65.0, late=60.25)
    assert watch.stalled(65.0, 5.0, None, ())[0] is None  # 4.75 s of work, 60.25 s stopped
    watch.ticked(65.75, late=0.0)
    report, _ = watch.stalled(66.0, 5.0, None, ())  # 5.75 s of work: a stall
    assert re.search(r"detecting frame 2 for 5\.\d s", report or ""), report
