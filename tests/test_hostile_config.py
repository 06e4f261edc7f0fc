"""Hostile configuration, models and library calls: what a user (or a program) can hand
objecttracker that looks like a setting but is an attack on memory, a file that never
ends, a folder that no longer exists, or a call with the wrong types.

Each test drives the real program: the command line as a user types it
(``tests.test_cli``'s helpers) or the library call as docs/library.md shows it.  The
promise for bad input (docs/reliability.md): exit 2, exactly one stderr line naming the
problem, at most 300 bytes, no traceback, nothing written to the output folder.
"""

from __future__ import annotations

import math
import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from objecttracker.core.errors import MAX_LINE_BYTES
from tests.conftest import REPO_ROOT, shared_path
from tests.test_bad_inputs import no_partial_files
from tests.test_cli import (SCRIPT, assert_bad_input, cli_env, model_args, read_yaml,
                            run_cli)

#: A cap on the address space of a CLI run fed an alias bomb: were the bomb expanded
#: (9^9 nodes, a 2 GB repr), the run would die of MemoryError, a traceback the test
#: sees, rather than take gigabytes of the machine.
BOMB_MEMORY = 1 << 30


def one_error_line(proc: subprocess.CompletedProcess, out: Path, *fragments: str) -> str:
    """:func:`assert_bad_input` (exit 2, one line naming the problem, nothing written),
    and the line within the 300 bytes every error line keeps to."""
    line = assert_bad_input(proc, out, *fragments)
    assert len(line.encode("utf-8")) <= MAX_LINE_BYTES, (len(line.encode("utf-8")), line)
    return line


def billion_laughs(levels: int = 9) -> list[str]:
    """The lines of the YAML alias bomb: ``a: &a [x, ...9]``, then each level a list of
    nine aliases to the one before (9^levels strings once expanded; 484 bytes)."""
    names = "abcdefghijklmnopqrstuvwxyz"[:levels]
    lines = [f"{names[0]}: &{names[0]} [{', '.join(['x'] * 9)}]"]
    lines += [f"{name}: &{name} [{', '.join(['*' + prev] * 9)}]"
              for prev, name in zip(names, names[1:])]
    return lines


def run_capped(*args: str) -> subprocess.CompletedProcess:
    """:func:`tests.test_cli.run_cli` with the address space capped at BOMB_MEMORY."""
    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (BOMB_MEMORY, BOMB_MEMORY))
    return subprocess.run([sys.executable, SCRIPT, *args], cwd=REPO_ROOT, env=cli_env(),
                          capture_output=True, text=True, timeout=120, preexec_fn=cap)


# -- 1. YAML alias bombs, and long values, in a config file or --set -------------------------

def _bomb_file(tmp: Path, key: str) -> tuple[list[str], str]:
    section, name = key.split(".")
    config = tmp / "bomb.yml"
    config.write_text(f"{section}:\n  {name}:\n"
                      + "".join(f"    {line}\n" for line in billion_laughs()))
    assert len(config.read_bytes()) < 600  # a few hundred bytes, not a big file
    return [str(config)], str(config)


def _bomb_set(tmp: Path, key: str) -> tuple[list[str], str]:
    return ["--set", f"{key}={{{', '.join(billion_laughs())}}}"], f"--set {key}"


@pytest.mark.parametrize("key", ["Tracker.Interval", "Network.Classes"])
@pytest.mark.parametrize("where", ["file", "set"])
def test_yaml_alias_bomb_is_refused_before_it_expands(tmp_path: Path, tud_campus: Path,
                                                      key: str, where: str) -> None:
    """A 484-byte billion laughs as a key's value: refused while the YAML is parsed,
    before one alias is expanded (the run is capped at 1 GiB: an expansion would die of
    MemoryError, a traceback)."""
    args, origin = (_bomb_file if where == "file" else _bomb_set)(tmp_path, key)
    out = tmp_path / "out"
    proc = run_capped("--no-gui", *args, "--source", str(tud_campus), "--output", str(out))
    line = one_error_line(proc, out, origin, "YAML aliases are not allowed in a config")
    assert "MemoryError" not in proc.stderr, line
    no_partial_files(tmp_path)


