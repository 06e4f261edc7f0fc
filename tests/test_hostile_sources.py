"""Hostile sources and output folders, found by an adversarial pass, run as a user would.

Each case drives the real command line (or, where the promise is about the library
call itself, the real :func:`~objecttracker.camera.sources.open_source`) and checks the
exit status, the one stderr line and what is left on disk:

* a video beside a MOT ``seqinfo.ini`` is opened exactly as the same file given directly
  (a truncated one exits 1; a ``seqLength`` that disagrees is a warning line);
* a folder (or printf pattern) of frames whose entry is a dangling symlink or a FIFO
  stops the run at that frame, never renumbering the later ones;
* ``frames/`` (or ``snapshots/``) in the output folder that is a symlink is refused
  before anything is cleared;
* a pattern whose field makes names too long is refused before any name is formatted;
* a FIFO, a device, a symlink loop as the source: one line, never blocking;
* control characters in a path never break the line; OpenCV prints nothing of its own;
* paths that are not UTF-8 run to the end, written with backslash escapes.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tracemalloc
from pathlib import Path

import cv2
import pytest

from objecttracker.camera.sources import open_source
from objecttracker.core.errors import UserError
from tests.conftest import REPO_ROOT
from tests.test_bad_inputs import (assert_complete_run, assert_source_error, no_partial_files,
                                   stderr_lines, tud_frames, write_avi)
from tests.test_cli import SCRIPT, assert_bad_input, cli_env, model_args, read_yaml, run_cli

AVI_FRAMES = 30


def truncated_avi(path: Path, tud: Path, keep: float = 0.4) -> None:
    """A 30-frame MJPG AVI of TUD-Campus cut to its first ``keep`` of bytes."""
    full = path.with_name("full-" + path.name)
    write_avi(full, tud, AVI_FRAMES)
    data = full.read_bytes()
    path.write_bytes(data[:int(len(data) * keep)])
    full.unlink()


def mot_folder(seq: Path, seq_length: int) -> Path:
    """A MOT sequence folder without its image folder (as ../shared's PETS09-S2L1):
    ``seqinfo.ini`` whose ``imDir`` is absent, so the video beside it is the source."""
    seq.mkdir(parents=True, exist_ok=True)
    (seq / "seqinfo.ini").write_text(
        f"[Sequence]\nname=Cut\nimDir=img1\nframeRate=25\nseqLength={seq_length}\n"
        "imWidth=640\nimHeight=480\nimExt=.jpg\n")
    return seq


def frame_folder(folder: Path, tud: Path, frames: int = 20) -> Path:
    """``folder`` holding the first ``frames`` TUD-Campus frames (symlinks to them)."""
    folder.mkdir(parents=True, exist_ok=True)
    for frame in tud_frames(tud, frames):
        os.symlink(frame, folder / frame.name)
    return folder


def run_without_opencv_log_level(*args: str) -> subprocess.CompletedProcess:
    """``run_cli`` without the ``OPENCV_LOG_LEVEL=ERROR`` the tests set: a user's
    environment, where OpenCV's default level also prints its warnings."""
    env = cli_env()
    env.pop("OPENCV_LOG_LEVEL", None)
    return subprocess.run([sys.executable, SCRIPT, *args], cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


# -- 1. a video beside seqinfo.ini is opened as the same video given directly ---------------------

@pytest.mark.parametrize("case_id", ["mot-truncated-video"])
def test_truncated_video_in_a_mot_folder_fails_as_the_video_does(
        case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    seq = mot_folder(tmp_path / "Cut", AVI_FRAMES)
    truncated_avi(seq / "clip.avi", tud_campus)
    direct = run_cli("--no-gui", "--source", str(seq / "clip.avi"),
                     "--output", str(tmp_path / "direct"), *model_args())
    delivered = read_yaml(tmp_path / "direct" / "summary.yml")["frames_in"]
    assert 0 < delivered < AVI_FRAMES
    assert_source_error(direct, tmp_path / "direct", delivered,
                        f"ended after {delivered} of {AVI_FRAMES} frames")

    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(seq), "--output", str(out), *model_args())
    summary = assert_source_error(proc, out, delivered, "MOT sequence Cut", "clip.avi",
                                  f"ended after {delivered} of {AVI_FRAMES} frames",
                                  "truncated")
    assert "truncated" in summary["end_reason"]


@pytest.mark.parametrize("case_id", ["mot-video-seqlength-longer"])
def test_seqlength_longer_than_the_mot_video_is_a_warning(
        case_id: str, tmp_path: Path, tud_campus: Path) -> None:
    """As beside an image folder (``seqinfo-longer``): the file's own frames are run,
    ``seqLength`` only warns; the truncation check keeps the video header's count."""
    seq = mot_folder(tmp_path / "Liar", 300)
    write_avi(seq / "clip.avi", tud_campus, AVI_FRAMES)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(seq), "--output", str(out), *model_args())
    lines = assert_complete_run(proc, out, AVI_FRAMES)
    warnings = [line for line in lines if "seqLength=300" in line]
    assert len(warnings) == 1 and f"has {AVI_FRAMES} frames" in warnings[0], lines
    assert len(lines) == 2, lines  # the warning and the run's summary line


# -- 2. a hole in a folder of frames stops the run at that frame ---------------------------------

def _dangling(entry: Path) -> str:
    entry.unlink()
    os.symlink(entry.parent / "gone.jpg", entry)
    return "dangling symlink"


def _fifo(entry: Path) -> str:
    entry.unlink()
    os.mkfifo(entry)
    return "not a regular file (a FIFO)"


@pytest.mark.parametrize("case_id, make_hole, as_pattern", [
    pytest.param("dangling-symlink-mid-folder", _dangling, False,
                 id="dangling-symlink-mid-folder"),
    pytest.param("fifo-mid-folder", _fifo, False, id="fifo-mid-folder"),
    pytest.param("dangling-symlink-mid-pattern", _dangling, True,
                 id="dangling-symlink-mid-pattern")])
def test_hole_in_a_frame_folder_stops_the_run_at_that_frame(
        case_id: str, make_hole, as_pattern: bool, tmp_path: Path, tud_campus: Path) -> None:
    folder = frame_folder(tmp_path / "seq", tud_campus)
    reason = make_hole(folder / "000010.jpg")
    source = folder / "%06d.jpg" if as_pattern else folder
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(source), "--output", str(out), *model_args())
    summary = assert_source_error(proc, out, 9, "000010.jpg", reason)
    assert "000010.jpg" in summary["end_reason"]


