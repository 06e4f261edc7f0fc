"""The bad-input catalog: every way a user's input can be wrong, and what objecttracker does.

:data:`CATALOG` lists every case with its promised behaviour (``docs/reliability.md``
shows the same table).  A case already exercised elsewhere names the test that covers
it (``covered_by``); every other case runs here, through the command line as a user
would (``tests.test_cli.run_cli``) or, where a fault has to be injected, in-process.

The promise for bad input: exit status 2, exactly one line on stderr that names the
problem, no traceback, and no output file at all (no ``results.txt``, ``summary.yml``,
``results.txt.part`` or ``*.tmp``).  A source that breaks *during* a run (a corrupt image
in a sequence, a truncated video) exits 1 with one line, and the frames before the
break are written completely (``end_reason: source_error: ...`` in ``summary.yml``).
"""

from __future__ import annotations

import errno
import importlib
import math
import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import pytest

from network.base import Detection, Detector
from tests.conftest import REPO_ROOT, shared_path
from tests.test_cli import (assert_bad_input, model_args, read_yaml, run_cli,
                            signal_after_frames)

TUD_FRAMES = 71


@dataclass(frozen=True)
class Case:
    id: str
    problem: str  # what is wrong with the input
    promise: str  # what objecttracker does about it
    covered_by: str = ""  # "tests/test_x.py::test_name" when tested elsewhere