def test_a_100_kb_value_is_shown_cut(tmp_path: Path, tud_campus: Path) -> None:
    """A 100 KB value in an error message is shown cut while it is formatted
    (``shown``: reprlib's ``...``), not formatted whole and cut at the line's end."""
    config = tmp_path / "long.yml"
    config.write_text(f"Tracker:\n  Interval: {'K' * 100_000}\n")
    out = tmp_path / "out"
    proc = run_cli("--no-gui", str(config), "--source", str(tud_campus), "--output", str(out))
    line = one_error_line(proc, out, str(config), "'Tracker.Interval' must be int, got str")
    assert "KKK...KKK" in line and not line.endswith("…"), line


def test_a_100_kb_tracker_type_is_one_short_line(tmp_path: Path, tud_campus: Path) -> None:
    config = tmp_path / "long.yml"
    config.write_text(f"Tracker:\n  Type: {'K' * 100_000}\n")
    out = tmp_path / "out"
    proc = run_cli("--no-gui", str(config), "--source", str(tud_campus), "--output", str(out),
                   *model_args())
    one_error_line(proc, out, "unknown tracker type")


# -- 2. a model path that is not a regular file ------------------------------------------

@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_model_that_is_not_a_regular_file_is_refused_unopened(tmp_path: Path,
                                                              tud_campus: Path,
                                                              kind: str) -> None:
    """A FIFO (opening it would wait for a writer forever), /dev/zero (reading it never
    ends) or a folder as Network.Model, with ``Confidence: auto`` (which hashes the
    model): refused from its type before anything opens it."""
    model = {"fifo": tmp_path / "model.onnx", "device": Path("/dev/zero"),
             "folder": tmp_path}[kind]
    if kind == "fifo":
        os.mkfifo(model)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", f"Network.Model={model}", "--set", "Network.Confidence=auto",
                   timeout=60)
    one_error_line(proc, out, f"model {model} is", "not a regular file")


# -- 3. a current folder that was removed --------------------------------------------------

def test_run_from_a_removed_folder_is_one_line(tmp_path: Path, tud_campus: Path) -> None:
    """``mkdir d; cd d; rmdir ../d; objecttracker ...``: the child starts in the folder,
    which is removed (after the chdir, before the program runs) by preexec_fn."""
    gone = tmp_path / "d"
    gone.mkdir()
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, str(REPO_ROOT / SCRIPT), "--no-gui", "--source", str(tud_campus),
         "--output", str(out), *model_args()],
        cwd=gone, preexec_fn=lambda: os.rmdir(gone), env=cli_env(), capture_output=True,
        text=True, timeout=120)
    assert not gone.exists()
    one_error_line(proc, out, "the current folder no longer exists")


# -- 4. an unknown class: the closest names, and where all are -------------------------------

@pytest.mark.parametrize("name, closest", [("unicorn", "none is close"),
                                           ("persn", "closest: person")])
def test_unknown_class_names_the_closest_and_where_all_are(tmp_path: Path, tud_campus: Path,
                                                           name: str, closest: str) -> None:
    from objecttracker.network.labels import LABELS_DIR, load_labels

    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   *model_args(), "--set", f"Network.Classes=[{name}]")
    labels_file = LABELS_DIR / "coco.txt"
    line = one_error_line(proc, out, f"unknown class '{name}' for COCO", closest,
                          f"all 80 listed in {labels_file}")
    assert labels_file.is_file()
    assert load_labels("COCO")[-1] == "toothbrush" and "toothbrush" not in line  # not all 80


# -- 5. a YOLOX model with a dynamic input under Architecture: auto ------------------------

def dynamic_yolox(path: Path) -> None:
    """yolox_nano.onnx with its input's H and W made symbolic (its output still says
    [1, 3549, 85]: the graph is 416's)."""
    onnx = pytest.importorskip("onnx")
    model = onnx.load(str(shared_path("models", "yolox_nano.onnx")))
    dims = model.graph.input[0].type.tensor_type.shape.dim
    for dim, name in zip(dims[2:], ("height", "width")):
        dim.ClearField("dim_value")
        dim.dim_param = name
    onnx.save(model, str(path))


