"""MOTA/IDF1 regression on real data: the default configuration on TUD-Campus.

Floors are the values measured when they were set minus 2 points (see
docs/accuracy.md); the detector is the real YOLOX-nano, the metrics motmetrics.
"""

from __future__ import annotations

import pytest

from objecttracker.evaluation.accuracy_table import evaluate
from tests.conftest import shared_path

# (interval, look-ahead) -> (MOTA floor, IDF1 floor) with the shipped defaults (YOLOX-nano's
# calibrated thresholds, the appearance cue, RecoveryFrames 8; floors set 2026-12-21 and still
# held with re-identification and the 0.3 / 0.65 profile, 2026-12-22); measured then
# 67.4/77.5 (every frame), 64.9/78.6 (interval 4), 73.5/84.7 (interval 4 with
# Tracker.Lookahead, the default)
FLOORS = {(1, False): (0.654, 0.755), (4, False): (0.629, 0.766), (4, True): (0.715, 0.827)}


@pytest.mark.parametrize("interval, lookahead", sorted(FLOORS))
def test_tud_campus_accuracy_floor(interval: int, lookahead: bool) -> None:
    sequence = shared_path("data", "mot15", "TUD-Campus")
    metrics = evaluate(str(sequence), str(sequence / "gt" / "gt.txt"), "MEDIANFLOW", interval,
                       {"Network.Model": str(shared_path("models", "yolox_nano.onnx")),
                        "Tracker.Lookahead": lookahead})
    mota_floor, idf1_floor = FLOORS[(interval, lookahead)]
    assert metrics["mota"] >= mota_floor, metrics
    assert metrics["idf1"] >= idf1_floor, metrics
