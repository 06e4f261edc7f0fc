"""Randomised stress: many short runs on real frames with random faults, schedulers
(adaptive included), GUI commands (Run now, Run continuous off and on),
trackers and modes, each checked for the pipeline's invariant.

Every run draws its scenario from ``random.Random(SEED + run)``, so a failing run is
reproduced by its test id alone.  The suite runs ``DEFAULT_RUNS`` runs; the full
version is

    OBJECTTRACKER_STRESS_RUNS=100 python -m pytest tests/test_stress.py -q

(``OBJECTTRACKER_STRESS_SEED`` picks another set of scenarios).  Each run is checked
for: every input frame exactly once, in order (up to the frame where an injected
source error ends the run); the summary's counters agree with the results; no thread
named camera/network/tracker alive afterwards; and the run returns within
``RUN_BOUND_S`` (it runs in a thread that is joined with that timeout: a deadlock
fails the test instead of hanging the suite).
"""

from __future__ import annotations

import os
import random
import threading
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from objecttracker.camera.sources import open_source
from objecttracker.core.types import FrameResult
from objecttracker.network.base import Detector
from objecttracker.core.types import Detection
from tests.faults import Fault, FaultyDetector, FaultySource, faulty_visual_factory
from objecttracker.pipeline.runner import Pipeline, build_detector
from objecttracker.pipeline.schedulers import scheduler_names
from tests.test_pipeline import STAGE_NAMES, make_config

DEFAULT_RUNS = 24
RUNS = int(os.environ.get("OBJECTTRACKER_STRESS_RUNS", DEFAULT_RUNS))
SEED = int(os.environ.get("OBJECTTRACKER_STRESS_SEED", 20240607))
RUN_BOUND_S = 60.0  # a normal run here takes well under 5 s, even on a busy machine
FAULTS = ("none", "detector_raise", "detector_slow", "tracker_raise", "source_raise")
SCHEDULERS = scheduler_names()  # the registry's built-ins (this module loads before any test registers one)
COMMANDS = ("run_now", "continuous_off", "continuous_on")  # the GUI's buttons
TRACKERS = ("MOSSE", "KCF", "MEDIANFLOW", "NONE")


class SharedDetector(Detector):
    """The module's one real detector, lent to a run: ``close`` leaves it open."""

    def __init__(self, inner: Detector) -> None:
        self.inner = inner

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        return self.inner.detect(frame, frame_index)

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class Scenario:
    run: int
    frames: int
    fault: str
    fault_at: int  # source_raise: the read that fails (1-based)
    scheduler: str
    interval: int
    tracker: str
    realtime: bool
    workers: int
    commands: tuple[tuple[str, int], ...]  # (GUI command, after this many results)

    @classmethod
    def draw(cls, run: int) -> Scenario:
        rng = random.Random(SEED + run)
        frames = rng.randint(12, 20)
        scenario = cls(run=run, frames=frames, fault=rng.choice(FAULTS),
                       fault_at=rng.randint(2, frames), scheduler=rng.choice(SCHEDULERS),
                       interval=rng.randint(1, 5), tracker=rng.choice(TRACKERS),
                       realtime=rng.random() < 0.4, workers=rng.choice((1, 1, 2)),
                       commands=())
        if rng.random() < 0.5:
            commands = tuple(sorted(((rng.choice(COMMANDS), rng.randint(1, frames - 1))
                                     for _ in range(rng.randint(1, 3))), key=lambda c: c[1]))
            scenario = replace(scenario, commands=commands)
        return scenario

    @property
    def expected_frames(self) -> int:
        return self.fault_at - 1 if self.fault == "source_raise" else self.frames

    def __str__(self) -> str:
        fault = f"{self.fault}@{self.fault_at}" if self.fault == "source_raise" else self.fault
        sched = f"interval{self.interval}" if self.scheduler == "interval" else self.scheduler
        gui = "".join(f"-{name}@{at}" for name, at in self.commands)
        return (f"run{self.run:03d}-{fault}-{sched}-{self.tracker}-"
                f"{'realtime' if self.realtime else 'batch'}-{self.frames}f-w{self.workers}"
                f"{gui}")


