"""MOTChallenge evaluation: metrics validated against published values, the devkit's
MOT17 filtering on a hand-built fixture, dataset discovery, and the CLI end to end.

The VOC all-points AP itself is tested on a hand-computed case in tests/test_ap.py
(``test_hand_computed_case``); here only its use in the detection table is checked.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from objecttracker.evaluation import mot
from objecttracker.evaluation.datasets import (find_sequences, load_gt, load_results, load_sequence,
                                 prepare)
from objecttracker.evaluation.metrics import combine, score_sequence
from tests.conftest import REPO_ROOT, shared_path

REFERENCE_SEQS = ["TUD-Campus", "TUD-Stadtmitte"]
# expected_metrics.json's py-motmetrics columns -> our flat names
REFERENCE_NAMES = {
    "idf1": "idf1", "idp": "idp", "idr": "idr", "recall": "recall", "precision": "precision",
    "num_unique_objects": "gt_ids", "mostly_tracked": "mt", "partially_tracked": "pt",
    "mostly_lost": "ml", "num_false_positives": "fp", "num_misses": "fn",
    "num_switches": "ids", "num_fragmentations": "fm", "mota": "mota",
    "motp": "motp_dist",  # py-motmetrics' motp is the mean 1 - IoU distance
}


@pytest.fixture(scope="module")
def reference() -> tuple[dict, dict, dict]:
    root = shared_path("data", "motmetrics-reference")
    expected = json.loads((root / "expected_metrics.json").read_text())
    scores = {}
    for name in REFERENCE_SEQS:
        gt, hyp = prepare(load_gt(root / name / "gt.txt", "MOT15"),
                          load_results(root / name / "test.txt"), "MOT15")
        scores[name] = score_sequence(name, gt, hyp)
    return expected, scores, combine(scores[n] for n in REFERENCE_SEQS)


@pytest.mark.parametrize("row", REFERENCE_SEQS + ["OVERALL"])
def test_clear_and_identity_match_py_motmetrics(reference, row: str) -> None:
    expected, scores, overall = reference
    table = expected["py-motmetrics_test_expected"]
    values = dict(zip(table["columns"], table["rows"][row]))
    ours = overall if row == "OVERALL" else scores[row].metrics
    for column, value in values.items():
        assert ours[REFERENCE_NAMES[column]] == pytest.approx(value, abs=1e-3), column


@pytest.mark.parametrize("name", REFERENCE_SEQS)
def test_motchallenge_conventions_match_the_matlab_devkit(reference, name: str) -> None:
    expected, scores, _ = reference
    devkit = expected["matlab_devkit"][name]
    m = scores[name].metrics
    assert m["motp"] == pytest.approx(1 - m["motp_dist"])
    for ours, theirs in [("mota", "MOTA"), ("motp", "MOTP"), ("idf1", "IDF1"), ("idp", "IDP"),
                         ("idr", "IDR")]:
        assert round(100 * m[ours], 1) == pytest.approx(devkit[theirs], abs=0.051), ours
    for ours, theirs in [("mt", "MT"), ("pt", "PT"), ("ml", "ML"), ("fp", "FP"),
                         ("fn", "FN"), ("ids", "IDs"), ("fm", "FM")]:
        assert m[ours] == devkit[theirs], ours


def test_combined_hota_matches_trackeval(reference) -> None:
    expected, _, overall = reference
    published = expected["mmtracking_trackeval"]["combined_TUD-Campus+TUD-Stadtmitte"]
    assert overall["hota"] == pytest.approx(published["HOTA"], abs=0.005)
    assert overall["idf1"] == pytest.approx(published["IDF1"], abs=1e-3)
    assert overall["idp"] == pytest.approx(published["IDP"], abs=1e-3)
    assert overall["mota"] == pytest.approx(published["MOTA"], abs=1e-3)
    assert overall["ids"] == published["IDs"]
    assert 0 < overall["deta"] < 1 and 0 < overall["assa"] < 1
    # HOTA is the geometric mean of DetA and AssA at each alpha, so close to theirs
    assert overall["hota"] == pytest.approx(math.sqrt(overall["deta"] * overall["assa"]),
                                            abs=0.01)


# --------------------------------------------------------------------------- MOT17 fixture

def _box(x: float, y: float, w: float = 40, h: float = 100) -> list[float]:
    return [x, y, w, h]


def mot17_fixture(root: Path, name: str = "MOT17-99-FRCNN", length: int = 6) -> tuple[Path, str]:
    """A 6-frame MOT17-format sequence (``gt`` with conf/class/visibility) and results.

    Counted GT: pedestrians 1, 2 (frames 1-6) and 10 (frames 4-6): 15 boxes. Hypotheses:
    101 on 1 and 102 -> 103 on 2 (12 TP, one ID switch; 10 is missed: 3 FN); on the
    static person (104), the distractor (105, its GT conf 0), the person on a vehicle
    (107) and the reflection in frames 2-3 (106): removed, neither TP nor FP; 106 in
    frames 4-5 overlaps the reflection with IoU < 0.5: 2 FP; on the car (108, class 3
    is not a distractor): 6 FP; on a pedestrian whose GT conf is 0 (109): 2 FP.
    So FP 10, FN 3, IDs 1, MOTA 1 - 14/15.
    """
    seq = root / name
    (seq / "gt").mkdir(parents=True)
    (seq / "seqinfo.ini").write_text(
        f"[Sequence]\nname={name}\nimDir=img1\nframeRate=30\nseqLength={length}\n"
        "imWidth=1920\nimHeight=1080\nimExt=.jpg\n")
    gt: list[list[float]] = []
    hyp: list[list[float]] = []

    def g(f: int, i: int, box: list[float], conf: int, cls: int) -> None:
        gt.append([f, i, *box, conf, cls, 1.0])

    def h(f: int, i: int, box: list[float]) -> None:
        hyp.append([f, i, *box, 0.9, -1, -1, -1])

    for f in range(1, length + 1):
        g(f, 1, _box(10 + 5 * f, 10), 1, 1)
        h(f, 101, _box(12 + 5 * f, 12))
        g(f, 2, _box(200, 20), 1, 1)
        h(f, 102 if f <= 3 else 103, _box(202, 22))
        g(f, 4, _box(400, 30), 1, 7)
        h(f, 104, _box(402, 30))
        if f <= 3:
            g(f, 5, _box(500, 30), 0, 8)
            h(f, 105, _box(501, 31))
        if 2 <= f <= 5:
            g(f, 6, _box(600, 200), 1, 12)
            h(f, 106, _box(602, 200) if f <= 3 else _box(625, 200))
        g(f, 7, _box(700, 30), 0, 2)
        h(f, 107, _box(700, 32))
        g(f, 8, _box(800, 200, 100, 60), 0, 3)
        h(f, 108, _box(800, 200, 100, 60))
        g(f, 9, _box(900, 30), 0, 1)
        if f <= 2:
            h(f, 109, _box(900, 30))
        if f >= 4:
            g(f, 10, _box(300, 300), 1, 1)

    def text(rows: list[list[float]]) -> str:
        return "".join(",".join(f"{v:g}" for v in row) + "\n" for row in rows)

    (seq / "gt" / "gt.txt").write_text(text(gt))
    return seq, text(hyp)


def test_mot17_distractors_are_neither_counted_nor_penalised(tmp_path: Path) -> None:
    folder, results = mot17_fixture(tmp_path / "data")
    (tmp_path / "res.txt").write_text(results)
    seq = load_sequence(folder)
    assert seq.benchmark == "MOT17"
    score = mot.evaluate_sequence(seq, load_results(tmp_path / "res.txt"))
    m = score.metrics
    assert (m["gt_boxes"], m["fp"], m["fn"], m["ids"]) == (15, 10, 3, 1)
    assert m["mota"] == pytest.approx(1 - 14 / 15)
    assert (m["det_tp"], m["det_fp"], m["det_gt"]) == (12, 10, 15)
    # As MOT15 (no filtering) every GT row and every hypothesis would count.
    loose = mot.evaluate_sequence(load_sequence(folder, benchmark="MOT15"),
                                  load_results(tmp_path / "res.txt")).metrics
    assert loose["gt_boxes"] > 15


def test_mot17_filtering_equals_trackeval_reading_the_files(tmp_path: Path) -> None:
    """TrackEval's own MotChallenge2DBox (file reader + devkit preprocessing) agrees."""
    trackeval = pytest.importorskip("trackeval")
    folder, results = mot17_fixture(tmp_path / "gt")
    data = tmp_path / "trackers" / "ours" / "data"
    data.mkdir(parents=True)
    (data / f"{folder.name}.txt").write_text(results)
    evaluator = trackeval.Evaluator({
        "USE_PARALLEL": False, "PRINT_RESULTS": False, "PRINT_CONFIG": False,
        "TIME_PROGRESS": False, "OUTPUT_SUMMARY": False, "OUTPUT_DETAILED": False,
        "PLOT_CURVES": False, "DISPLAY_LESS_PROGRESS": True})
    dataset = trackeval.datasets.MotChallenge2DBox({
        "GT_FOLDER": str(tmp_path / "gt"), "TRACKERS_FOLDER": str(tmp_path / "trackers"),
        "BENCHMARK": "MOT17", "SKIP_SPLIT_FOL": True, "SEQ_INFO": {folder.name: 6},
        "PRINT_CONFIG": False})
    metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR(), trackeval.metrics.Identity()]
    res, _ = evaluator.evaluate([dataset], metrics)
    theirs = res["MotChallenge2DBox"]["ours"][folder.name]["pedestrian"]
    ours = mot.evaluate_sequence(load_sequence(folder), load_results(data / f"{folder.name}.txt"))
    m = ours.metrics
    assert m["hota"] == pytest.approx(float(np.mean(theirs["HOTA"]["HOTA"])), abs=1e-9)
    assert m["mota"] == pytest.approx(float(theirs["CLEAR"]["MOTA"]), abs=1e-9)
    assert m["motp"] == pytest.approx(float(theirs["CLEAR"]["MOTP"]), abs=1e-9)
    assert m["idf1"] == pytest.approx(float(theirs["Identity"]["IDF1"]), abs=1e-9)
    assert (m["fp"], m["fn"], m["ids"]) == (theirs["CLEAR"]["CLR_FP"],
                                            theirs["CLEAR"]["CLR_FN"], theirs["CLEAR"]["IDSW"])