def test_dynamic_input_yolox_is_found_by_auto(tmp_path: Path, tud_campus: Path) -> None:
    """``auto`` picks the layout ``yolox`` names, at the side ``yolox`` runs it (416),
    in-process and through the command line (the same rows)."""
    from objecttracker.network.registry import (DetectorSettings, architecture_name,
                                                create_detector)

    model = tmp_path / "yolox_dynamic.onnx"
    dynamic_yolox(model)
    detector = create_detector(DetectorSettings.of(model, "auto", classes=["person"]))
    try:
        assert architecture_name(detector) == "yolox"
        assert detector.input_hw == (416, 416)
    finally:
        detector.close()
    rows = {}
    for architecture in ("auto", "yolox"):
        out = tmp_path / architecture
        proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                       "--set", f"Network.Model={model}",
                       "--set", f"Network.Architecture={architecture}",
                       "--set", "Network.Confidence=0.3", "--set", "Tracker.HighScore=0.65",
                       "--set", "Source.MaxFrames=6")
        assert proc.returncode == 0, proc.stderr
        assert read_yaml(out / "summary.yml")["frames_out"] == 6
        rows[architecture] = (out / "results.txt").read_text()
    assert rows["auto"] and rows["auto"] == rows["yolox"]


# -- 6. scores past 1 ---------------------------------------------------------------------

def overconfident_yolox(path: Path) -> None:
    """yolox_nano.onnx with its objectness column scaled by 1e30 (scores ~1e29, finite)."""
    onnx = pytest.importorskip("onnx")
    from onnx import helper, numpy_helper

    model = onnx.load(str(shared_path("models", "yolox_nano.onnx")))
    graph = model.graph
    raw = "output_unscaled"
    for node in graph.node:
        node.output[:] = [raw if name == graph.output[0].name else name for name in node.output]
    scale = np.ones(85, np.float32)
    scale[4] = 1e30
    graph.initializer.append(numpy_helper.from_array(scale, "objectness_scale"))
    graph.node.append(helper.make_node("Mul", [raw, "objectness_scale"],
                                       [graph.output[0].name]))
    onnx.save(model, str(path))


def test_scores_beyond_one_are_clamped(tmp_path: Path, tud_campus: Path) -> None:
    model = tmp_path / "overconfident.onnx"
    overconfident_yolox(model)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", f"Network.Model={model}", "--set", "Source.MaxFrames=4")
    assert proc.returncode == 0, proc.stderr
    assert read_yaml(out / "summary.yml")["end_reason"] == "end_of_stream"
    rows = (out / "results.txt").read_text().splitlines()
    scores = [float(row.split(",")[6]) for row in rows]
    assert scores and all(0.0 <= s <= 1.0 for s in scores), max(scores)
    for frame in sorted((out / "frames").glob("*.yml")):
        for obj in read_yaml(frame)["objects"]:
            assert 0.0 <= obj["score"] <= 1.0, (frame.name, obj)
    no_partial_files(out)


# -- 7. the library's Tracker at its boundary ----------------------------------------------

#: Tracker.* keys and the TrackerSettings field each sets (pipeline.config.tracker_settings).
TRACKER_KEYS = {
    "Tracker.IouThreshold": "iou_threshold", "Tracker.LowIouThreshold": "low_iou_threshold",
    "Tracker.IouBuffer": "iou_buffer", "Tracker.HighScore": "high_score",
    "Tracker.MinHits": "min_hits", "Tracker.MaxAge": "max_age",
    "Tracker.PsrThreshold": "psr_threshold", "Tracker.ScoreDecay": "score_decay",
    "Tracker.Workers": "workers", "Tracker.Appearance": "appearance_weight",
    "Tracker.ReidSimilarity": "reid_similarity",
}
#: A value out of each field's range.
OUT_OF_RANGE = {"iou_threshold": 7, "low_iou_threshold": 0, "iou_buffer": -0.5,
                "high_score": 1.5, "min_hits": 0, "max_age": -5, "psr_threshold": 0,
                "score_decay": -1, "workers": 0, "appearance_weight": 11,
                "reid_similarity": 2}


@pytest.mark.parametrize("key", sorted(TRACKER_KEYS))
def test_one_range_for_the_config_and_the_library(tmp_path: Path, key: str) -> None:
    """The same value out of range: the config's error and the library's ValueError
    state the same range, the one TrackerSettings holds for the field."""
    from objecttracker import Tracker
    from objecttracker.core.errors import ConfigError
    from objecttracker.pipeline.config import load_config
    from objecttracker.tracker.multi import tracker_bound

    field = TRACKER_KEYS[key]
    value = OUT_OF_RANGE[field]
    expect = tracker_bound(field).expect
    section, name = key.split(".")
    config = tmp_path / "bad.yml"
    config.write_text(f"{section}:\n  {name}: {value}\n")
    with pytest.raises(ConfigError) as from_file:
        load_config(config)
    assert f"'{key}' must be {expect}" in str(from_file.value)
    with pytest.raises(ValueError) as from_library:
        Tracker(**{field: value})
    assert f"'{field}' must be {expect}, got {value}" in str(from_library.value)