SCENARIOS = [Scenario.draw(run) for run in range(RUNS)]


@pytest.fixture(scope="module")
def shared_detector(tud_campus_path: Path, yolox_model_path: Path) -> Detector:
    config = make_config(tud_campus_path, yolox_model_path)
    detector = build_detector(config)
    yield detector
    detector.close()


@pytest.fixture(scope="module")
def tud_campus_path() -> Path:
    from tests.conftest import shared_path
    return shared_path("data", "mot15", "TUD-Campus")


@pytest.fixture(scope="module")
def yolox_model_path() -> Path:
    from tests.conftest import shared_path
    return shared_path("models", "yolox_nano.onnx")


def build_pipeline(s: Scenario, source_path: Path, model: Path,
                   detector: Detector) -> tuple[Pipeline, Fault | None]:
    config = make_config(source_path, model, **{
        "Source.MaxFrames": s.frames, "Tracker.Scheduler": s.scheduler,
        "Tracker.Interval": s.interval, "Tracker.Type": s.tracker,
        "Tracker.Workers": s.workers, "Tracker.Regime.SamplePeriod": 0.1,
        "Watchdog.Seconds": 30})
    det: Detector = SharedDetector(detector)
    source = None
    visual_factory = None
    fault = None
    if s.fault == "detector_raise":
        fault = Fault("raise", probability=0.4, seed=s.run)
        det = FaultyDetector(det, fault)
    elif s.fault == "detector_slow":
        fault = Fault("slow", probability=0.5, seconds=0.08, seed=s.run)
        det = FaultyDetector(det, fault)
    elif s.fault == "tracker_raise":
        fault = Fault("raise", probability=0.3, seed=s.run)
        visual_factory = faulty_visual_factory(fault)
    elif s.fault == "source_raise":
        fault = Fault("raise", calls=[s.fault_at])
        source = FaultySource(open_source(str(source_path)), fault)
    pipeline = Pipeline(config, realtime=s.realtime, detector=det, source=source,
                        visual_factory=visual_factory)
    return pipeline, fault


def gui_commands(pipeline: Pipeline, commands: tuple[tuple[str, int], ...]):
    """A sink that presses the GUI's buttons as the results come in."""
    pending = list(commands)
    seen = [0]

    def sink(result: FrameResult) -> None:
        seen[0] += 1
        while pending and pending[0][1] <= seen[0]:
            name, _ = pending.pop(0)
            if name == "run_now":
                pipeline.request_detection()
            else:
                pipeline.set_detection_enabled(name == "continuous_on")
    return sink


def run_bounded(pipeline: Pipeline, bound: float,
                commands: tuple[tuple[str, int], ...] = ()) -> tuple[list[FrameResult], dict]:
    """``pipeline.run`` in a thread joined with ``bound``; fails on a hang or an error."""
    results: list[FrameResult] = []
    outcome: dict = {}

    def target() -> None:
        try:
            outcome["summary"] = pipeline.run([results.append,
                                               gui_commands(pipeline, commands)])
        except BaseException as exc:  # noqa: BLE001 - reported below
            outcome["error"] = exc

    thread = threading.Thread(target=target, name="stress-run", daemon=True)
    thread.start()
    thread.join(bound)
    if thread.is_alive():
        pipeline.stop()
        thread.join(5)
        pytest.fail(f"the run did not finish within {bound:.0f} s (deadlock?); "
                    f"{len(results)} results so far")
    if "error" in outcome:
        raise outcome["error"]
    return results, outcome["summary"]