def test_detection_table_is_voc_ap_of_the_output_boxes() -> None:
    """AP@0.5 of the output boxes, worked out by hand (VOC all points).

    GT: frame 1 A, frame 2 B (both at 0,0 10x10), frame 3 C (0,0) and D (100,100): 4.
    Detections by score: 0.9 on A (IoU 1: TP); 0.8 in frame 2 shifted by 5 px
    (IoU 50/150 = 1/3 < 0.5: FP); 0.7 on B (TP); 0.6 on C (TP); D is missed.
    After each: precision 1, 1/2, 2/3, 3/4; recall 1/4, 1/4, 2/4, 3/4.
    Envelope (best precision at this recall or above): 1 up to recall 1/4, then 3/4
    up to 3/4, 0 beyond.  AP = 1/4 * 1 + (3/4 - 1/4) * 3/4 = 1/4 + 3/8 = 5/8.
    (The raw curve, without the envelope, would give (1 + 2/3 + 3/4) / 4 = 29/48; the
    11-point VOC 2007 AP (3 * 1 + 5 * 3/4) / 11 = 27/44.)
    """
    box = [0, 0, 10, 10]
    gt = {1: np.array([[1, *box, 1]]), 2: np.array([[2, *box, 1]]),
          3: np.array([[3, *box, 1], [4, 100, 100, 10, 10, 1]])}
    hyp = {1: np.array([[5, *box, 0.9]]),
           2: np.array([[6, 5, 0, 10, 10, 0.8], [7, *box, 0.7]]),
           3: np.array([[8, *box, 0.6]])}
    m = score_sequence("s", gt, hyp).metrics
    assert m["ap"] == pytest.approx(5 / 8)
    assert (m["det_tp"], m["det_fp"], m["det_gt"]) == (3, 1, 4)
    assert m["det_precision"] == pytest.approx(3 / 4)
    assert m["det_recall"] == pytest.approx(3 / 4)