BAD = "exit 2, one line"
CATALOG: tuple[Case, ...] = (
    # -- source files -------------------------------------------------------------------
    Case("missing-video", "source path does not exist", f"{BAD}: path does not exist",
         "tests/test_cli.py::test_missing_video"),
    Case("empty-video", "video file of 0 bytes", f"{BAD}: not a readable video"),
    Case("truncated-video", "first 10 KB of a real AVI",
         "the frames that decode are processed, then exit 1, one line: 'ended after k of N "
         "frames (file truncated or corrupt)'; output complete, end_reason source_error"),
    Case("text-as-video", "a text file named .avi", f"{BAD}: not a readable video",
         "tests/test_cli.py::test_not_a_video"),
    Case("random-bytes-video", "64 KB of random bytes named .mp4", f"{BAD}: not a readable video"),
    Case("empty-folder", "an empty folder", f"{BAD}: no images in folder",
         "tests/test_cli.py::test_empty_image_folder"),
    Case("folder-of-non-images", "a folder of .txt/.csv files and a subfolder",
         f"{BAD}: no images in folder"),
    Case("folder-of-undecodable-jpegs", "a folder whose .jpg files are text",
         f"{BAD}: cannot decode image <first file>"),
    Case("corrupt-jpeg-mid-sequence", "frame 10 of a sequence overwritten with garbage",
         "frames 1-9 processed and written, then exit 1, one line: 'cannot decode image "
         ".../000010.jpg'; end_reason source_error"),
    Case("mixed-frame-sizes", "a folder of 320x240, 640x480 and 800x600 frames",
         "handled, exit 0: every frame accounted for, detections in each frame's own "
         "pixels (key-frame boxes inside their frame), all boxes finite"),
    Case("seqinfo-longer", "seqinfo.ini seqLength=20 beside 12 images",
         "exit 0, a warning line naming seqLength; all 12 real frames accounted for"),
    Case("seqinfo-shorter", "seqinfo.ini seqLength=6 beside 12 images",
         "exit 0, a warning line naming seqLength; all 12 real frames accounted for"),
    Case("malformed-seqinfo", "seqinfo.ini with frameRate=fast", f"{BAD}: malformed seqinfo.ini"),
    Case("pattern-without-files", "a printf pattern that matches no file",
         f"{BAD}: no files match pattern",
         "tests/test_cli.py::test_source_pattern_is_not_read_as_yaml"),
    Case("missing-device", "camera device index 57 (no such device)",
         f"{BAD}: cannot open camera device 57"),
    Case("unreachable-stream", "rtsp://127.0.0.1:9/x (nothing listens)",
         f"{BAD}: cannot open stream <url>, within the 5 s stream timeout"),
    # -- configuration ------------------------------------------------------------------
    Case("yaml-syntax-error", "config file with an unclosed [", f"{BAD}: file, line, YAML syntax error",
         "tests/test_cli.py::test_yaml_syntax_error_in_config_file"),
    Case("missing-config", "config file does not exist", f"{BAD}: config file not found",
         "tests/test_cli.py::test_missing_config_file"),
    Case("binary-config", "config file of binary bytes", f"{BAD}: not a UTF-8 text file",
         "tests/test_cli.py::test_binary_config_file"),
    Case("config-not-a-mapping", "config file holding a YAML list",
         f"{BAD}: expected a mapping of sections"),
    Case("unknown-key-cli", "--set Tracker.Typo=1", f"{BAD}: unknown key, names --set",
         "tests/test_cli.py::test_unknown_key_on_command_line"),
    Case("unknown-key-file", "Tracker.Typo in a config file", f"{BAD}: unknown key, names the file",
         "tests/test_cli.py::test_unknown_key_in_config_file"),
    Case("unknown-section", "a misspelt section (Trackr:)", f"{BAD}: unknown key 'Trackr.Type'"),
    Case("malformed-set", "--set nonsense", f"{BAD}: expected Section.Key=value",
         "tests/test_cli.py::test_malformed_set"),
    Case("wrong-type-cli", "--set Tracker.Interval=abc, Network.Confidence=true",
         f"{BAD}: must be int / int or float", "tests/test_cli.py::test_bad_value"),
    Case("wrong-type-file", "Source.BufferSize: \"big\" in a config file",
         f"{BAD}: 'Source.BufferSize' must be int, names the file"),
    Case("wrong-type-list", "--set Network.Classes=person (not a list)",
         f"{BAD}: 'Network.Classes' must be list"),
    Case("out-of-range-cli", "--set Source.BufferSize=1, Tracker.Scheduler=sometimes",
         f"{BAD}: names the key and the valid range", "tests/test_cli.py::test_bad_value"),
    Case("out-of-range-confidence", "--set Network.Confidence=1.5",
         f"{BAD}: 'Network.Confidence' must be a number in (0, 1]"),
    Case("out-of-range-watchdog", "--set Watchdog.Seconds=-1", f"{BAD}: 'Watchdog.Seconds' must be >= 0"),
    Case("inconsistent-regime", "Tracker.Regime.SlowFps 30 >= FastFps 25",
         f"{BAD}: SlowFps must be below FastFps"),
    Case("max-age-below-interval", "Tracker.MaxAge 2 < Tracker.Interval 4",
         f"{BAD}: MaxAge must be at least Interval"),
    # -- model ----------------------------------------------------------------------------
    Case("missing-model", "Network.Model does not exist", f"{BAD}: model not found",
         "tests/test_cli.py::test_missing_model"),
    Case("model-not-onnx", "a Markdown file as Network.Model", f"{BAD}: cannot load model"),
    Case("onnx-wrong-layout-real", "fastestdet_352.onnx with Network.Architecture=yolox",
         f"{BAD}: does not match architecture 'yolox', names the output shape"),
    Case("onnx-wrong-layout-tiny", "a valid ONNX graph whose output is [1, 7]",
         f"{BAD}: matches no known layout, names the output shape [1, 7]"),
    Case("unknown-architecture", "Network.Architecture=resnet",
         f"{BAD}: unknown detector architecture, lists the valid ones"),
    Case("missing-label-file", "Network.Dataset=NOPE (no label file)",
         f"{BAD}: unknown dataset 'NOPE', lists the available ones"),
    Case("unknown-class", "Network.Classes=[unicorn]", f"{BAD}: unknown class 'unicorn', lists valid ones"),
    # -- tracker --------------------------------------------------------------------------
    Case("unknown-tracker-type", "Tracker.Type=FOO", f"{BAD}: lists the valid types",
         "tests/test_cli.py::test_unknown_tracker_type"),
    Case("unknown-tracker-lib", "Tracker.Lib=foo", f"{BAD}: 'Tracker.Lib' must be one of opencv, dlib"),
    Case("tracker-of-other-lib", "Tracker.Lib=dlib with Tracker.Type=KCF",
         f"{BAD}: 'KCF' for dlib (that is an opencv tracker)"),
    # -- detector output ------------------------------------------------------------------
    Case("zero-area-and-out-of-frame-boxes", "a detector returning empty, negative, outside "
         "and partly outside boxes", "run completes; only finite boxes inside the frame "
         "reach the tracker (empty / outside dropped, partly outside clipped); every output "
         "box finite, non-empty and overlapping the frame"),
    Case("nan-scores", "a detector returning NaN / inf scores and coordinates",
         "run completes; those detections are dropped; output values all finite"),
    # -- output -----------------------------------------------------------------------------
    Case("output-under-a-file", "Logger.Path below a regular file",
         f"{BAD}: cannot write output folder ...: Not a directory"),
    Case("output-is-a-file", "Logger.Path is an existing regular file",
         f"{BAD}: cannot write output folder ...: File exists; the file is untouched"),
    Case("output-in-proc", "Logger.Path in /proc (not writable, even for root)",
         f"{BAD}: cannot write output folder"),
    Case("disk-full-injected", "ENOSPC on the 12th frame file (pipeline.faults.faulty_sink)",
         f"{BAD}: cannot write output in ...: No space left on device; frames 1-11 whole, "
         "no results.txt(.part), no summary, no *.tmp"),
    Case("disk-full-pipeline", "ENOSPC from a sink, Pipeline API",
         "the error propagates after every thread stopped; no partial files",
         "tests/test_faults.py::test_writer_error_stops_the_run_without_partial_files"),
    Case("disk-full-at-close", "ENOSPC while flushing results.txt at the end",
         f"{BAD}: no results.txt, no results.txt.part, no summary"),
    Case("disk-full-tmpfs", "a real 64 KiB tmpfs as the output folder",
         f"{BAD}: No space left on device; no *.tmp, no results.txt.part"),
    # -- signals ----------------------------------------------------------------------------
    Case("sigint-mid-run", "SIGINT after 3 frames", "exit 130, summary written "
         "(end_reason interrupted), frames_out == frame files",
         "tests/test_cli.py::test_signal_mid_run"),
    Case("sigterm-mid-run", "SIGTERM after 3 frames", "exit 143, summary written "
         "(end_reason terminated), frames_out == frame files",
         "tests/test_cli.py::test_signal_mid_run"),
    Case("sigint-realtime", "SIGINT during a --realtime run", "exit 130, one line, summary "
         "written, frames_out == frame files"),
    Case("sigterm-realtime", "SIGTERM during a --realtime run", "exit 143, one line, summary "
         "written, frames_out == frame files"),
)
CASES = {case.id: case for case in CATALOG}