@pytest.mark.parametrize("scenario", SCENARIOS, ids=str)
def test_random_run_keeps_the_invariant(scenario: Scenario, tud_campus_path: Path,
                                        yolox_model_path: Path,
                                        shared_detector: Detector) -> None:
    before = {t for t in threading.enumerate() if t.name in STAGE_NAMES}
    pipeline, fault = build_pipeline(scenario, tud_campus_path, yolox_model_path,
                                     shared_detector)
    results, summary = run_bounded(pipeline, RUN_BOUND_S, scenario.commands)
    expected = scenario.expected_frames

    # Every frame exactly once, in order; the counters agree with the results.
    assert [r.index for r in results] == list(range(1, expected + 1)), scenario
    assert summary["frames_in"] == summary["frames_out"] == expected
    dropped = [r for r in results if r.source == "dropped"]
    assert summary["frames_dropped"] == len(dropped)
    assert all(not r.objects and r.drop_reason for r in dropped)
    assert all(r.source in ("network", "tracker", "dropped") for r in results)
    failed = [r for r in results if r.error]
    assert summary["detections_run"] == \
        sum(r.source == "network" for r in results) + summary["detection_errors"]
    assert summary["detection_errors"] == len(failed)
    if not scenario.realtime:
        assert not dropped  # a batch run over a file never drops
    if scenario.scheduler == "every_frame" and not scenario.realtime \
            and not scenario.commands:
        assert summary["detections_run"] == expected
    # While Run continuous is off, only Run now makes key frames.
    for result in results:
        chosen = [d for d in result.decisions if d["detect"]]
        if chosen and chosen[0].get("paused"):
            assert chosen[0]["reason"] == "requested", (result.index, chosen)

    # The fault had its documented effect.
    if scenario.fault == "source_raise":
        assert summary["end_reason"].startswith("source_error: InjectedFault")
    else:
        assert summary["end_reason"] == "end_of_stream"
    if scenario.fault == "detector_raise":
        assert all("injected fault" in r.error and r.source == "tracker" for r in failed)
    else:
        assert not failed

    # No stage thread outlives the run.
    left = [t for t in threading.enumerate()
            if t.name in STAGE_NAMES and t.is_alive() and t not in before]
    assert not left, left


# -- whole processes: random signals and faults --------------------------------------------------
# Each run is a real ``objecttracker`` process (through ``objecttracker.cli``, as the console
# script) with a fault injected by a small wrapper, sent nothing, one or two SIGINT / SIGTERM
# during start-up or mid-run.  The full version (the reliability goal) is
#
#     OBJECTTRACKER_SIGNAL_RUNS=200 python -m pytest tests/test_stress.py -q -k signals

SIGNAL_RUNS = int(os.environ.get("OBJECTTRACKER_SIGNAL_RUNS", 8))
PROCESS_TRACKERS = ("MOSSE", "KCF", "BOOSTING", "CSRT", "MEDIANFLOW", "NONE")
STATUSES = {0, 1, 2, 130, 143}
FAULT_WRAPPER = """\
import random, sys
sys.path.insert(0, {repo!r})
import objecttracker
from objecttracker.pipeline import runner
from tests.faults import Fault, FaultyDetector, FaultySource, faulty_visual_factory

fault, seed, at = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
sys.argv[1:] = sys.argv[4:]
rng = random.Random(seed)
calls = set(rng.sample(range(2, 400), 150))  # never call 1: the start-up probe passes
build_detector, open_source, build_tracker = (
    runner.build_detector, runner.open_source, runner.build_tracker)
if fault == "detector_raise":
    runner.build_detector = lambda c: FaultyDetector(build_detector(c), Fault("raise", calls))
elif fault == "detector_slow":
    runner.build_detector = lambda c: FaultyDetector(
        build_detector(c), Fault("slow", calls, seconds=0.05))
elif fault == "tracker_raise":
    runner.build_tracker = lambda c, lib, kind, factory=None: build_tracker(
        c, lib, kind, faulty_visual_factory(Fault("raise", probability=0.3, seed=seed)))
elif fault == "source_raise":
    runner.open_source = lambda *a, **k: FaultySource(open_source(*a, **k),
                                                      Fault("raise", [at]))
objecttracker.cli()
"""


