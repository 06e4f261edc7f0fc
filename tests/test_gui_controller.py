"""The window's logic without a window: :class:`objecttracker.gui.controller.RunController`
on the real TUD-Campus sequence (71 frames) with the real YOLOX-nano model.

No QApplication is made here: ``gui.controller`` imports PyQt5 (through
``gui.timeline``'s frame log) but never creates a widget.  The tests call
:meth:`RunController.poll` in a loop, as the window's timer does, with generous
deadlines and no wall-clock assertion.  Runs that must be watched while they go on are
paused (the pipeline waits for a step) rather than timed.

"""

from __future__ import annotations

import shutil
import threading
import time
from typing import Callable

import pytest
import yaml

pytest.importorskip("PyQt5.QtCore")  # gui.tracks imports PyQt5 (no QApplication needed)

from objecttracker.gui.controller import (ControllerOptions, Poll,  # noqa: E402
                                          RunController)
from tests.test_gui import (PIPELINE_THREADS, Recorder,  # noqa: E402
                            lingering_worker_threads, make_config)

#: Seconds any condition may take on a loaded 2-core machine (never a measured bound).
DEADLINE = 60.0


def pipeline_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name in PIPELINE_THREADS]


@pytest.fixture
def make_controller():
    """Builds controllers with a :class:`Recorder` sink; stops and joins them after the
    test and checks that no pipeline thread is left."""
    made: list[RunController] = []

    def factory(config, **options) -> tuple[RunController, Recorder]:
        recorder = Recorder()
        sinks = [recorder, *options.pop("extra_sinks", ())]
        controller = RunController(config, options=ControllerOptions(extra_sinks=sinks,
                                                                     **options))
        made.append(controller)
        return controller, recorder

    yield factory
    for controller in made:
        controller._pending = None  # a restart asked for but not begun is dropped
        controller.stop()
        assert controller.join(30.0)
    assert pipeline_threads() == []


def until(controller: RunController, condition: Callable[[Poll], bool],
          timeout: float = DEADLINE) -> Poll:
    """Poll ``controller`` (as the window's timer does) until ``condition(poll)``; the
    poll that met it.  Fails after ``timeout`` seconds (a hung run, never a rate)."""
    deadline = time.monotonic() + timeout
    while True:
        poll = controller.poll()
        if condition(poll):
            return poll
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met in {timeout:.0f} s; last status: "
                                 f"{poll.snapshot.status if poll.snapshot else None}")
        time.sleep(0.01)


def newest(controller: RunController) -> tuple[int, int]:
    """(input frame, output frame) of the running worker's mailbox (0: none yet)."""
    snap = controller.worker.mailbox.snapshot()
    return (snap.camera.index if snap.camera else 0, snap.latest.index if snap.latest else 0)


def settled(controller: RunController) -> tuple[int, int]:
    """Wait until a paused run's output has caught up with its input."""
    until(controller, lambda _: newest(controller)[0] > 0
          and newest(controller)[0] == newest(controller)[1])
    return newest(controller)


def paused_at_least(controller: RunController, frames: int) -> int:
    """Pause (if not yet) and step until the output holds at least ``frames`` frames;
    the newest output frame."""
    if not controller.state.paused:
        controller.toggle_pause()
    held, _ = settled(controller)
    for _ in range(max(0, frames - held)):
        controller.step()
    target = max(held, frames)
    until(controller, lambda _: newest(controller) == (target, target))
    return target


def ended(controller: RunController) -> Poll:
    return until(controller, lambda poll: poll.ended)



@pytest.fixture
def tud(tud_campus, yolox_model, tmp_path):
    """``config(**overrides)``: TUD-Campus with YOLOX-nano into ``tmp_path/out``."""
    def config(**overrides):
        return make_config(tud_campus, yolox_model, tmp_path / "out", **overrides)
    return config


# -- settings ----------------------------------------------------------------------------

def test_a_tracker_change_continues_the_same_run(make_controller, tud, tmp_path) -> None:
    """KCF from the next frame: the same worker and run (runs_started stays 1), every
    frame 1..71 reaches the sink once, and the summary says from which frame KCF ran."""
    controller, recorder = make_controller(tud())
    held = paused_at_least(controller, 3)
    first = controller.worker
    assert controller.change({"Tracker.Type": "KCF"}) is None
    assert controller.config["Tracker.Type"] == "KCF"
    until(controller, lambda poll: poll.snapshot.config is not None
          and poll.snapshot.config["Tracker.Type"] == "KCF")
    controller.toggle_pause()
    ended(controller)
    assert controller.worker is first and controller.runs_started == 1
    assert [index for index, _, _ in recorder.rows] == list(range(1, 72))
    summary = first.summary
    assert summary["end_reason"] == "end_of_stream" and summary["frames_out"] == 71
    [change] = summary["settings_changes"]
    assert change["set"] == {"Tracker.Type": "KCF"} and change["frame"] == held + 1
    on_disk = yaml.safe_load((tmp_path / "out" / "summary.yml").read_text())
    assert on_disk["config"]["Tracker"]["Type"] == "KCF"