def case_ids(*ids: str) -> list:
    for case_id in ids:
        assert case_id in CASES and not CASES[case_id].covered_by, case_id
    return list(ids)


# -- the catalog itself ----------------------------------------------------------------------

def test_catalog_is_complete_and_documented() -> None:
    assert len(CATALOG) >= 25 and len(CASES) == len(CATALOG)
    here = _case_ids_tested_here()
    for case in CATALOG:
        if case.covered_by:
            path, _, name = case.covered_by.partition("::")
            module = importlib.import_module(path.removesuffix(".py").replace("/", "."))
            assert callable(getattr(module, name, None)), case.covered_by
        else:
            assert case.id in here, f"catalog case {case.id} has no test"
    doc = (REPO_ROOT / "docs" / "reliability.md").read_text(encoding="utf-8")
    missing = [case.id for case in CATALOG if f"`{case.id}`" not in doc]
    assert not missing, f"docs/reliability.md does not list {missing}"


def _case_ids_tested_here() -> set[str]:
    """The ``case_id`` values of this module's parametrized tests."""
    found: set[str] = set()
    for name, function in list(globals().items()):
        if not name.startswith("test_"):
            continue
        for mark in getattr(function, "pytestmark", []):
            if mark.name != "parametrize":
                continue
            names = mark.args[0]
            names = [n.strip() for n in names.split(",")] if isinstance(names, str) else names
            if "case_id" not in names:
                continue
            for value in mark.args[1]:
                values = value.values if hasattr(value, "values") else (
                    value if len(names) > 1 else (value,))
                found.add(values[names.index("case_id")])
    return found


# -- helpers ---------------------------------------------------------------------------------

def stderr_lines(proc: subprocess.CompletedProcess) -> list[str]:
    return [line for line in proc.stderr.splitlines() if line.strip()]


def no_partial_files(root: Path) -> None:
    leftovers = [p for p in root.rglob("*")
                 if p.name.endswith((".tmp", ".part")) or p.name.startswith(".")]
    assert not leftovers, leftovers


def tud_frames(tud: Path, count: int) -> list[Path]:
    return sorted((tud / "img1").glob("*.jpg"))[:count]


def write_avi(path: Path, tud: Path, frames: int = 30) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 480))
    assert writer.isOpened()
    for frame in tud_frames(tud, frames):
        writer.write(cv2.imread(str(frame)))
    writer.release()


