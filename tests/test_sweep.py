"""Sweeps: the sweep file, the grid, and the same ranking on the process pool and on Ray.

The example sweep ``evaluation/sweeps/tud_trackers.yml`` (8 configurations: visual
tracker × detection interval on TUD-Campus) runs once on a 2-process pool through the
CLI and once on a local 2-CPU Ray instance; with the deterministic ``interval``
scheduler both rank the configurations identically, with identical MOTA.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from objecttracker.evaluation import sweep
from tests.conftest import REPO_ROOT, shared_path

EXAMPLE = REPO_ROOT / "evaluation" / "sweeps" / "tud_trackers.yml"
MAX_FRAMES = 32  # of TUD-Campus' 71, to keep the two runs short


def _short_copy(tmp_path: Path) -> Path:
    """The example sweep with absolute paths and fewer frames, written to tmp_path."""
    tree = yaml.safe_load(EXAMPLE.read_text())
    tree["data"] = str(shared_path("data", "mot15"))
    tree["set"]["Source.MaxFrames"] = MAX_FRAMES
    tree["set"]["Network.Model"] = str(shared_path("models", "yolox_nano.onnx"))
    path = tmp_path / "sweep.yml"
    path.write_text(yaml.safe_dump(tree))
    return path


def test_spec_grid_and_relative_paths(tmp_path: Path) -> None:
    spec = sweep.load_spec(EXAMPLE)
    assert spec.data == (REPO_ROOT.parent / "shared" / "data" / "mot15")
    configs = sweep.configurations(spec)
    assert len(configs) == 8
    assert configs[0].labels == {"Tracker.Type": "MEDIANFLOW", "Tracker.Interval": "2"}
    assert configs[-1].overrides["Tracker.Type"] == "NONE"
    grouped = tmp_path / "grouped.yml"
    grouped.write_text(
        "data: data\n"
        "grid:\n"
        "  Network:\n"
        "    - {name: a, Network.Model: models/a.onnx, Network.Confidence: 0.4}\n"
        "    - {Network.Model: /abs/b.onnx, Network.Confidence: 0.5}\n"
        "  Tracker.Interval: [1, 8]\n")
    spec = sweep.load_spec(grouped)
    configs = sweep.configurations(spec)
    assert [c.labels["Network"] for c in configs[::2]] == [
        "a", "Model=/abs/b.onnx,Confidence=0.5"]
    assert configs[0].overrides["Network.Model"] == str(tmp_path / "models" / "a.onnx")
    assert configs[3].overrides == {"Network.Model": "/abs/b.onnx", "Network.Confidence": 0.5,
                                    "Tracker.Interval": 8}


@pytest.mark.parametrize("text, message", [
    ("grid: {}\n", "'data'"),
    ("data: x\ngrids: {}\n", "unknown key"),
    ("data: x\ngrid: {Tracker.Interval: 4}\n", "non-empty list"),
    ("data: x\ngrid: {Tracker.Interval: [0]}\n", "Tracker.Interval"),
    ("data: x\ngrid: {Tracker.Bogus: [1]}\n", "unknown key 'Tracker.Bogus'"),
])
def test_bad_sweep_files(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yml"
    path.write_text(text)
    with pytest.raises(Exception, match=message):
        sweep.configurations(sweep.load_spec(path))


def test_bad_metric_is_refused(tmp_path: Path, capsys) -> None:
    assert sweep.main([str(EXAMPLE), "--metric", "motx"]) == 2
    assert "unknown metric 'motx'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def pool_ranking(tmp_path_factory) -> list[dict]:
    tmp = tmp_path_factory.mktemp("sweep")
    out = tmp / "out"
    assert sweep.main([str(_short_copy(tmp)), "--workers", "2", "--threads", "1", "--output", str(out),
                       "--no-progress"]) == 0
    return json.loads((out / "sweep.json").read_text())["ranking"]


def test_pool_sweep_runs_every_configuration(pool_ranking: list[dict]) -> None:
    assert len(pool_ranking) == 8
    assert sorted(r["config"] for r in pool_ranking) == list(range(1, 9))
    motas = [r["metrics"]["mota"] for r in pool_ranking]
    assert motas == sorted(motas, reverse=True)
    for row in pool_ranking:
        assert row["sequences"] == ["TUD-Campus"]
        assert row["metrics"]["fps_pipeline"] > 0 and row["metrics"]["frames_out"] == MAX_FRAMES
        assert row["metrics"]["hota"] > 0.2 and row["metrics"]["ap"] > 0.2


def test_ray_sweep_ranks_the_same(pool_ranking: list[dict], tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    spec = sweep.load_spec(_short_copy(tmp_path))
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        outcome = sweep.run_sweep(spec, progress=False, threads=1)  # as the pool's 2 workers
    finally:
        ray.shutdown()
    assert outcome.backend.startswith("ray")
    assert [r["config"] for r in outcome.ranked] == [r["config"] for r in pool_ranking]
    assert [r["metrics"]["mota"] for r in outcome.ranked] == pytest.approx(
        [r["metrics"]["mota"] for r in pool_ranking], abs=1e-12)