# --------------------------------------------------------------------------- datasets

def test_layouts_and_mot17_variants(tmp_path: Path) -> None:
    for variant in ("DPM", "FRCNN", "SDP"):
        mot17_fixture(tmp_path / "MOT17" / "train", f"MOT17-99-{variant}")
    found = find_sequences(tmp_path / "MOT17")  # the train/ folder of an unpacked zip
    assert [s.name for s in found] == ["MOT17-99-FRCNN"]
    named = find_sequences(tmp_path / "MOT17" / "train", ["MOT17-99-SDP", "MOT17-99-DPM"])
    assert [s.name for s in named] == ["MOT17-99-SDP", "MOT17-99-DPM"]
    single = find_sequences(tmp_path / "MOT17" / "train" / "MOT17-99-DPM")
    assert [s.name for s in single] == ["MOT17-99-DPM"] and single[0].source is None
    with pytest.raises(Exception, match="no frames found.*--video-dir"):
        single[0].require_source()
    with pytest.raises(Exception, match="not in .*MOT17-42"):
        find_sequences(tmp_path / "MOT17", ["MOT17-42"])


def test_mot15_shared_sequences_and_video_dir(tmp_path: Path) -> None:
    data = shared_path("data", "mot15")
    plain = {s.name: s for s in find_sequences(data)}
    assert plain["TUD-Campus"].source == data / "TUD-Campus"
    assert plain["PETS09-S2L1"].source is None  # its frames are a video kept elsewhere
    assert {s.benchmark for s in plain.values()} == {"MOT15"}
    video = tmp_path / "videos" / "PETS09-S2L1.avi"
    video.parent.mkdir()
    video.write_bytes(b"")  # only its name matters here
    with_dir = {s.name: s for s in find_sequences(data, video_dir=video.parent)}
    assert with_dir["PETS09-S2L1"].source == video
    assert (with_dir["PETS09-S2L1"].fps, with_dir["PETS09-S2L1"].length) == (7.0, 795)
    mapped = find_sequences(data, ["PETS09-S2L1"], sources={"PETS09-S2L1": str(video)})
    assert mapped[0].source == video
    with pytest.raises(Exception, match="no sequence named NOPE"):
        find_sequences(data, sources={"NOPE": str(video)})