# -- 3. frames/ that is a symlink is refused before anything is cleared -----------------------

@pytest.mark.parametrize("case_id, name, victim", [
    pytest.param("frames-is-a-symlink", "frames", "000001.yml", id="frames-is-a-symlink"),
    pytest.param("snapshots-is-a-symlink", "snapshots", "frame_000001.png",
                 id="snapshots-is-a-symlink")])
def test_symlinked_subfolder_of_the_output_is_refused(
        case_id: str, name: str, victim: str, tmp_path: Path, tud_campus: Path) -> None:
    other = tmp_path / "other"
    other.mkdir()
    (other / victim).write_text("someone else's file\n")
    (other / "notes.txt").write_text("keep\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / name).symlink_to(other)
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   *model_args(), "--set", "Source.MaxFrames=3")
    lines = stderr_lines(proc)
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"{name} is a symlink" in lines[0] and str(out) in lines[0], lines[0]
    assert sorted(p.name for p in other.iterdir()) == sorted([victim, "notes.txt"])
    assert (other / victim).read_text() == "someone else's file\n"
    assert [p.name for p in out.iterdir()] == [name] and (out / name).is_symlink()


# -- 4. a pattern's field width is checked before any name is formatted ------------------------

@pytest.mark.parametrize("case_id, field", [
    pytest.param("pattern-field-too-wide", "%0300d", id="pattern-field-too-wide"),
    pytest.param("pattern-field-huge", "%0999999999d", id="pattern-field-huge")])
def test_pattern_whose_names_would_be_too_long_is_refused(
        case_id: str, field: str, tmp_path: Path, tud_campus: Path) -> None:
    folder = frame_folder(tmp_path / "img", tud_campus, 3)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(folder / f"{field}.jpg"),
                   "--output", str(out), *model_args())
    line = assert_bad_input(proc, out, "bad image pattern", field,
                            f"field width of {field.lstrip('%0').rstrip('d')}", "255")
    assert "File name too long" not in line


