"""MOTA/IDF1 regression on real data: the default configuration on TUD-Campus.

Floors are the values measured when they were set minus 2 points (see
docs/accuracy.md); the detector is the real YOLOX-nano, the metrics motmetrics.
"""

from __future__ import annotations

import pytest

from evaluation.accuracy_table import evaluate
from tests.conftest import shared_path

# interval -> (MOTA floor, IDF1 floor); measured 65.2/67.2 (every frame), 66.0/79.3 (4)
FLOORS = {1: (0.632, 0.652), 4: (0.640, 0.773)}


@pytest.mark.parametrize("interval", sorted(FLOORS))
def test_tud_campus_accuracy_floor(interval: int) -> None:
    sequence = shared_path("data", "mot15", "TUD-Campus")
    shared_path("models", "yolox_nano.onnx")
    metrics = evaluate(str(sequence), str(sequence / "gt" / "gt.txt"), "MEDIANFLOW", interval,
                       {"Network.Model": str(shared_path("models", "yolox_nano.onnx"))})
    mota_floor, idf1_floor = FLOORS[interval]
    assert metrics["mota"] >= mota_floor, metrics
    assert metrics["idf1"] >= idf1_floor, metrics
