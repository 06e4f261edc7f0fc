"""Identity on every frame, on real frames: ID switches counted by motmetrics.

Every frame a detection is what live mode runs when the machine keeps up, so it is the
identity users see most.  The counts below are what the shipped configuration measured
(``Tracker.Scheduler: every_frame``, YOLOX-nano, measured by these tests' runs);
each test allows a small margin, and checks that the appearance cue is what keeps them
that low.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from objecttracker.evaluation.accuracy_table import evaluate
from tests.conftest import demo_video, shared_path

# sequence -> (ID switches, IDF1) measured with the shipped defaults, and with
# Tracker.Appearance 0 (overlap alone)
MEASURED = {"TUD-Campus": {"default": (0, 0.831), "no_cue": (2, 0.713)},
            "PETS09-S2L1": {"default": (12, 0.818), "no_cue": (19, 0.753)}}
SWITCH_MARGIN = 2
IDF1_MARGIN = 0.02


def sequence_paths(name: str) -> tuple[Path, Path]:
    """(frames, GT) of a shared sequence; PETS09-S2L1's frames are the demo video."""
    folder = shared_path("data", "mot15", name)
    source = demo_video() if name == "PETS09-S2L1" else folder
    return source, folder / "gt" / "gt.txt"


def every_frame(name: str, **overrides: object) -> dict[str, float]:
    source, gt = sequence_paths(name)
    values = {"Network.Model": str(shared_path("models", "yolox_nano.onnx")),
              "Tracker.Scheduler": "every_frame", **overrides}
    return evaluate(str(source), str(gt), "MEDIANFLOW", 1, values)


@functools.cache
def every_frame_default(name: str) -> dict[str, float]:
    """:func:`every_frame` with the defaults, run once per sequence for both tests (a
    batch every-frame run gives the same figures each time)."""
    return every_frame(name)


@pytest.mark.parametrize("name", sorted(MEASURED))
def test_every_frame_id_switches_stay_at_the_measured_count(name: str) -> None:
    switches, idf1 = MEASURED[name]["default"]
    metrics = every_frame_default(name)
    assert metrics["num_switches"] <= switches + SWITCH_MARGIN, metrics
    assert metrics["idf1"] >= idf1 - IDF1_MARGIN, metrics


@pytest.mark.parametrize("name", sorted(MEASURED))
def test_without_the_appearance_cue_identity_is_weaker(name: str) -> None:
    """The same run with Tracker.Appearance 0 loses identities the cue keeps."""
    with_cue = every_frame_default(name)
    without = every_frame(name, **{"Tracker.Appearance": 0.0})
    switches, idf1 = MEASURED[name]["no_cue"]
    assert abs(without["num_switches"] - switches) <= SWITCH_MARGIN, without
    assert abs(without["idf1"] - idf1) <= IDF1_MARGIN, without
    assert with_cue["idf1"] > without["idf1"], (with_cue, without)