def test_an_unknown_class_is_refused_and_nothing_changes(make_controller, tud) -> None:
    controller, recorder = make_controller(tud())
    held = paused_at_least(controller, 2)
    before, worker = controller.config, controller.worker
    classes = before["Network.Classes"]
    assert classes == ["person"]  # objecttracker.yml's default
    error = controller.change({"Network.Classes": ["dragon"]})
    assert error is not None and "'dragon'" in error
    assert controller.config is before and controller.config["Network.Classes"] == classes
    assert not controller.stopping
    assert controller.worker is worker and worker.alive
    for _ in range(3):  # frames keep coming, from the same run
        controller.step()
    until(controller, lambda _: newest(controller) == (held + 3, held + 3))
    assert controller.runs_started == 1
    controller.toggle_pause()
    ended(controller)
    assert [index for index, _, _ in recorder.rows] == list(range(1, 72))
    assert "settings_changes" not in worker.summary  # the refusal reached no pipeline
    assert worker.summary["config"]["Network"]["Classes"] == classes


def test_another_source_restarts(make_controller, tud, tud_campus, tmp_path) -> None:
    """A new Source.Path: the running run stops ('stopping' meanwhile) and a new one
    reads the new source from its first frame; the old one's frames are not repeated."""
    few = tmp_path / "few"
    few.mkdir()
    for image in sorted((tud_campus / "img1").glob("*.jpg"))[:5]:
        shutil.copy(image, few / image.name)
    controller, recorder = make_controller(tud())
    held = paused_at_least(controller, 2)
    first = controller.worker
    assert controller.change({"Source.Path": str(few)}) is None
    assert controller.stopping
    snap = first.mailbox.snapshot()
    assert controller.state_name(snap) == "stopping"
    until(controller, lambda _: controller.runs_started == 2)
    assert not first.alive and controller.worker is not first
    assert first.summary["end_reason"] == "stopped"
    ended(controller)  # the new run plays (the old one was paused, but this is no seek)
    assert recorder.runs() == [list(range(1, held + 1)), [1, 2, 3, 4, 5]]
    assert controller.worker.summary["frames_out"] == 5


def test_a_model_that_cannot_load_is_refused_mid_run(make_controller, tud, yolox_model,
                                                     tmp_path) -> None:
    """A file of junk bytes named x.onnx passes the checks made before the run is
    touched (it is a path to an .onnx file); the pipeline cannot load it, refuses it
    and goes on with the model it runs: poll() says why once, the controller's settings
    are the running ones again, and the run goes on to frame 71."""
    junk = tmp_path / "x.onnx"
    junk.write_bytes(b"\x08\x07 these are not the bytes of an ONNX model \xff" * 8)
    controller, recorder = make_controller(tud())
    paused_at_least(controller, 3)
    worker = controller.worker
    assert controller.change({"Network.Model": str(junk),
                              "Network.Architecture": "auto"}) is None
    assert controller.config["Network.Model"] == str(junk)
    refused = until(controller, lambda poll: poll.refused is not None)
    assert "cannot load model" in refused.refused and str(junk) in refused.refused
    assert refused.settings_changed
    assert controller.config["Network.Model"] == str(yolox_model)
    controller.toggle_pause()
    polls: list[Poll] = []
    until(controller, lambda poll: polls.append(poll) or poll.ended)
    assert all(poll.refused is None for poll in polls)  # reported once
    assert controller.worker is worker and controller.runs_started == 1
    assert [index for index, _, _ in recorder.rows] == list(range(1, 72))
    assert worker.summary["config"]["Network"]["Model"] == str(yolox_model)
    assert worker.error is None


def test_a_refused_model_leaves_no_settings_change_in_the_summary(make_controller, tud,
                                                                  tmp_path) -> None:
    junk = tmp_path / "x.onnx"
    junk.write_bytes(b"not a model" * 16)
    controller, _ = make_controller(tud())
    paused_at_least(controller, 3)
    controller.change({"Network.Model": str(junk), "Network.Architecture": "auto"})
    until(controller, lambda poll: poll.refused is not None)
    controller.toggle_pause()
    ended(controller)
    assert controller.worker.summary.get("settings_changes", []) == []


