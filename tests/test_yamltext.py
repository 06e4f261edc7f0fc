"""The direct YAML writer of frame records writes PyYAML's text, or declines.

Real records from pipeline runs on TUD-Campus (every scheduler's decisions, the input-
size ladder's network record, live drops) must take the fast path and match
``yaml.dump`` byte for byte; seeded random records with awkward strings and numbers
must either match or be declined (then :func:`dump_yaml` falls back to PyYAML).
"""

from __future__ import annotations

import random

import pytest
import yaml

from objecttracker.logger.folder import SAFE_DUMPER, dump_yaml
from objecttracker.logger.yamltext import block_yaml
from objecttracker.pipeline.config import load_config
from objecttracker.pipeline.runner import Pipeline


def pyyaml(record: dict) -> str:
    return yaml.dump(record, Dumper=SAFE_DUMPER, sort_keys=False)


@pytest.fixture
def frame_records(tud_campus, yolox_model) -> list[dict]:
    base = {"Source.Path": str(tud_campus), "Network.Model": str(yolox_model),
            "Logger.Status": False}
    records: list[dict] = []
    runs = [({"Tracker.Scheduler": "every_frame"}, False), ({}, False),
            ({"Tracker.Scheduler": "adaptive"}, False), ({"Tracker.Scheduler": "buffer"}, False),
            ({"Network.InputSize": "auto", "Tracker.TargetFps": 50}, False),
            ({"Source.Fps": 400, "Source.BufferSize": 2}, True)]  # live: frames dropped
    for overrides, realtime in runs:
        results: list = []
        config = load_config(None).with_overrides({**base, **overrides})
        Pipeline(config, realtime=realtime).run([results.append])
        records += [r.as_dict() for r in results]
    return records


def test_real_frame_records_take_the_fast_path_with_pyyaml_s_text(frame_records) -> None:
    kinds = {"schedule": 0, "decisions": 0, "input_side": 0, "drop_reason": 0}
    for record in frame_records:
        assert block_yaml(record) == pyyaml(record), record["frame"]
        decisions = record.get("schedule", {}).get("decisions", ())
        for key in kinds:
            kinds[key] += key in record or key in record.get("schedule", {}) or \
                any(key in d for d in decisions)
    assert all(kinds.values()), kinds  # every kind of record was among them
    assert yaml.safe_load(dump_yaml(frame_records[-1])) == frame_records[-1]


@pytest.mark.parametrize("value", [
    "yes", "No", "on", "OFF", "null", "NULL", "", " lead", "trail ", "two  spaces",
    "a: b", "a #b", "-dash", "1abc", ".inf", "quote'", 'dq"', "ünï", "tab\tx", "x" * 90,
    (1, 2), {1, 2}, b"bytes", 3 + 1j])
def test_values_pyyaml_quotes_or_cannot_write_are_declined(value) -> None:
    assert block_yaml({"key": value}) is None
    assert block_yaml({"key": [value]}) is None


@pytest.mark.parametrize("record", [
    {}, {"a": {}}, {"a": []}, {"a": [[]]}, {"a": [{}]}, {"a": None, "b": True, "c": False},
    {"f": [0.0, -0.0, 1e-05, 1e16, 2.5e-300, float("inf"), float("-inf"), float("nan")]},
    {"i": [0, -7, 10 ** 20]}, {"costs": {320: 7.184, 416: 12.769}},
    {"nest": [[1, 2], [3, [4, 5]], [{"x": 1, "y": [2]}]]},
    {"label": "traffic light", "class": "Person_sitting", "v": "end_of_stream"},
    {"deep": {"er": {"still": [{"a": {"b": [1]}}]}}}])
def test_edge_cases_match_pyyaml(record) -> None:
    text = block_yaml(record)
    assert text is not None and text == pyyaml(record)


ALPHABET = "abcXYZ019_.- :#'\"yesnoNULL\tü"


def random_value(rng: random.Random, depth: int):
    roll = rng.random()
    if depth < 3 and roll < 0.2:
        return {random_key(rng): random_value(rng, depth + 1) for _ in range(rng.randint(0, 3))}
    if depth < 3 and roll < 0.4:
        return [random_value(rng, depth + 1) for _ in range(rng.randint(0, 3))]
    return rng.choice([
        lambda: rng.choice([None, True, False]),
        lambda: rng.randint(-10 ** 6, 10 ** 6),
        lambda: round(rng.uniform(-1e4, 1e4), rng.randint(0, 6)),
        lambda: rng.choice([1e-7, 3e21, float("inf"), float("nan"), -0.0]),
        lambda: "".join(rng.choice(ALPHABET) for _ in range(rng.randint(0, 12))),
        lambda: rng.choice(["yes", "off", "Null", "person", "a b", "car-2", "v1.5"]),
    ])()


def random_key(rng: random.Random):
    return rng.choice([lambda: rng.randint(0, 999), lambda: rng.choice(
        ["frame", "box", "reason", "yes", "a b", "k:v", "", "x_1"])])()


def test_random_records_match_pyyaml_or_are_declined() -> None:
    rng = random.Random(17)
    taken = 0
    for _ in range(3000):
        record = {random_key(rng): random_value(rng, 0) for _ in range(rng.randint(1, 4))}
        text = block_yaml(record)
        if text is not None:
            taken += 1
            assert text == pyyaml(record), record
        assert dump_yaml(record) == pyyaml(record)
    assert taken > 300  # the fast path was exercised, not only the fallback