def tiny_onnx(path: Path) -> None:
    """A valid ONNX graph, 1x3x64x64 in, [1, 7] out: not any detector's layout."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    weight = numpy_helper.from_array(np.ones((3, 7), np.float32), "w")
    axes = numpy_helper.from_array(np.array([2, 3], np.int64), "axes")
    graph = helper.make_graph(
        [helper.make_node("ReduceMean", ["images", "axes"], ["pooled"], keepdims=0),
         helper.make_node("MatMul", ["pooled", "w"], ["output"])],
        "tiny", [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])],
        [helper.make_tensor_value_info("output", TensorProto.FLOAT, [1, 7])], [weight, axes])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


# -- bad input through the command line: exit 2, one line, nothing written ---------------------
# Each builder gets (tmp_path, tud_campus) and returns (extra CLI args, fragments of the line).

Builder = Callable[[Path, Path], tuple[list[str], list[str]]]


def _empty_video(tmp: Path, tud: Path):
    (tmp / "clip.avi").write_bytes(b"")
    return ["--source", str(tmp / "clip.avi")], ["not a readable video", "clip.avi"]


def _random_bytes_video(tmp: Path, tud: Path):
    (tmp / "clip.mp4").write_bytes(np.random.default_rng(1).bytes(64 * 1024))
    return ["--source", str(tmp / "clip.mp4")], ["not a readable video", "clip.mp4"]


def _folder_of_non_images(tmp: Path, tud: Path):
    folder = tmp / "docs"
    (folder / "sub").mkdir(parents=True)
    (folder / "notes.txt").write_text("hello\n")
    (folder / "data.csv").write_text("1,2,3\n")
    return ["--source", str(folder)], ["no images in folder", str(folder)]


def _folder_of_undecodable_jpegs(tmp: Path, tud: Path):
    folder = tmp / "fake"
    folder.mkdir()
    for i in (1, 2, 3):
        (folder / f"{i:06d}.jpg").write_text("not a jpeg\n")
    return ["--source", str(folder)], ["cannot decode image", "000001.jpg"]


def _malformed_seqinfo(tmp: Path, tud: Path):
    seq = tmp / "seq"
    (seq / "img1").mkdir(parents=True)
    shutil.copy(tud_frames(tud, 1)[0], seq / "img1")
    (seq / "seqinfo.ini").write_text("[Sequence]\nname=X\nimDir=img1\nframeRate=fast\n")
    return ["--source", str(seq)], ["malformed", "seqinfo.ini", "frameRate"]


def _missing_device(tmp: Path, tud: Path):
    return ["--source", "57"], ["cannot open camera device 57"]


def _unreachable_stream(tmp: Path, tud: Path):
    return ["--source", "rtsp://127.0.0.1:9/x"], ["cannot open stream rtsp://127.0.0.1:9/x"]


def _config_file(text: str, *fragments: str) -> Builder:
    def build(tmp: Path, tud: Path):
        config = tmp / "mine.yml"
        config.write_text(text)
        return [str(config), "--source", str(tud)], [str(config), *fragments]
    return build


def _settings(*settings: str, fragments: list[str], model: bool = True) -> Builder:
    def build(tmp: Path, tud: Path):
        args = ["--source", str(tud)] + (model_args() if model else [])
        for setting in settings:
            args += ["--set", setting]
        return args, fragments
    return build


def _model_not_onnx(tmp: Path, tud: Path):
    model = tmp / "model.onnx"
    shutil.copy(REPO_ROOT / "README.md", model)
    return (["--source", str(tud), "--set", f"Network.Model={model}"],
            ["cannot load model", str(model)])


def _wrong_layout_real(tmp: Path, tud: Path):
    model = shared_path("models", "fastestdet_352.onnx")
    return (["--source", str(tud), "--set", f"Network.Model={model}",
             "--set", "Network.Architecture=yolox"], [str(model), "yolox", "[1, 85, 22, 22]"])


def _wrong_layout_tiny(tmp: Path, tud: Path):
    model = tmp / "tiny.onnx"
    tiny_onnx(model)
    return (["--source", str(tud), "--set", f"Network.Model={model}"], [str(model), "[1, 7]"])


BAD_INPUT: dict[str, Builder] = {
    "empty-video": _empty_video,
    "random-bytes-video": _random_bytes_video,
    "folder-of-non-images": _folder_of_non_images,
    "folder-of-undecodable-jpegs": _folder_of_undecodable_jpegs,
    "malformed-seqinfo": _malformed_seqinfo,
    "missing-device": _missing_device,
    "unreachable-stream": _unreachable_stream,
    "config-not-a-mapping": _config_file("- Tracker\n- Source\n", "expected a mapping"),
    "unknown-section": _config_file("Trackr:\n  Type: KCF\n", "Trackr.Type"),
    "wrong-type-file": _config_file('Source:\n  BufferSize: "big"\n', "Source.BufferSize",
                                    "must be int"),
    "wrong-type-list": _settings("Network.Classes=person", model=False,
                                 fragments=["Network.Classes", "must be list"]),
    "out-of-range-confidence": _settings("Network.Confidence=1.5", model=False,
                                         fragments=["Network.Confidence", "(0, 1]"]),
    "out-of-range-watchdog": _settings("Watchdog.Seconds=-1", model=False,
                                       fragments=["Watchdog.Seconds", ">= 0"]),
    "inconsistent-regime": _settings("Tracker.Regime.SlowFps=30",
                                     fragments=["SlowFps", "FastFps"]),
    "max-age-below-interval": _settings("Tracker.MaxAge=2", "Tracker.Interval=4",
                                        fragments=["Tracker.MaxAge", "Tracker.Interval"]),
    "model-not-onnx": _model_not_onnx,
    "onnx-wrong-layout-real": _wrong_layout_real,
    "onnx-wrong-layout-tiny": _wrong_layout_tiny,
    "unknown-architecture": _settings("Network.Architecture=resnet",
                                      fragments=["unknown detector architecture", "resnet",
                                                 "yolox"]),
    "missing-label-file": _settings("Network.Dataset=NOPE",
                                    fragments=["unknown dataset 'NOPE'", "coco"]),
    "unknown-class": _settings("Network.Classes=[unicorn]",
                               fragments=["unknown class 'unicorn'", "person"]),
    "unknown-tracker-lib": _settings("Tracker.Lib=foo", model=False,
                                     fragments=["Tracker.Lib", "opencv", "dlib"]),
    "tracker-of-other-lib": _settings("Tracker.Lib=dlib", "Tracker.Type=KCF", model=False,
                                      fragments=["KCF", "dlib", "opencv tracker"]),
}


@pytest.mark.parametrize("case_id", case_ids(*BAD_INPUT))
def test_bad_input(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    args, fragments = BAD_INPUT[case_id](tmp_path, tud_campus)
    out = tmp_path / "out"
    started = time.monotonic()
    proc = run_cli("--no-gui", *args, "--output", str(out), timeout=60)
    assert_bad_input(proc, out, *fragments)
    no_partial_files(tmp_path)
    if case_id == "unreachable-stream":
        assert time.monotonic() - started < 30, "the stream timeout did not bound the open"


# -- output folders that cannot be written -------------------------------------------------------

def _output_under_a_file(tmp: Path) -> tuple[Path, str]:
    (tmp / "file.txt").write_text("keep me\n")
    return tmp / "file.txt" / "out", "Not a directory"


def _output_is_a_file(tmp: Path) -> tuple[Path, str]:
    (tmp / "file.txt").write_text("keep me\n")
    return tmp / "file.txt", "File exists"


def _output_in_proc(tmp: Path) -> tuple[Path, str]:
    return Path("/proc/objecttracker-out"), "/proc/objecttracker-out"


OUTPUTS = {"output-under-a-file": _output_under_a_file, "output-is-a-file": _output_is_a_file,
           "output-in-proc": _output_in_proc}


@pytest.mark.parametrize("case_id", case_ids(*OUTPUTS))
def test_unwritable_output(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    out, fragment = OUTPUTS[case_id](tmp_path)
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   *model_args(), timeout=60)
    lines = stderr_lines(proc)
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "cannot write output folder" in lines[0] and fragment in lines[0], lines[0]
    if (tmp_path / "file.txt").exists():
        assert (tmp_path / "file.txt").read_text() == "keep me\n"
    assert sorted(p.name for p in tmp_path.iterdir()) in ([], ["file.txt"])


# -- a source that breaks during the run: exit 1, one line, the frames before it complete -------

def assert_source_error(proc: subprocess.CompletedProcess, out: Path, frames: int,
                        *fragments: str) -> dict:
    lines = stderr_lines(proc)
    assert proc.returncode == 1, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"].startswith("source_error: "), summary["end_reason"]
    assert summary["frames_in"] == summary["frames_out"] == frames
    names = sorted(p.name for p in (out / "frames").iterdir())
    assert names == [f"{i:06d}.yml" for i in range(1, frames + 1)]
    for name in names:  # every frame file whole
        assert read_yaml(out / "frames" / name)["frame"] == int(name[:6])
    rows = (out / "results.txt").read_text().splitlines()
    assert all(1 <= int(row.split(",")[0]) <= frames for row in rows)
    no_partial_files(out)
    return summary


@pytest.mark.parametrize("case_id", case_ids("corrupt-jpeg-mid-sequence"))
def test_corrupt_jpeg_mid_sequence(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    seq = tmp_path / "seq"
    seq.mkdir()
    for frame in tud_frames(tud_campus, 20):
        shutil.copy(frame, seq)
    (seq / "000010.jpg").write_bytes(np.random.default_rng(2).bytes(3000))
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(seq), "--output", str(out), *model_args())
    summary = assert_source_error(proc, out, 9, "cannot decode image", "000010.jpg")
    assert "000010.jpg" in summary["end_reason"]


@pytest.mark.parametrize("case_id", case_ids("truncated-video"))
def test_truncated_video(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    full = tmp_path / "full.avi"
    write_avi(full, tud_campus, 30)
    clip = tmp_path / "clip.avi"
    clip.write_bytes(full.read_bytes()[:10 * 1024])
    full.unlink()
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(clip), "--output", str(out), *model_args())
    if proc.returncode == 2:  # not even the first frame decoded: plain bad input
        assert_bad_input(proc, out, "not a readable video")
        return
    summary = read_yaml(out / "summary.yml")
    assert_source_error(proc, out, summary["frames_in"], "clip.avi", "of 30 frames",
                        "truncated")
    assert summary["frames_in"] < 30


# -- inputs that are odd but handled ---------------------------------------------------------------

def _frame_sizes(folder: Path) -> dict[int, tuple[int, int]]:
    sizes = {}
    for path in sorted(folder.glob("*.jpg")):
        height, width = cv2.imread(str(path)).shape[:2]
        sizes[int(path.stem)] = (width, height)
    return sizes


def assert_complete_run(proc: subprocess.CompletedProcess, out: Path, frames: int,
                        sizes: dict[int, tuple[int, int]] | None = None) -> list[str]:
    """Exit 0, no traceback, every frame written once; boxes finite and non-empty, and
    on key frames (the detector's boxes) inside their frame."""
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"] == "end_of_stream"
    assert summary["frames_in"] == summary["frames_out"] == frames
    assert sorted(p.name for p in (out / "frames").iterdir()) == \
        [f"{i:06d}.yml" for i in range(1, frames + 1)]
    keys = {i for i in range(1, frames + 1)
            if read_yaml(out / "frames" / f"{i:06d}.yml")["source"] == "network"}
    assert 1 in keys
    for row in (out / "results.txt").read_text().splitlines():
        index, _, x, y, w, h = (float(v) for v in row.split(",")[:6])
        assert all(math.isfinite(v) for v in (x, y, w, h)) and w > 0 and h > 0, row
        if sizes and int(index) in keys:
            width, height = sizes[int(index)]
            assert x >= 0 and y >= 0 and x + w <= width + 0.01 and y + h <= height + 0.01, row
    no_partial_files(out)
    return stderr_lines(proc)


@pytest.mark.parametrize("case_id", case_ids("mixed-frame-sizes"))
def test_mixed_frame_sizes(case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    folder = tmp_path / "mixed"
    folder.mkdir()
    shapes = [(320, 240), (640, 480), (800, 600)]
    for i, frame in enumerate(tud_frames(tud_campus, 12), start=1):
        image = cv2.resize(cv2.imread(str(frame)), shapes[i % 3])
        cv2.imwrite(str(folder / f"{i:06d}.jpg"), image)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(folder), "--output", str(out), *model_args(),
                   "--set", "Tracker.Interval=2", "--set", "Tracker.Type=KCF")
    assert_complete_run(proc, out, 12, _frame_sizes(folder))
    records = [read_yaml(out / "frames" / f"{i:06d}.yml") for i in range(1, 13)]
    assert any(r["objects"] for r in records)


@pytest.mark.parametrize("case_id, seq_length", [
    pytest.param("seqinfo-longer", 20, id="seqinfo-longer"),
    pytest.param("seqinfo-shorter", 6, id="seqinfo-shorter")])
def test_seqinfo_that_lies_about_length(case_id: str, seq_length: int, tmp_path: Path,
                                        tud_campus: Path) -> None:
    case_ids(case_id)
    seq = tmp_path / "seq"
    (seq / "img1").mkdir(parents=True)
    for frame in tud_frames(tud_campus, 12):
        os.symlink(frame, seq / "img1" / frame.name)
    (seq / "seqinfo.ini").write_text(
        f"[Sequence]\nname=Liar\nimDir=img1\nframeRate=25\nseqLength={seq_length}\n"
        "imWidth=640\nimHeight=480\nimExt=.jpg\n")
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(seq), "--output", str(out), *model_args())
    lines = assert_complete_run(proc, out, 12, {i: (640, 480) for i in range(1, 13)})
    warnings = [line for line in lines if f"seqLength={seq_length}" in line]
    assert len(warnings) == 1 and "12 .jpg files" in warnings[0], lines
    assert len(lines) == 2, lines  # the warning and the run's summary line