def test_a_refused_source_leaves_detection_as_it_was(make_controller, tud) -> None:
    controller, _ = make_controller(tud(), continuous=False)
    paused_at_least(controller, 1)
    error = controller.open_source(True)  # type: ignore[arg-type]
    assert error is not None and "Source.Path" in error
    assert controller.runs_started == 1 and not controller.stopping
    assert not controller.state.continuous and not controller.worker.continuous


# -- transport ---------------------------------------------------------------------------

def test_pause_step_step_back_and_the_status_line(make_controller, tud) -> None:
    controller, recorder = make_controller(tud())
    controller.toggle_pause()
    assert controller.state.paused and controller.worker.paused
    held, _ = settled(controller)
    snap = controller.poll().snapshot
    assert controller.state_name(snap) == "paused"
    assert controller.status_text(snap).endswith(f"frame {held}/71 | paused")
    assert controller.step_back(None) is False  # nothing shown yet: nowhere to go
    for _ in range(5):
        controller.step()  # one frame each, from the source
    until(controller, lambda _: newest(controller) == (held + 5, held + 5))
    top = held + 5
    assert [index for index, _, _ in recorder.rows] == list(range(1, top + 1))
    snap = controller.poll().snapshot
    shown = controller.shown_result(snap).index
    assert shown == top
    for expected in (top - 1, top - 2, top - 3):
        assert controller.step_back(shown) is True
        snap = controller.poll().snapshot
        shown = controller.shown_result(snap).index
        assert shown == expected and controller.state_name(snap) == "reviewing"
        assert controller.status_text(snap).endswith(f"frame {expected}/71 | reviewing")
        assert snap.latest.index == top  # the newest result is still the newest
    controller.step()  # while reviewing: the next kept frame, not a new one
    snap = controller.poll().snapshot
    assert controller.shown_result(snap).index == top - 2
    assert newest(controller) == (top, top) and len(recorder.rows) == top
    controller.toggle_pause()  # play: the review ends, the newest frames show
    assert not controller.state.paused and controller.state.reviewing is None
    poll = ended(controller)
    assert controller.shown_result(poll.snapshot).index == 71
    assert controller.state_name(poll.snapshot) == "finished"
    assert controller.status_text(poll.snapshot).endswith(
        "frame 71/71 | finished (end_of_stream)")
    # After the end the kept frames can still be stepped through, down to the first.
    assert controller.step_back(71) and controller.shown_result(poll.snapshot).index == 70
    assert controller.go_to(1) is None and controller.shown_result(poll.snapshot).index == 1
    assert controller.step_back(1) is False
    assert controller.runs_started == 1


def test_go_to_a_kept_frame_and_seek_ahead_stay_paused(make_controller, tud,
                                                       tmp_path) -> None:
    controller, recorder = make_controller(tud())
    top = paused_at_least(controller, 6)
    first = controller.worker
    assert controller.go_to(2) is None  # kept: shown at once, same run
    snap = controller.poll().snapshot
    assert controller.shown_result(snap).index == 2
    assert controller.state_name(snap) == "reviewing" and controller.worker is first
    assert controller.go_to(0) == "frame numbers start at 1, got 0"
    assert controller.go_to(50) is None  # not kept: the run restarts there
    assert controller.stopping and controller.state_name(snap) == "stopping"
    until(controller, lambda _: controller.runs_started == 2)
    assert not first.alive and first.summary["end_reason"] == "stopped"
    assert controller.state.paused and controller.worker.paused  # a seek stays paused
    assert controller.state.reviewing is None
    assert settled(controller) == (50, 50)  # its first frame shows, then it waits
    snap = controller.poll().snapshot
    assert controller.state_name(snap) == "paused"
    assert controller.status_text(snap).endswith("frame 50/71 | paused")
    controller.toggle_pause()
    ended(controller)
    assert [index for index, _, _ in recorder.rows] == [*range(1, top + 1), *range(50, 72)]
    summary = yaml.safe_load((tmp_path / "out" / "summary.yml").read_text())
    assert summary["first_frame"] == 50 and summary["frames_out"] == 22


