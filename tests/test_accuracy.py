"""MOTA/IDF1 regression on real data: the default configuration on TUD-Campus.

Floors are the values measured when they were set minus 2 points (see
docs/accuracy.md); the detector is the real YOLOX-nano, the metrics motmetrics.
"""

from __future__ import annotations

import pytest

from objecttracker.evaluation.accuracy_table import evaluate
from tests.conftest import shared_path

# (interval, look-ahead) -> (MOTA floor, IDF1 floor) with the default Tracker.IouBuffer
# 0.5; measured 65.5/64.9 (every frame), 66.0/79.3 (interval 4), 71.0/83.2 (interval 4
# with Tracker.Lookahead, the default)
FLOORS = {(1, False): (0.635, 0.629), (4, False): (0.640, 0.773), (4, True): (0.690, 0.812)}


@pytest.mark.parametrize("interval, lookahead", sorted(FLOORS))
def test_tud_campus_accuracy_floor(interval: int, lookahead: bool) -> None:
    sequence = shared_path("data", "mot15", "TUD-Campus")
    metrics = evaluate(str(sequence), str(sequence / "gt" / "gt.txt"), "MEDIANFLOW", interval,
                       {"Network.Model": str(shared_path("models", "yolox_nano.onnx")),
                        "Tracker.Lookahead": lookahead})
    mota_floor, idf1_floor = FLOORS[(interval, lookahead)]
    assert metrics["mota"] >= mota_floor, metrics
    assert metrics["idf1"] >= idf1_floor, metrics