# -- detector output that is garbage (in-process: a wrapper around the real detector) ------------

class GarbageDetector(Detector):
    """The real detections, plus boxes and scores no detector should produce."""

    def __init__(self, inner: Detector, kind: str) -> None:
        self.inner, self.kind = inner, kind
        self.calls = 0

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        self.calls += 1
        height, width = frame.shape[:2]
        real = self.inner.detect(frame, frame_index)

        def det(x, y, w, h, score=0.9):
            return Detection((x, y, w, h), score, 0, "person")
        if self.kind == "boxes":
            garbage = [det(100, 100, 0, 0), det(100, 100, 50, 0), det(10, 10, -50, 50),
                       det(-500, -500, 100, 100), det(width + 10, height + 10, 50, 50),
                       det(width - 20, height - 30, 200, 200), det(-40, 10, 60, 80)]
        else:
            nan, inf = float("nan"), float("inf")
            garbage = [det(10, 10, 50, 50, nan), det(200, 200, 50, 50, inf),
                       det(nan, 10, 50, 50), det(10, 10, inf, 50), det(10, -inf, 50, 50)]
            garbage += [Detection(d.box, nan, d.class_id, d.label) for d in real[:2]]
        return real + garbage

    def close(self) -> None:
        self.inner.close()


@pytest.mark.parametrize("case_id, kind", [
    pytest.param("zero-area-and-out-of-frame-boxes", "boxes",
                 id="zero-area-and-out-of-frame-boxes"),
    pytest.param("nan-scores", "nan", id="nan-scores")])