# --------------------------------------------------------------------------- CLI

def _reference_dataset(tmp_path: Path) -> tuple[Path, Path]:
    """The motmetrics reference laid out as a MOT15 dataset plus a results folder."""
    root = shared_path("data", "motmetrics-reference")
    data, results = tmp_path / "data", tmp_path / "results"
    results.mkdir()
    for name, length in (("TUD-Campus", 71), ("TUD-Stadtmitte", 179)):
        (data / name / "gt").mkdir(parents=True)
        (data / name / "seqinfo.ini").write_text(
            f"[Sequence]\nname={name}\nimDir=img1\nframeRate=25\nseqLength={length}\n"
            "imWidth=640\nimHeight=480\nimExt=.jpg\n")
        shutil.copy(root / name / "gt.txt", data / name / "gt" / "gt.txt")
        shutil.copy(root / name / "test.txt", results / f"{name}.txt")
    return data, results


def test_results_mode_prints_tables_and_writes_csv_json(tmp_path: Path, capsys) -> None:
    data, results = _reference_dataset(tmp_path)
    out = tmp_path / "out"
    assert mot.main(["--data", str(data), "--results", str(results), "--output", str(out),
                     "--plots"]) == 0
    printed = capsys.readouterr().out
    assert "| Sequence | AP@0.5 (%) | Precision | Recall | TP | FP | GT | FPS net |" in printed
    assert "| TUD-Campus | 52.6 | 72.3 | 55.8 | 73.0 | 45.1 |" in printed
    assert "| COMBINED | 55.5 |" in printed
    document = json.loads((out / "metrics.json").read_text())
    assert document["offline"]["COMBINED"]["hota"] == pytest.approx(0.400, abs=0.005)
    assert document["offline"]["TUD-Stadtmitte"]["fp"] == 45
    header = (out / "tracking.csv").read_text().splitlines()[0]
    assert header.startswith("Sequence,MOTA,MOTP,IDF1,IDP,IDR,HOTA,DetA,AssA,MT,PT,ML,FP,FN")
    assert (out / "detection.csv").is_file() and (out / "plots" / "sequences.png").is_file()


