"""Per-model thresholds: switching ``Network.Model`` alone gives a sound tracker."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from objecttracker.evaluation.accuracy_table import evaluate
from objecttracker.network.profiles import GENERIC, PROFILES_FILE, profile_for
from objecttracker.pipeline.config import load_config, score_thresholds
from tests.conftest import shared_path

SHIPPED = {entry["name"]: entry
           for entry in yaml.safe_load(PROFILES_FILE.read_text(encoding="utf-8"))["models"]}
# model -> TUD-Campus every-frame MOTA with its profile, held out by the calibration (docs/detectors.md
# #per-model-thresholds); the floor is 2 points under it
TUD_MOTA = {"nanodet_m_320.onnx": 0.699, "fastestdet_352.onnx": 0.691}


def config_for(model: Path, **values: object):
    return load_config(None).with_overrides({"Network.Model": str(model), **values})


@pytest.mark.parametrize("name", ["yolox_nano.onnx", "nanodet_m_320.onnx", "fastestdet_352.onnx"])
def test_switching_only_the_model_takes_its_calibrated_thresholds(name: str) -> None:
    model = shared_path("models", name)
    entry = SHIPPED[name]
    assert score_thresholds(config_for(model)) == (entry["confidence"], entry["high_score"])
    assert profile_for(model, "auto").origin == f"model {name}"


def test_an_explicit_setting_wins_over_the_profile() -> None:
    model = shared_path("models", "nanodet_m_320.onnx")
    entry = SHIPPED["nanodet_m_320.onnx"]
    assert score_thresholds(config_for(model, **{"Network.Confidence": 0.42})) == \
        (0.42, entry["high_score"])
    assert score_thresholds(config_for(
        model, **{"Network.Confidence": 0.2, "Tracker.HighScore": 0.9})) == (0.2, 0.9)


def test_an_unknown_file_falls_back_to_its_architecture_then_to_generic(tmp_path: Path) -> None:
    """A model file not in the table (another export, here: one byte added) takes its
    named architecture's entry; with ``auto`` nothing is known, so the generic pair."""
    other = tmp_path / "my_nanodet.onnx"
    shutil.copyfile(shared_path("models", "nanodet_m_320.onnx"), other)
    with open(other, "ab") as handle:
        handle.write(b"\0")
    entry = SHIPPED["nanodet_m_320.onnx"]
    named = profile_for(other, "nanodet")
    assert (named.confidence, named.high_score, named.origin) == \
        (entry["confidence"], entry["high_score"], "architecture nanodet")
    assert profile_for(other, "auto") == GENERIC


@pytest.mark.parametrize("name", sorted(TUD_MOTA))
def test_another_model_with_its_profile_tracks_soundly(name: str) -> None:
    """Only Network.Model changes: every-frame MOTA on TUD-Campus stays at what the
    calibration measured, and beats the same model on YOLOX-nano's thresholds."""
    sequence = shared_path("data", "mot15", "TUD-Campus")
    model = shared_path("models", name)
    run = {"Network.Model": str(model), "Tracker.Scheduler": "every_frame"}
    own = evaluate(str(sequence), str(sequence / "gt" / "gt.txt"), "MEDIANFLOW", 1, run)
    yolox = SHIPPED["yolox_nano.onnx"]
    borrowed = evaluate(str(sequence), str(sequence / "gt" / "gt.txt"), "MEDIANFLOW", 1,
                        {**run, "Network.Confidence": yolox["confidence"],
                         "Tracker.HighScore": yolox["high_score"]})
    assert own["mota"] >= TUD_MOTA[name] - 0.02, own
    assert own["mota"] > borrowed["mota"], (own, borrowed)
