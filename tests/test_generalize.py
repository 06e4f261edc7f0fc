"""Identity on the variants a new camera gives (bench.generalize), on real frames.

Each sequence is materialised as a variant (half the frame rate, half the size) the
way ``python -m bench.generalize`` does, and the shipped configuration runs over it
with the real YOLOX-nano.  The floors are what the protocol measured
(docs/results/generalize.md) less a small margin.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from bench.generalize import VARIANTS, materialize
from objecttracker.evaluation.calibrate import Fit, Trial
from objecttracker.evaluation.calibrate import main as calibrate_main
from objecttracker.evaluation.datasets import find_sequences, load_gt, load_results, prepare
from objecttracker.evaluation.metrics import accumulate, clear_metrics
from objecttracker.evaluation.mot import run_sequence
from objecttracker.pipeline.config import load_config
from tests.conftest import demo_video, shared_path

MARGIN = 0.02
#: TUD-Campus's person 4 walks behind the pair in front from about frame 8 to 56 (at
#: half the rate: 4 to 28) and comes out again.
OCCLUDED = 4


def variant(tmp_path_factory: pytest.TempPathFactory, name: str, kind: str) -> Path:
    """A variant of a shared sequence, materialised once per test session."""
    data = shared_path("data", "mot15")
    video_dir = str(demo_video().parent) if name == "PETS09-S2L1" else None
    seq = find_sequences(data, [name], video_dir=video_dir)[0]
    return materialize(seq, VARIANTS[kind], tmp_path_factory.mktemp("variants"))


def run(folder: Path, tmp_path: Path, **overrides: object) -> Path:
    """The shipped configuration (with ``overrides``) over a variant; its result file."""
    seq = find_sequences(folder)[0]
    config = load_config(None).with_overrides(
        {"Network.Model": str(shared_path("models", "yolox_nano.onnx")),
         "Logger.Status": False, **overrides})
    results = tmp_path / f"{folder.name}.txt"
    run_sequence(seq, config, progress=False, results_path=results)
    return results


def ids_of(folder: Path, results: Path, gt_id: int) -> list[int]:
    """The track IDs that motmetrics matched to one GT person, in order of appearance."""
    gt, hyp = prepare(load_gt(folder / "gt" / "gt.txt", "MOT15"), load_results(results),
                      "MOT15")
    events = accumulate(gt, hyp, 0.5).mot_events
    matched = events[(events.OId == gt_id) & events.Type.isin(["MATCH", "SWITCH"])]
    return list(dict.fromkeys(int(h) for h in matched.HId))


@pytest.fixture(scope="module")
def tud_half_rate(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return variant(tmp_path_factory, "TUD-Campus", "half-rate")


def test_the_occluded_person_comes_back_under_its_own_id(tud_half_rate: Path,
                                                         tmp_path: Path) -> None:
    results = run(tud_half_rate, tmp_path)
    assert len(ids_of(tud_half_rate, results, OCCLUDED)) == 1


def test_without_reidentification_the_occluded_person_gets_a_new_id(
        tud_half_rate: Path, tmp_path: Path) -> None:
    results = run(tud_half_rate, tmp_path, **{"Tracker.ReidSimilarity": 0.0})
    assert len(ids_of(tud_half_rate, results, OCCLUDED)) > 1


# (sequence, variant) -> (MOTA, IDF1) of the shipped defaults (docs/results/generalize.md)
FLOORS = {("TUD-Campus", "half-rate"): (0.742, 0.824),
          ("PETS09-S2L1", "half-size"): (0.823, 0.774)}


@pytest.mark.parametrize("name, kind", sorted(FLOORS))
def test_the_default_holds_its_accuracy_on_a_variant(
        tmp_path_factory: pytest.TempPathFactory, tmp_path: Path, name: str, kind: str) -> None:
    folder = variant(tmp_path_factory, name, kind)
    metrics = clear_metrics(folder / "gt" / "gt.txt", run(folder, tmp_path))
    mota, idf1 = FLOORS[(name, kind)]
    assert metrics["mota"] >= mota - MARGIN, metrics
    assert metrics["idf1"] >= idf1 - MARGIN, metrics


def test_variants_keep_the_frames_and_scale_the_ground_truth(tud_half_rate: Path,
                                                             tmp_path_factory) -> None:
    native = shared_path("data", "mot15", "TUD-Campus")
    assert len(list((tud_half_rate / "img1").glob("*.jpg"))) == 36  # frames 1, 3, ..., 71
    assert "frameRate=12.5" in (tud_half_rate / "seqinfo.ini").read_text()
    source = np.loadtxt(native / "gt" / "gt.txt", delimiter=",")
    halved = np.loadtxt(tud_half_rate / "gt" / "gt.txt", delimiter=",")
    assert np.array_equal(halved[halved[:, 0] == 2, 1:6], source[source[:, 0] == 3, 1:6])
    small = variant(tmp_path_factory, "TUD-Campus", "half-size")
    scaled = np.loadtxt(small / "gt" / "gt.txt", delimiter=",")
    assert np.allclose(scaled[:, 2:6], source[:, 2:6] / 2, atol=0.01)
    shifted = variant(tmp_path_factory, "TUD-Campus", "shift-2")  # from frame 3 on
    assert len(list((shifted / "img1").glob("*.jpg"))) == 69
    assert "frameRate=25" in (shifted / "seqinfo.ini").read_text()
    moved = np.loadtxt(shifted / "gt" / "gt.txt", delimiter=",")
    assert np.array_equal(moved[moved[:, 0] == 1, 1:6], source[source[:, 0] == 3, 1:6])
    assert moved[:, 0].max() == 69
    first = cv2.imread(str(shifted / "img1" / "000001.jpg")).astype(float)
    originals = [cv2.imread(str(native / "img1" / f"{n:06d}.jpg")).astype(float) for n in (1, 3)]
    assert np.abs(first - originals[1]).mean() < np.abs(first - originals[0]).mean()


def test_calibrate_reports_held_out_figures_on_real_frames(
        tmp_path_factory: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str]) -> None:
    """Fitted on TUD-Campus's first half, reported on its second half."""
    seq = find_sequences(shared_path("data", "mot15"), ["TUD-Campus"])[0]
    cache = tmp_path_factory.mktemp("calibrate")
    for kind in ("first-half", "second-half"):
        materialize(seq, VARIANTS[kind], cache)
    status = calibrate_main([str(shared_path("models", "yolox_nano.onnx")), "--data",
                             str(cache), "--seqs", "TUD-Campus_first-half",
                             "TUD-Campus_second-half", "--confidences", "0.3",
                             "--high-scores", "0.65", "0.8"])
    captured = capsys.readouterr()
    out = captured.out
    assert status == 0 or "refused" in captured.err
    assert "held out (worst)" in out and "best on TUD-Campus_first-half" in out
    rows = [line for line in out.splitlines() if line.startswith("| 0.3 |")]
    assert len(rows) == 2 and all(line.count("/") == 2 for line in rows), out


def trial(confidence: float, high: float, fit: float, held: float) -> Trial:
    return Trial(confidence, high, {"A": (fit, fit), "B": (held, held), "C": (held + 5, 99)})


def test_a_fit_worse_held_out_than_the_generic_thresholds_is_refused() -> None:
    generic = trial(0.3, 0.65, fit=60.0, held=70.0)
    overfit = Fit([trial(0.5, 0.8, fit=80.0, held=65.0), generic], "A", ["B", "C"])
    assert overfit.best.objective(["B", "C"]) == 65.0  # the worst held-out sequence
    assert "70.0" in (overfit.refused() or "")
    sound = Fit([trial(0.5, 0.8, fit=80.0, held=71.0), generic], "A", ["B", "C"])
    assert sound.refused() is None