@pytest.mark.parametrize("changes, fragments", [
    ({"kind": "BOGUS"}, ["'kind'", "BOGUS", "KCF", "NONE"]),
    ({"lib": "torch"}, ["'lib'", "opencv, dlib", "torch"]),
    ({"lib": "dlib", "kind": "KCF"}, ["'kind'", "CORRELATION"]),
    ({"max_age": -5, "min_hits": 0, "iou_threshold": 7, "score_decay": -1},
     ["must be", "got"]),
    ({"iou_threshold": float("nan")}, ["'iou_threshold'", "(0, 1]", "nan"]),
    ({"workers": 2.0}, ["'workers'", "an integer"]),
    ({"min_hits": True}, ["'min_hits'", "an integer"]),
])
def test_bad_tracker_settings_raise_value_error(changes: dict, fragments: list[str]) -> None:
    from objecttracker import Tracker, UserError

    with pytest.raises(ValueError) as info:
        Tracker(**changes)
    message = str(info.value)
    assert isinstance(info.value, UserError) and "\n" not in message
    assert len(message.encode("utf-8")) <= MAX_LINE_BYTES
    for fragment in fragments:
        assert fragment in message, message


def _det(box, score=0.9, class_id=0, label="person"):
    from objecttracker import Detection

    return Detection(box, score, class_id, label)


@pytest.mark.parametrize("detections, fragments", [
    ([_det("10,20,50,80")], ["detections[0].box", "4 numbers", "str"]),
    ([_det((10, 20, 50))], ["detections[0].box", "4 numbers", "tuple"]),
    ([{"box": (10, 20, 50, 80), "score": 0.9}], ["detections[0]", "Detection", "dict"]),
    (np.array([[10, 20, 50, 80]], np.float32), ["detections", "list of Detection", "ndarray"]),
    (_det((10, 20, 50, 80)), ["detections", "list of Detection", "got Detection"]),
    ([_det((10, 20, 50, 80), score="high")], ["detections[0].score", "a number"]),
    ([_det((10, 20, 50, 80), class_id=0.5)], ["detections[0].class_id", "an int"]),
    ([_det((10, 20, 50, 80), label=None)], ["detections[0].label", "a str"]),
])
def test_wrong_input_types_are_type_errors(detections, fragments: list[str]) -> None:
    from objecttracker import Tracker

    frame = np.zeros((480, 640, 3), np.uint8)
    with Tracker(kind="NONE", min_hits=1) as tracker:
        with pytest.raises(TypeError) as info:
            tracker.update(frame, detections)
    message = str(info.value)
    assert message.startswith("Tracker.update: ")
    for fragment in fragments:
        assert fragment in message, message


@pytest.mark.parametrize("call", ["update", "track"])
def test_a_frame_that_is_not_an_image_is_a_type_error(call: str) -> None:
    from objecttracker import Tracker

    with Tracker(kind="MOSSE") as tracker:
        with pytest.raises(TypeError, match=rf"Tracker\.{call}: frame must be an image"):
            getattr(tracker, call)("frame.jpg", *([[]] if call == "update" else []))


def test_non_finite_boxes_are_dropped_and_array_boxes_taken() -> None:
    """NaN / inf boxes and scores are dropped (as the pipeline's sanitising drops them);
    a box given as an array of 4 numbers is taken, as a tuple of floats."""
    from objecttracker import Tracker

    nan, inf = float("nan"), float("inf")
    frame = np.zeros((480, 640, 3), np.uint8)
    good = _det(np.array([100, 120, 40, 80]))
    bad = [_det((nan, 20, 50, 80)), _det((10, 20, inf, 80)), _det((300, 20, 50, 80), nan),
           _det((400, 20, 50, 80), inf)]
    with Tracker(kind="NONE", min_hits=1) as tracker:
        objects = tracker.update(frame, [*bad, good])
        assert [o.box for o in objects] == [(100.0, 120.0, 40.0, 80.0)]
        assert all(type(v) is float for v in objects[0].box)
        for _ in range(3):
            objects = tracker.track(frame)
        assert len(objects) == 1
        assert all(math.isfinite(v) for o in objects for v in (*o.box, o.score))