def test_huge_pattern_field_is_never_formatted(tmp_path: Path) -> None:
    """What "at once" means without a clock: ``%0999999999d`` formatted is a 1 GB string
    (3.9 GB at its peak); refused, the open allocates a few kilobytes."""
    tracemalloc.start()
    try:
        with pytest.raises(UserError, match="field width of 999999999"):
            open_source(str(tmp_path / "%0999999999d.jpg"))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20, peak


# -- 5. a FIFO, a device, a symlink loop as the source -----------------------------------------

def _fifo_source(tmp: Path) -> tuple[Path, list[str]]:
    os.mkfifo(tmp / "x.avi")  # nothing ever writes to it: reading it would block forever
    return tmp / "x.avi", ["not a regular file (a FIFO)"]


def _device_source(tmp: Path) -> tuple[Path, list[str]]:
    return Path("/dev/zero"), ["not a regular file (a character device)"]


def _symlink_loop_source(tmp: Path) -> tuple[Path, list[str]]:
    (tmp / "a.avi").symlink_to(tmp / "b.avi")
    (tmp / "b.avi").symlink_to(tmp / "a.avi")
    return tmp / "a.avi", ["symlink loop"]


def _dangling_source(tmp: Path) -> tuple[Path, list[str]]:
    (tmp / "clip.avi").symlink_to(tmp / "moved.avi")
    return tmp / "clip.avi", ["path does not exist", "dangling symlink", "moved.avi"]


@pytest.mark.parametrize("case_id, make", [
    pytest.param("fifo-as-source", _fifo_source, id="fifo-as-source"),
    pytest.param("device-as-source", _device_source, id="device-as-source"),
    pytest.param("symlink-loop-source", _symlink_loop_source, id="symlink-loop-source"),
    pytest.param("dangling-symlink-source", _dangling_source, id="dangling-symlink-source")])
def test_source_that_is_no_regular_file_is_one_line(case_id: str, make, tmp_path: Path) -> None:
    source, fragments = make(tmp_path)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(source), "--output", str(out), *model_args())
    line = assert_bad_input(proc, out, str(source), *fragments)
    assert "path does not exist" not in line or case_id == "dangling-symlink-source", line


# -- 6. a newline in a path never breaks the line --------------------------------------------------

def test_newline_in_a_missing_source_path_is_one_line(tmp_path: Path) -> None:
    source = tmp_path / "two\nlines.avi"
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(source), "--output", str(out), *model_args())
    assert_bad_input(proc, out, "path does not exist", "two\\nlines.avi")


@pytest.mark.parametrize("case_id", ["newline-in-source-path"])
def test_newline_in_source_paths_is_one_line(case_id: str, tmp_path: Path,
                                             tud_campus: Path) -> None:
    """A folder named with a newline: the source error that ends the run (exit 1) and
    the seqLength warning are each one line, the newline shown as ``\\n``."""
    folder = frame_folder(tmp_path / "two\nlines", tud_campus, 6)
    _dangling(folder / "000004.jpg")
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(folder), "--output", str(out), *model_args())
    assert_source_error(proc, out, 3, "two\\nlines", "000004.jpg")

    seq = mot_folder(tmp_path / "mot\nseq", 300)
    write_avi(seq / "clip.avi", tud_campus, 6)
    out = tmp_path / "out2"
    proc = run_cli("--no-gui", "--source", str(seq), "--output", str(out), *model_args())
    lines = assert_complete_run(proc, out, 6)
    assert len(lines) == 2 and "mot\\nseq" in lines[0] and "seqLength=300" in lines[0], lines


# -- 7. OpenCV prints nothing of its own -----------------------------------------------------------

def _unknown_fourcc(tmp: Path, tud: Path) -> tuple[str, list[str]]:
    write_avi(tmp / "full.avi", tud, 5)
    data = (tmp / "full.avi").read_bytes()
    assert data.count(b"MJPG") >= 1
    (tmp / "clip.avi").write_bytes(data.replace(b"MJPG", b"QQQQ"))
    return str(tmp / "clip.avi"), ["not a readable video", "clip.avi"]