def test_cli_runs_the_pipeline_offline_and_realtime(tmp_path: Path, capsys) -> None:
    """Offline and real-time runs, scored.  The real-time replay cannot drop a frame:
    its 24 frames never fill the 32-frame buffer (``buffer_full``) and the regime
    controller is off (no ``slow_regime``), so every frame must be tracked and the
    summary must say 0 dropped (catches frames lost or miscounted as dropped)."""
    data = shared_path("data", "mot15")
    model = shared_path("models", "yolox_nano.onnx")
    out = tmp_path / "out"
    code = mot.main(["--data", str(data), "--seqs", "TUD-Campus", "--output", str(out),
                     "--set", f"Network.Model={model}", "--set", "Source.MaxFrames=24",
                     "--set", "Source.BufferSize=32", "--set", "Tracker.Regime.Enabled=false",
                     "--realtime", "--realtime-fps", "30", "--no-progress"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "| TUD-Campus |" in printed and "MOTA offline | MOTA real-time" in printed
    document = json.loads((out / "metrics.json").read_text())
    offline, live = document["offline"]["TUD-Campus"], document["realtime"]["TUD-Campus"]
    assert offline["det_gt"] == live["det_gt"] > 0  # scored on the 24 frames run
    assert offline["frames_out"] == live["frames_out"] == 24
    assert offline["mota"] > 0.3 and offline["fps_network"] > 0
    assert live["latency_ms_mean"] > 0
    rows = (out / "results" / "TUD-Campus.txt").read_text().splitlines()
    assert rows and all(int(r.split(",")[0]) <= 24 for r in rows)
    live_summary = yaml.safe_load(
        (out / "results-realtime" / "TUD-Campus.summary.yml").read_text())
    assert live_summary["live"] is True and live_summary["frames_in"] == 24
    assert live_summary["frames_dropped"] == 0 == live["frames_dropped"]
    # the written results score the same again with --results
    again = tmp_path / "again"
    assert mot.main(["--data", str(data), "--seqs", "TUD-Campus", "--results",
                     str(out / "results"), "--output", str(again)]) == 0
    rescored = json.loads((again / "metrics.json").read_text())["offline"]["TUD-Campus"]
    assert rescored["idf1"] == pytest.approx(offline["idf1"], abs=1e-3)


@pytest.mark.parametrize("argv, message", [
    (["--seqs", "NOPE"], "not in"),
    (["--results", "x", "--realtime"], "--realtime runs the pipeline"),
    (["--seqs", "PETS09-S2L1"], "no frames found"),
    (["--set", "Tracker.Bogus=1"], "unknown key"),
])
def test_cli_errors_are_one_line(argv: list[str], message: str, capsys) -> None:
    data = shared_path("data", "mot15")
    assert mot.main(["--data", str(data), "--output", str(REPO_ROOT / "out" / "never"),
                     *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_video_beside_seqinfo_is_the_sequence(tmp_path: Path, capsys) -> None:
    """PETS09-S2L1 laid out as docs/evaluation.md says: the video beside seqinfo.ini."""
    from tests.conftest import demo_video

    video = demo_video()
    shared = shared_path("data", "mot15", "PETS09-S2L1")
    seq_dir = tmp_path / "mot15" / "PETS09-S2L1"
    (seq_dir / "gt").mkdir(parents=True)
    shutil.copy(shared / "seqinfo.ini", seq_dir / "seqinfo.ini")
    shutil.copy(shared / "gt" / "gt.txt", seq_dir / "gt" / "gt.txt")
    (seq_dir / "PETS09-S2L1.avi").symlink_to(video)
    (seq,) = find_sequences(tmp_path / "mot15")
    assert seq.source == seq_dir and seq.fps == 7.0
    out = tmp_path / "out"
    assert mot.main(["--data", str(tmp_path / "mot15"), "--output", str(out), "--no-progress",
                     "--set", "Source.MaxFrames=12", "--set", "Tracker.Type=NONE",
                     "--set", "Tracker.Scheduler=every_frame"]) == 0
    summary = (out / "results" / "PETS09-S2L1.summary.yml").read_text()
    assert "frames_in: 12" in summary and "Fps: 7.0" in summary
    row = json.loads((out / "metrics.json").read_text())["offline"]["PETS09-S2L1"]
    assert row["mota"] > 0.8 and row["det_gt"] == 36  # the frames line up with the GT
