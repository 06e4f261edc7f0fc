"""Defined behaviour under injected faults, on real frames and the real detector."""

from __future__ import annotations

import errno
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from objecttracker.camera.sources import open_source
from objecttracker.logger.writers import RunWriter
from objecttracker.core.types import FrameResult
from objecttracker.pipeline.watchdog import StageStalled
from tests.faults import (Fault, FaultyDetector, FaultySource, faulty_sink,
                             faulty_visual_factory)
from objecttracker.pipeline.runner import Pipeline, build_detector
from tests.conftest import REPO_ROOT
from tests.test_pipeline import STAGE_NAMES, TUD_FRAMES, assert_every_frame_once, make_config


def run(pipeline: Pipeline, sinks=()) -> tuple[list[FrameResult], dict]:
    results: list[FrameResult] = []
    summary = pipeline.run([results.append, *sinks])
    return results, summary


def test_random_detector_errors_are_logged_per_frame(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Tracker.Interval": 2})
    fault = Fault("raise", probability=0.3, seed=4)
    results, summary = run(Pipeline(config, detector=FaultyDetector(build_detector(config), fault)))
    assert_every_frame_once(results, summary, TUD_FRAMES)
    failed = [r for r in results if r.error]
    assert failed and summary["detection_errors"] == len(failed)
    assert all("injected fault" in r.error and r.source == "tracker" for r in failed)


def test_visual_tracker_errors_fall_back_to_the_motion_model(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Tracker.Interval": 4})
    clean, _ = run(Pipeline(config))
    fault = Fault("raise", probability=1.0)  # every visual update fails
    faulty, summary = run(Pipeline(config, visual_factory=faulty_visual_factory(fault)))
    assert_every_frame_once(faulty, summary, TUD_FRAMES)
    assert fault.count > 0
    # Bridged frames still carry the identities of the detection before them.
    for frame in (2, 3, 4):
        assert {o.id for o in faulty[frame - 1].objects} == {o.id for o in clean[0].objects}


def test_source_error_mid_stream_ends_the_run_with_its_reason(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model)
    source = FaultySource(open_source(str(tud_campus)), Fault("raise", calls=[31]))
    results, summary = run(Pipeline(config, source=source))
    assert_every_frame_once(results, summary, 30)
    assert summary["end_reason"].startswith("source_error: InjectedFault")


def test_writer_error_stops_the_run_without_partial_files(tud_campus, yolox_model, tmp_path):
    config = make_config(tud_campus, yolox_model)
    writer = RunWriter(tmp_path)
    full = Fault("raise", calls=[12], error=lambda: OSError(errno.ENOSPC, "No space left"))
    with pytest.raises(OSError):
        Pipeline(config).run([faulty_sink(writer.write_frame, full)])
    writer.abandon()
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == \
        [f"{i:06d}.yml" for i in range(1, 12)]
    assert not list(tmp_path.glob("results.txt*")) and not list(tmp_path.rglob(".*.tmp"))
    assert not [t for t in threading.enumerate() if t.name in STAGE_NAMES and t.is_alive()]


class HeldStall(Fault):
    """A stall that lasts until the test lets it go: the call numbered in ``calls``
    sets ``held`` and blocks until ``release`` (at most ``HOLD_LIMIT`` s, so a broken
    watchdog fails the test instead of hanging it); ``returned`` once it has."""

    HOLD_LIMIT = 60.0

    def __post_init__(self) -> None:
        super().__post_init__()
        self.held, self.release, self.returned = (threading.Event() for _ in range(3))

    def strike(self) -> None:
        self.count += 1
        if self.count in self.calls:
            self.held.set()
            self.release.wait(self.HOLD_LIMIT)
            self.returned.set()


def assert_stall_names(pipeline: Pipeline, stall: HeldStall, pattern: str) -> None:
    """The run stops with one line naming the stuck stage and frame, while the stalled
    call is still stuck (ordered by events: it has not returned, nor been let go).
    ``pattern``'s one group is the time the message reports: never under the limit."""
    try:
        with pytest.raises(StageStalled) as stalled:
            run(pipeline)
        assert stall.held.is_set() and not stall.returned.is_set()
    finally:
        stall.release.set()  # let the stuck stage finish, for later tests
    message = str(stalled.value)
    match = re.fullmatch(pattern, message)
    assert match, message
    assert float(match.group(1)) >= 1.0, message  # Watchdog.Seconds: 1
    assert "\n" not in message and message == pipeline.summary()["end_reason"]
    assert stall.returned.wait(30)
    for thread in threading.enumerate():
        if thread.name in STAGE_NAMES:
            thread.join(30)


def test_stalled_detector_is_reported_by_the_watchdog(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Watchdog.Seconds": 1})
    stall = HeldStall("stall", calls=[3])  # the third key frame: frame 9
    pipeline = Pipeline(config, detector=FaultyDetector(build_detector(config), stall))
    assert_stall_names(pipeline, stall, r"pipeline stalled: the network stage has been "
                       r"detecting frame 9 for (\d+\.\d) s \(the tracker waits for it\) "
                       r"\(Watchdog.Seconds: 1\)")


def test_stalled_visual_tracker_is_blamed_on_the_tracker(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Watchdog.Seconds": 1})
    stall = HeldStall("stall", calls=[20])
    pipeline = Pipeline(config, visual_factory=faulty_visual_factory(stall))
    assert_stall_names(pipeline, stall, r"pipeline stalled: the tracker stage has been "
                       r"tracking frame \d+ for (\d+\.\d) s \(Watchdog.Seconds: 1\)")


def test_stalled_source_read_is_blamed_on_the_camera(tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{"Watchdog.Seconds": 1})
    stall = HeldStall("stall", calls=[6])
    source = FaultySource(open_source(str(tud_campus)), stall)
    pipeline = Pipeline(config, source=source)
    assert_stall_names(pipeline, stall, r"pipeline stalled: the camera stage has been "
                       r"waiting (\d+\.\d) s for frame \d+ from the source "
                       r"\(Watchdog.Seconds: 1\)")


def test_a_slow_paced_source_never_trips_the_watchdog(tud_campus, yolox_model):
    """A 1 fps camera with a 0.6 s watchdog: the stages idle about 1 s between frames
    (the pacing makes that a lower bound), and no stall.  Catches a watchdog that
    counts waiting as work; only a frame's real work above 0.6 s (30 times the usual)
    could trip it."""
    config = make_config(tud_campus, yolox_model, **{
        "Watchdog.Seconds": 0.6, "Source.Fps": 1.0, "Source.MaxFrames": 4})
    results, summary = run(Pipeline(config, realtime=True))
    assert_every_frame_once(results, summary, 4)
    assert summary["end_reason"] == "end_of_stream"


def test_output_held_by_the_look_ahead_never_trips_the_watchdog(tud_campus, yolox_model):
    """Live, one detection only, a look-ahead allowed to hold 10 s: 32 frames (at least
    1.28 s of the paced 25 fps source) are held back on purpose, beyond the 0.8 s
    watchdog.  Catches a watchdog that counts held output as a stall; only a frame's
    real work above 0.8 s could trip it."""
    config = make_config(tud_campus, yolox_model, **{
        "Watchdog.Seconds": 0.8, "Tracker.Interval": 1000, "Tracker.MaxAge": 1000,
        "Live.MaxLatency": 10000, "Tracker.Regime.Enabled": False})
    results, summary = run(Pipeline(config, realtime=True))
    assert_every_frame_once(results, summary, TUD_FRAMES)
    assert summary["detections_run"] == 1 and summary["end_reason"] == "end_of_stream"


def test_cli_reports_a_stall_in_one_line(tmp_path, tud_campus, yolox_model):
    """The same through the command line: one line, exit 1, summary written."""
    script = tmp_path / "stall.py"
    script.write_text(
        "import sys, time\n"
        f"sys.path.insert(0, {str(REPO_ROOT)!r})\n"
        "import objecttracker\n"
        "from objecttracker.network import yolox\n"
        "# stalls on the run's frames (the start-up probe, frame 0, passes)\n"
        "yolox.YoloxDetector.detect = lambda self, frame, frame_index=None: (\n"
        "    time.sleep(60) if frame_index else [])\n"
        "sys.exit(objecttracker.main(sys.argv[1:]))\n")
    proc = subprocess.run(
        [sys.executable, str(script), "--no-gui", "--source", str(tud_campus), "--output",
         str(tmp_path / "out"), "--set", f"Network.Model={yolox_model}",
         "--set", "Watchdog.Seconds=1"], capture_output=True, text=True, timeout=60)
    lines = [line for line in proc.stderr.splitlines() if "error" in line]
    assert proc.returncode == 1, proc.stderr
    assert len(lines) == 1 and "network stage" in lines[0] and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == lines[0]  # nothing else: no second summary line
    assert "stalled" in (tmp_path / "out" / "summary.yml").read_text()


def test_a_stopped_and_continued_process_is_not_a_stall(tmp_path, tud_campus, yolox_model):
    """``kill -STOP`` past the watchdog's limit, then ``-CONT`` (a paused VM): the run
    goes on to the end of the source instead of reporting a stalled stage.  CSRT keeps
    the tracker working on nearly every frame, so the stop lands while a stage works.
    The limit is 3 s, not less: one CSRT frame with its first updates takes 0.6 s here
    and over 1 s on a loaded CI machine, and that is work, not a stall."""
    from tests.test_cli import frame_files, model_args, read_yaml, start_cli

    out = tmp_path / "out"
    proc = start_cli("--no-gui", "--output", str(out), *model_args(), "--source",
                     str(tud_campus), "--realtime", "--set", "Watchdog.Seconds=3",
                     "--set", "Tracker.Type=CSRT")
    try:
        while proc.poll() is None and frame_files(out) < 10:
            time.sleep(0.02)
        assert proc.poll() is None, proc.communicate()[1]
        proc.send_signal(signal.SIGSTOP)
        time.sleep(6)  # twice the watchdog's limit, stopped
        proc.send_signal(signal.SIGCONT)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"] == "end_of_stream" and summary["frames_out"] == TUD_FRAMES