def test_garbage_detections(case_id: str, kind: str, tmp_path: Path, tud_campus: Path,
                            yolox_model: Path) -> None:
    from logger.writers import RunWriter
    from pipeline.runner import Pipeline, build_detector
    from tests.test_pipeline import assert_every_frame_once, make_config

    case_ids(case_id)
    config = make_config(tud_campus, yolox_model, **{
        "Tracker.Interval": 2, "Source.MaxFrames": 20, "Tracker.Type": "MEDIANFLOW"})
    detector = GarbageDetector(build_detector(config), kind)
    writer = RunWriter(tmp_path)
    results: list = []
    summary = Pipeline(config, detector=detector).run([results.append, writer.write_frame])
    writer.close(summary)
    assert_every_frame_once(results, summary, 20)
    assert detector.calls == 10 and summary["detection_errors"] == 0
    assert any(r.objects for r in results)
    for result in results:
        for obj in result.objects:
            x, y, w, h = obj.box
            assert all(math.isfinite(v) for v in (x, y, w, h, obj.score)), (result.index, obj)
            assert w >= 1 and h >= 1 and 0 < obj.score <= 1, (result.index, obj)
            # overlaps the frame: a predicted (tracked) box may reach past the border,
            # as ground truth does; a detection's box is inside the frame
            assert x < 640 and y < 480 and x + w > 0 and y + h > 0, (result.index, obj)
            if result.source == "network":
                assert x >= 0 and y >= 0 and x + w <= 640 and y + h <= 480, (result.index, obj)
    for row in (tmp_path / "results.txt").read_text().splitlines():
        values = [float(v) for v in row.split(",")[2:7]]
        assert all(math.isfinite(v) for v in values), row
        x, y, w, h = values[:4]
        assert w > 0 and h > 0 and x < 640 and y < 480 and x + w > 0 and y + h > 0, row
    assert "nan" not in (tmp_path / "frames" / "000001.yml").read_text().lower()


