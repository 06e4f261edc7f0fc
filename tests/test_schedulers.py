"""The scheduler registry: a new scheduler is one policy class and one registry entry.

A toy scheduler registered here runs through the real pipeline on TUD-Campus, writes
its decisions into the frame files, and replays from them exactly; the config, the
look-ahead's horizon and the error messages learn of it from the registry alone.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from objecttracker.core.errors import ConfigError
from objecttracker.logger.writers import RunWriter
from objecttracker.pipeline.config import KEYS, load_config
from objecttracker.pipeline.policies import Decision, Observation, SchedulingPolicy
from objecttracker.pipeline.replay import load_frames, replay_run
from objecttracker.pipeline.runner import Pipeline, lookahead_horizon
from objecttracker.pipeline.schedulers import (SchedulerSpec, register, scheduler_names,
                                               scheduler_spec, unregister)
from tests.test_pipeline import assert_every_frame_once, make_config

FRAMES = 20
TOY_GAP = 3


class EveryThirdFrame(SchedulingPolicy):
    """A toy rule: detect on the first frame and then every third one, with reasons of
    its own (so the frame files show it was this policy that decided)."""

    name = "toy"

    def _rule(self, obs: Observation) -> Decision:
        due = obs.since_key is None or obs.since_key >= TOY_GAP
        return Decision(due, "toy_due" if due else "toy_wait")


@pytest.fixture
def toy() -> Iterator[SchedulerSpec]:
    spec = register(SchedulerSpec("toy", "every third frame (a test's)",
                                  lambda settings: EveryThirdFrame(), fixed_gap=TOY_GAP))
    yield spec
    unregister("toy")


def test_a_registered_scheduler_runs_through_the_pipeline_and_replays(
        toy, tmp_path, tud_campus, yolox_model):
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Scheduler": "toy", "Source.MaxFrames": FRAMES})
    assert lookahead_horizon(config) == TOY_GAP + config["Tracker.RecoveryFrames"]
    writer = RunWriter(tmp_path)
    results = []
    summary = Pipeline(config).run([writer.write_frame, results.append])
    writer.close(summary)
    assert_every_frame_once(results, summary, FRAMES)
    frames = load_frames(tmp_path)
    keys = [f["frame"] for f in frames if f["source"] == "network"]
    assert keys == list(range(1, FRAMES + 1, TOY_GAP))
    reasons = {d["reason"] for f in frames for d in f["schedule"]["decisions"]}
    assert reasons == {"toy_due", "toy_wait"}
    report = replay_run(tmp_path)
    assert report.decisions > 0 and report.mismatches == []
    # The replay can tell it apart from a built-in with another rule.
    assert replay_run(tmp_path, {"Tracker.Scheduler": "interval",
                                 "Tracker.Interval": 2}).mismatches


def test_the_config_takes_its_schedulers_from_the_registry(toy):
    assert "toy" in scheduler_names()
    assert load_config(None).with_overrides({"Tracker.Scheduler": "toy"})["Tracker.Scheduler"] \
        == "toy"
    with pytest.raises(ConfigError, match=r"one of buffer, interval, every_frame, adaptive, toy"):
        load_config(None).with_overrides({"Tracker.Scheduler": "dragon"})


def test_an_unregistered_scheduler_is_refused_again(tud_campus, yolox_model):
    assert "toy" not in scheduler_names()
    with pytest.raises(ConfigError, match="'Tracker.Scheduler' must be one of"):
        load_config(None).with_overrides({"Tracker.Scheduler": "toy"})
    with pytest.raises(ValueError, match="registered already"):
        register(SchedulerSpec("interval", "again", lambda settings: EveryThirdFrame()))


def test_every_built_in_spec_names_real_settings_and_its_longest_gap():
    config = load_config(None).with_overrides({"Tracker.Interval": 5,
                                               "Tracker.Adaptive.MaxInterval": 7,
                                               "Source.BufferSize": 20})
    gaps = {name: scheduler_spec(name).longest_gap(config.settings)
            for name in scheduler_names()}
    assert gaps == {"buffer": 20, "interval": 5, "every_frame": 1, "adaptive": 7}
    assert [name for name in scheduler_names() if scheduler_spec(name).every_frame] == \
        ["every_frame"]
    for name in scheduler_names():
        spec = scheduler_spec(name)
        assert set(spec.keys) | ({spec.gap_key} - {None}) <= set(KEYS), name
        assert spec.build(config.settings).name == name