@dataclass(frozen=True)
class SignalScenario:
    run: int
    fault: str
    fault_at: int
    tracker: str
    scheduler: str
    realtime: bool
    frames: int
    signals: tuple[int, ...]  # sent in this order
    gap: float  # seconds between two signals
    when: str  # "start-up" (right after the handlers are in) or "mid-run"
    after: float  # start-up: seconds after the handlers; mid-run: frame files written

    @classmethod
    def draw(cls, run: int) -> SignalScenario:
        import signal as sig

        rng = random.Random(SEED + 10_000 + run)
        frames = rng.randint(15, 71)
        count = rng.choice((0, 1, 1, 2, 2))
        signals = tuple(rng.choice((sig.SIGINT, sig.SIGTERM)) for _ in range(count))
        when = rng.choice(("start-up", "mid-run"))
        return cls(run=run, fault=rng.choice(FAULTS), fault_at=rng.randint(2, frames),
                   tracker=rng.choice(PROCESS_TRACKERS), scheduler=rng.choice(SCHEDULERS),
                   realtime=rng.random() < 0.3, frames=frames, signals=signals,
                   gap=rng.uniform(0.0, 0.3), when=when,
                   after=rng.uniform(0.0, 1.0) if when == "start-up" else rng.randint(1, 10))

    def __str__(self) -> str:
        names = "+".join("INT" if s == 2 else "TERM" for s in self.signals) or "nosignal"
        return (f"proc{self.run:03d}-{self.fault}-{self.tracker}-{self.scheduler}-"
                f"{'realtime' if self.realtime else 'batch'}-{self.frames}f-{names}"
                f"{'-' + self.when if self.signals else ''}")


SIGNAL_SCENARIOS = [SignalScenario.draw(run) for run in range(SIGNAL_RUNS)]


@pytest.mark.parametrize("scenario", SIGNAL_SCENARIOS, ids=str)
def test_random_signals_and_faults_end_cleanly(scenario: SignalScenario, tmp_path: Path,
                                               tud_campus_path: Path,
                                               yolox_model_path: Path) -> None:
    import subprocess
    import sys
    import time

    from tests.conftest import REPO_ROOT
    from tests.test_bad_inputs import folder_state, wait_for_handlers
    from tests.test_cli import cli_env, frame_files, read_yaml

    script = tmp_path / "faulty.py"
    script.write_text(FAULT_WRAPPER.format(repo=str(REPO_ROOT)))
    out = tmp_path / "out"
    args = ["--no-gui", "--source", str(tud_campus_path), "--output", str(out),
            "--set", f"Network.Model={yolox_model_path}",
            "--set", f"Source.MaxFrames={scenario.frames}",
            "--set", f"Tracker.Type={scenario.tracker}",
            "--set", f"Tracker.Scheduler={scenario.scheduler}"]
    args += ["--realtime"] if scenario.realtime else []
    proc = subprocess.Popen(
        [sys.executable, str(script), scenario.fault, str(scenario.run),
         str(scenario.fault_at), *args], cwd=REPO_ROOT, env=cli_env(),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        if scenario.signals:
            wait_for_handlers(proc)
            deadline = time.monotonic() + (scenario.after if scenario.when == "start-up"
                                           else 60)
            while proc.poll() is None and time.monotonic() < deadline and (
                    scenario.when == "start-up" or frame_files(out) < scenario.after):
                time.sleep(0.01)
            for sent, signum in enumerate(scenario.signals):
                if sent:
                    time.sleep(scenario.gap)
                if proc.poll() is None:
                    proc.send_signal(signum)
        _, stderr = proc.communicate(timeout=RUN_BOUND_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert proc.returncode in STATUSES, (proc.returncode, stderr)  # never a signal death
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert "terminate called" not in stderr
    state = folder_state(out)
    if proc.returncode in (0, 1):
        assert state == "complete", stderr
    if state == "complete":
        reason = read_yaml(out / "summary.yml")["end_reason"]
        expected = {130: "interrupted", 143: "terminated"}.get(proc.returncode)
        assert expected is None or reason == expected, (reason, proc.returncode)
    else:
        assert state == "untouched" and proc.returncode in (2, 130, 143), (state, stderr)
        assert not out.exists() or not any(out.iterdir())