# -- disk full ------------------------------------------------------------------------------------

def run_main(*argv: str) -> int:
    import objecttracker

    return objecttracker.main(["--no-gui", *argv])


@pytest.mark.parametrize("case_id", case_ids("disk-full-injected"))
def test_disk_full_injected(case_id: str, tmp_path: Path, tud_campus: Path, monkeypatch,
                            capfd) -> None:
    from logger.writers import RunWriter
    from pipeline.faults import Fault, faulty_sink

    full = Fault("raise", calls=[12],
                 error=lambda: OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)))
    write_frame = RunWriter.write_frame
    monkeypatch.setattr(RunWriter, "write_frame", lambda self, result: faulty_sink(
        lambda r: write_frame(self, r), full)(result))
    out = tmp_path / "out"
    status = run_main("--source", str(tud_campus), "--output", str(out), *model_args(),
                      "--set", "Source.MaxFrames=20")
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "cannot write output in" in lines[0] and "No space left on device" in lines[0]
    assert sorted(p.name for p in (out / "frames").iterdir()) == \
        [f"{i:06d}.yml" for i in range(1, 12)]
    assert not (out / "results.txt").exists() and not (out / "summary.yml").exists()
    no_partial_files(out)


@pytest.mark.parametrize("case_id", case_ids("disk-full-at-close"))
def test_disk_full_at_close(case_id: str, tmp_path: Path, tud_campus: Path, monkeypatch,
                            capfd) -> None:
    from logger.writers import RunWriter

    class FullAtClose:
        """results.txt.part whose final flush fails (the real file is closed first)."""

        def __init__(self, handle) -> None:
            self.handle = handle

        def write(self, text: str) -> int:
            return self.handle.write(text)

        def close(self) -> None:
            self.handle.close()
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    init = RunWriter.__init__

    def patched_init(self, *args, **kwargs) -> None:
        init(self, *args, **kwargs)
        self._results = FullAtClose(self._results)

    monkeypatch.setattr(RunWriter, "__init__", patched_init)
    out = tmp_path / "out"
    status = run_main("--source", str(tud_campus), "--output", str(out), *model_args(),
                      "--set", "Source.MaxFrames=8")
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "No space left on device" in lines[0]
    assert len(list((out / "frames").iterdir())) == 8
    assert not (out / "results.txt").exists() and not (out / "summary.yml").exists()
    no_partial_files(out)