def test_a_seek_to_frame_1_stays_paused(make_controller, tud) -> None:
    controller, _ = make_controller(tud())
    paused_at_least(controller, 2)
    controller.go_to(40)
    until(controller, lambda _: controller.runs_started == 2)
    assert settled(controller) == (40, 40)
    assert controller.history.at(1) is None
    assert controller.go_to(1) is None
    until(controller, lambda _: controller.runs_started == 3)
    assert controller.state.paused and controller.worker.paused


def test_stepping_forward_past_the_kept_frames_takes_a_new_frame_at_once(
        make_controller, tud) -> None:
    controller, recorder = make_controller(tud())
    top = paused_at_least(controller, 4)
    assert controller.step_back(top)  # top - 1
    controller.step()  # back on the newest frame
    snap = controller.poll().snapshot
    assert controller.shown_result(snap).index == top
    assert controller.state_name(snap) == "paused"  # the newest frame: no review left


def test_speed_and_loop(make_controller, tud) -> None:
    """set_speed reaches the worker and survives a restart; set_loop plays a file again
    from frame 1 (a new run) each time it ends, until it is unset."""
    controller, recorder = make_controller(tud(Source_MaxFrames=6))
    controller.set_speed(2.0)
    assert controller.state.speed == 2.0 and controller.worker.speed == 2.0
    controller.set_speed(None)
    assert controller.worker.speed is None
    controller.set_loop(True)
    until(controller, lambda _: controller.runs_started >= 3)
    assert controller.worker.speed is None and controller.state.loop
    controller.set_loop(False)
    runs = controller.runs_started
    ended(controller)  # the run going on when the loop was unset
    for _ in range(10):  # its end was reported: no new run follows
        controller.poll()
        time.sleep(0.02)
    assert controller.runs_started == runs and not controller.alive
    complete = recorder.runs()
    assert len(complete) == controller.runs_started
    assert all(run == [1, 2, 3, 4, 5, 6] for run in complete)
    controller.set_speed(0.5)  # survives the restart toggle_pause makes of an ended run
    controller.toggle_pause()
    until(controller, lambda _: controller.runs_started == len(complete) + 1)
    assert controller.worker.speed == 0.5 and not controller.state.paused


def test_a_seek_past_the_end_is_refused(make_controller, tud) -> None:
    controller, _ = make_controller(tud())
    paused_at_least(controller, 2)
    error = controller.go_to(500)
    assert error is not None and "71" in error
    assert not controller.stopping and controller.runs_started == 1


# -- realtime replays (pipeline/runner.py pacing) ------------------------------------

def test_a_realtime_replay_is_paced_by_the_speed_and_resumes_at_its_rate(
        make_controller, tud) -> None:
    """A real-time replay's reads are paced by one period (the buffer's Playback, whose
    fake-clock tests show a pause or change restarts it from then, no burst): the
    source's rate at 1x and when no speed is set, four times it at 4x; unpaced without
    --realtime."""
    controller, _ = make_controller(tud(Source_Fps=15), realtime=True)
    until(controller, lambda _: controller.worker.read_period is not None)
    assert controller.worker.read_period == pytest.approx(1 / 15)
    controller.set_speed(4.0)
    assert controller.worker.read_period == pytest.approx(1 / 60)
    controller.set_paused(True)
    controller.set_speed(None)
    controller.set_paused(False)
    assert controller.worker.read_period == pytest.approx(1 / 15)
    controller.stop()
    assert controller.join(30.0)  # (the output folder is the next run's)
    batch, _ = make_controller(tud(Source_Fps=15))
    until(batch, lambda _: batch.worker.opened_info() is not None)
    assert batch.worker.read_period is None
    batch.set_speed(2.0)
    assert batch.worker.read_period == pytest.approx(1 / 30)


def test_an_end_is_not_reported_while_a_restart_waits_for_its_threads(
        make_controller, tud, monkeypatch) -> None:
    """A restart asked for as the run ends, while its worker thread is still on its way
    out: the end is the next run's business (``next_run``), which starts once the thread
    has gone."""
    leave = lingering_worker_threads(monkeypatch)
    controller, _ = make_controller(tud(Source_MaxFrames=5))
    first = controller.worker
    try:
        deadline = time.monotonic() + DEADLINE
        while first.mailbox.snapshot().status.state != "finished":
            assert time.monotonic() < deadline, "the run did not finish"
            time.sleep(0.01)
        controller.restart()
        poll = controller.poll()
        assert first.alive and poll.ended and poll.next_run
    finally:
        leave.set()
    until(controller, lambda poll: poll.started and controller.worker is not first)
    assert controller.runs_started == 2