@pytest.mark.parametrize("case_id", ["unknown-fourcc-video"])
def test_video_opencv_cannot_decode_is_our_line_only(case_id: str, tmp_path: Path,
                                                     tud_campus: Path) -> None:
    source, fragments = _unknown_fourcc(tmp_path, tud_campus)
    for name, run in (("out", run_cli), ("out-user-env", run_without_opencv_log_level)):
        out = tmp_path / name
        proc = run("--no-gui", "--source", source, "--output", str(out), *model_args())
        line = assert_bad_input(proc, out, *fragments)
        assert "[ERROR" not in proc.stderr and line.startswith("objecttracker: error:"), line


def test_missing_device_in_a_users_environment_is_our_line_only(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = run_without_opencv_log_level("--no-gui", "--source", "57", "--output", str(out),
                                        *model_args())
    assert_bad_input(proc, out, "cannot open camera device 57")


def test_opencv_log_level_is_restored_after_an_open(tmp_path: Path, tud_campus: Path) -> None:
    source, _ = _unknown_fourcc(tmp_path, tud_campus)
    before = cv2.utils.logging.getLogLevel()
    with pytest.raises(UserError, match="not a readable video"):
        open_source(source)
    with open_source(tud_campus) as frames:
        assert frames.read() is not None
    assert cv2.utils.logging.getLogLevel() == before


# -- 8. paths that are not UTF-8 ----------------------------------------------------------------

def non_utf8(parent: Path, name: bytes) -> Path:
    """``parent / name`` where ``name`` holds a byte that is not UTF-8 (0xff), as Python
    names it (``os.fsdecode``: a surrogate escape); skip where the file system refuses."""
    path = Path(os.fsdecode(os.fsencode(parent) + b"/" + name))
    try:
        path.mkdir()
        path.rmdir()
    except OSError as exc:
        pytest.skip(f"this file system takes no non-UTF-8 names: {exc}")
    return path


@pytest.mark.parametrize("case_id, kind", [
    pytest.param("non-utf8-paths", "folder", id="non-utf8-paths"),
    pytest.param("non-utf8-video-name", "video", id="non-utf8-video-name")])
def test_paths_that_are_not_utf8_run_to_the_end(case_id: str, kind: str, tmp_path: Path,
                                                tud_campus: Path) -> None:
    out = non_utf8(tmp_path, b"out\xff")
    if kind == "folder":
        source, frames = frame_folder(non_utf8(tmp_path, b"src\xff"), tud_campus, 5), 5
    else:  # OpenCV's binding crashes (SIGSEGV) on such a str: it gets /proc/self/fd/N
        source, frames = non_utf8(tmp_path, b"clip\xff.avi"), 12
        write_avi(tmp_path / "clip.avi", tud_campus, frames)  # cv2 cannot take the name
        (tmp_path / "clip.avi").rename(source)
    proc = run_cli("--no-gui", "--source", str(source), "--output", str(out), *model_args())
    assert_complete_run(proc, out, frames)
    text = (out / "summary.yml").read_bytes().decode("utf-8")  # valid UTF-8
    summary = read_yaml(out / "summary.yml")
    escaped = os.fsencode(source).decode("utf-8", "backslashreplace")
    assert "\\xff" in escaped and summary["config"]["Source"]["Path"] == escaped
    assert summary["config"]["Logger"]["Path"].endswith("out\\xff")
    assert "\\udcff" not in text.lower()
    no_partial_files(out)


def test_newline_in_the_output_path_keeps_the_report_one_line(tmp_path, tud_campus,
                                                               yolox_model) -> None:
    """The final report names the output folder: a newline in it is shown as ``\\n``."""
    out = tmp_path / "o\nut"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   *model_args(), "--set", "Source.MaxFrames=3")
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 0, proc.stderr
    assert len(lines) == 1 and lines[0].endswith("output in " + str(tmp_path) + "/o\\nut")


@pytest.mark.parametrize("backend", ["onnxruntime", "opencv"])
def test_a_model_whose_path_is_not_utf8_loads(backend: str, tmp_path: Path, tud_campus: Path,
                                               yolox_model: Path) -> None:
    """onnxruntime refuses such a str and OpenCV may crash on it: the backend gets
    ``/proc/self/fd/N`` of the model (core.paths.native_path)."""
    model = non_utf8(tmp_path, b"m\xff.onnx")
    shutil.copy(yolox_model, model)
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", str(tud_campus), "--output", str(out),
                   "--set", f"Network.Model={model}", "--set", f"Network.Backend={backend}",
                   "--set", "Source.MaxFrames=5")
    assert_complete_run(proc, out, 5)