@pytest.fixture
def tiny_tmpfs(tmp_path: Path):
    """A 64 KiB tmpfs (1024 inodes, so the space runs out, not the inodes), or skip."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k,nr_inodes=1024", "tmpfs",
                           str(mount)], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")
    try:
        yield mount
    finally:
        if subprocess.run(["umount", str(mount)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(mount)], capture_output=True)


@pytest.mark.parametrize("case_id", case_ids("disk-full-tmpfs"))
def test_disk_full_tmpfs(case_id: str, tiny_tmpfs: Path, tud_campus: Path) -> None:
    out = tiny_tmpfs / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   *model_args(), timeout=60)
    lines = stderr_lines(proc)
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "No space left on device" in lines[0] and str(out) in lines[0]
    no_partial_files(tiny_tmpfs)
    assert not (out / "results.txt").exists() and not (out / "summary.yml").exists()
    frames = sorted((out / "frames").iterdir())
    assert 0 < len(frames) < TUD_FRAMES
    for path in frames:  # whatever is there is whole
        assert read_yaml(path)["frame"] == int(path.name[:6])


# -- signals during a live (--realtime) run -----------------------------------------------------------

@pytest.mark.parametrize("case_id, signum, status, reason", [
    pytest.param("sigint-realtime", signal.SIGINT, 130, "interrupted", id="sigint-realtime"),
    pytest.param("sigterm-realtime", signal.SIGTERM, 143, "terminated",
                 id="sigterm-realtime")])
def test_signal_during_realtime_run(case_id: str, signum: int, status: int, reason: str,
                                    tmp_path: Path, tud_campus: Path) -> None:
    case_ids(case_id)
    out = tmp_path / "out"
    frames_dir = out / "frames"
    returncode, stderr = signal_after_frames(
        ["--realtime", "--source", str(tud_campus), "--set", "Tracker.Type=MOSSE"], out, signum)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert returncode == status, stderr
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert f"end: {reason}" in lines[0], lines[0]
    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"] == reason and summary["live"] is True
    n_files = len(list(frames_dir.glob("*.yml")))
    assert summary["frames_out"] == n_files < TUD_FRAMES
    assert summary["frames_in"] >= summary["frames_out"]
    no_partial_files(out)



# -- safety: no shell, no unsafe YAML ----------------------------------------------------------

def _product_sources() -> list[Path]:
    skip = {".venv", "tests", ".git", "build", "__pycache__"}
    return [p for p in REPO_ROOT.rglob("*.py")
            if not skip & set(p.relative_to(REPO_ROOT).parts)]


def test_no_shell_and_no_unsafe_yaml_in_the_product() -> None:
    """YAML only through safe_load; no shell anywhere; processes are started only by
    pipeline/assets.py (apt-get download, dpkg-deb -x, as argument lists) and by the
    benchmarks in bench/ (a fresh Python on themselves), never with user input."""
    import re

    unsafe = re.compile(r"shell\s*=\s*True|os\.system\(|os\.popen\(|os\.exec\w*\(|"
                        r"yaml\.(load|unsafe_load|full_load|load_all)\(|Loader\s*=|"
                        r"\beval\(|\bexec\(|pickle")
    spawn = re.compile(r"\bsubprocess\b|\bPopen\(")
    for path in _product_sources():
        text = path.read_text(encoding="utf-8", errors="replace")
        rel = path.relative_to(REPO_ROOT).as_posix()
        assert not unsafe.search(text), f"{rel}: {unsafe.search(text).group(0)}"
        if rel != "pipeline/assets.py" and not rel.startswith("bench/"):
            assert not spawn.search(text), f"{rel} starts processes"
    assets = (REPO_ROOT / "pipeline" / "assets.py").read_text(encoding="utf-8")
    calls = re.findall(r"_run\((\[[^\]]*\]|\w+)", assets)
    assert calls and all(c.startswith("[") or c in ("download", "cmd") for c in calls), calls
