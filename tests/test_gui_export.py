"""Exporting a finished run as an annotated video (objecttracker.gui.export), on real
TUD-Campus runs: the video has the run's frames and size, the boxes are where
results.txt says (in their ID colours), frames without objects are the plain frames, a
run that began at frame N starts there; unfinished runs, missing folders and live
sources are refused in one line, a cancel leaves nothing, and the command's exit
statuses follow the project's conventions."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from objecttracker.camera.sources import open_source, start_at
from objecttracker.core.errors import UserError
from objecttracker.gui.export import (DrawnObject, ExportCancelled, export_annotated, load_run,
                                      main, objects_by_frame)
from objecttracker.gui.render import draw_tracks, id_color
from objecttracker.logger.folder import OutputFolder
from objecttracker.pipeline.assembly import PartWrappers, open_run
from objecttracker.pipeline.config import load_with_overrides
from tests.conftest import REPO_ROOT, shared_path
from tests.test_bad_inputs import no_partial_files

FRAMES = 30
SEEK_START, SEEK_FRAMES = 11, 12


@pytest.fixture(scope="module")
def tud() -> Path:
    return shared_path("data", "mot15", "TUD-Campus")


@pytest.fixture(scope="module")
def tud_run(tud: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished headless run of TUD-Campus's first 30 frames, by the command line."""
    out = tmp_path_factory.mktemp("export") / "run"
    done = subprocess.run([sys.executable, str(REPO_ROOT / "objecttracker.py"), "--no-gui",
                           "--source", str(tud), "--output", str(out),
                           "--set", f"Source.MaxFrames={FRAMES}"],
                          cwd=REPO_ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def seek_run(tud: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished run that began at frame 11 (as a GUI seek starts one), 12 frames."""
    out = tmp_path_factory.mktemp("export") / "seek"
    config = load_with_overrides(None, [f"Source.Path={tud}", f"Logger.Path={out}",
                                        f"Source.MaxFrames={SEEK_FRAMES}"])
    opened = open_run(config, wrappers=PartWrappers(source=lambda s: start_at(s, SEEK_START)))
    assert opened.writer is not None
    try:
        summary = opened.pipeline.run([opened.writer.write_frame])
        opened.writer.close(summary)
    finally:
        opened.pipeline.close()
    assert summary["frames_out"] == SEEK_FRAMES
    return out


def copy_run(run: Path, target: Path, frame_files: bool = True) -> Path:
    """A copy of ``run``; without ``frame_files`` as a run with ``Logger.FrameFiles:
    false`` leaves it (no frames/ folder)."""
    shutil.copytree(run, target)
    if not frame_files:
        shutil.rmtree(target / "frames")
    return target


def read_video(path: Path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened(), path
    frames = []
    while (frame := capture.read())[0]:
        frames.append(frame[1])
    capture.release()
    return frames


def source_frames(tud: Path, first: int, count: int) -> list[np.ndarray]:
    with start_at(open_source(tud), first) as source:
        return [source.read() for _ in range(count)]


def result_rows(run: Path) -> dict[int, list[tuple[int, float, float, float, float]]]:
    rows: dict[int, list[tuple[int, float, float, float, float]]] = {}
    for line in (run / "results.txt").read_text().splitlines():
        f = line.split(",")
        rows.setdefault(int(f[0]), []).append((int(f[1]), *map(float, f[2:6])))
    return rows


def edge_match(image: np.ndarray, row: tuple[int, float, float, float, float]) -> float:
    """The share of a box's left, right and bottom edge pixels (inside the frame) that
    have its ID's colour, give or take the codec's error (the top edge carries labels)."""
    track, x, y, w, h = row
    x1, y1, x2, y2 = int(x), int(y), int(x + w), int(y + h)
    points = [(x1, v) for v in range(y1 + int(h) // 4, y2 - 4)] \
        + [(x2, v) for v in range(y1 + int(h) // 4, y2 - 4)] \
        + [(u, y2) for u in range(x1 + 4, x2 - 4)]
    height, width = image.shape[:2]
    inside = [(u, v) for u, v in points if 0 <= u < width and 0 <= v < height]
    if not inside:
        return 1.0
    colour = np.array(id_color(track), int)
    diffs = [np.abs(image[v, u].astype(int) - colour).max() for u, v in inside]
    return float(np.mean(np.array(diffs) <= 60))


def mean_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(int) - b.astype(int)).mean())


# -- the video ----------------------------------------------------------------------------

def test_the_video_has_the_runs_frames_size_and_rate(tud_run, tud, tmp_path) -> None:
    target = tmp_path / "annotated.mp4"
    calls: list[tuple[int, int | None]] = []
    info = export_annotated(tud_run, target, progress=lambda d, t: calls.append((d, t)))
    frames = read_video(target)
    summary = yaml.safe_load((tud_run / "summary.yml").read_text())
    assert len(frames) == info.frames == summary["frames_out"] == FRAMES
    height, width = source_frames(tud, 1, 1)[0].shape[:2]
    assert {f.shape for f in frames} == {(height, width, 3)}
    assert info.size == (width, height) and info.path == target
    assert info.fps == pytest.approx(25.0)  # TUD-Campus's seqinfo frameRate
    assert calls == [(done, FRAMES) for done in range(1, FRAMES + 1)]
    no_partial_files(tmp_path)


def test_boxes_are_drawn_where_results_txt_says_in_their_id_colours(tud_run, tud,
                                                                    tmp_path) -> None:
    target = tmp_path / "annotated.mp4"
    export_annotated(tud_run, target)
    frames, plain = read_video(target), source_frames(tud, 1, FRAMES)
    rows = result_rows(tud_run)
    assert set(rows) == set(range(1, FRAMES + 1))  # TUD-Campus: people in every frame
    drawn = [edge_match(frames[n - 1], row) for n, boxes in rows.items() for row in boxes]
    unpainted = [edge_match(plain[n - 1], row) for n, boxes in rows.items() for row in boxes]
    assert len(drawn) > 100
    assert np.mean(np.array(drawn) >= 0.5) >= 0.95, sorted(drawn)[:10]
    assert np.mean(np.array(unpainted) >= 0.5) <= 0.05  # the check sees the drawing


def test_frames_without_rows_are_the_plain_frames_from_results_txt(tud_run, tud,
                                                                   tmp_path) -> None:
    """Without frame files the objects come from results.txt; frames 5 and 6 with their
    rows removed come out as the source's frames."""
    run = copy_run(tud_run, tmp_path / "run", frame_files=False)
    kept = [line for line in (run / "results.txt").read_text().splitlines(keepends=True)
            if line.split(",")[0] not in ("5", "6")]
    (run / "results.txt").write_text("".join(kept))
    target = tmp_path / "plain.avi"
    info = export_annotated(run, target)
    frames, plain = read_video(target), source_frames(tud, 1, FRAMES)
    assert len(frames) == info.frames == FRAMES
    diffs = [mean_diff(f, p) for f, p in zip(frames, plain)]
    assert max(diffs[4], diffs[5]) < 2.5  # codec error only
    assert min(diffs[:4] + diffs[6:]) > max(diffs[4], diffs[5])  # the others are drawn on
    rows = result_rows(run)
    near = [edge_match(frames[n - 1], row) >= 0.5 for n in (4, 7) for row in rows[n]]
    assert np.mean(near) >= 0.8


def test_results_txt_objects_carry_no_label(tud_run, tmp_path) -> None:
    run = copy_run(tud_run, tmp_path / "run", frame_files=False)
    frames = list(objects_by_frame(load_run(run)))
    assert [index for index, _ in frames] == list(range(1, FRAMES + 1))
    first = frames[0][1][0]
    assert isinstance(first, DrawnObject) and first.label == "" and first.id >= 1
    labelled = list(objects_by_frame(load_run(tud_run)))
    assert labelled[0][1][0].label == "person"
    assert [o.box for o in labelled[0][1]] == [o.box for o in frames[0][1]]


@pytest.mark.parametrize("frame_files", [True, False])
def test_a_run_that_began_at_frame_n_is_exported_from_there(seek_run, tud, tmp_path,
                                                            frame_files) -> None:
    run = copy_run(seek_run, tmp_path / "run", frame_files)
    loaded = load_run(run)
    assert (loaded.first, loaded.count) == (SEEK_START, SEEK_FRAMES)
    target = tmp_path / "seek.avi"
    info = export_annotated(run, target)
    frames = read_video(target)
    assert len(frames) == info.frames == SEEK_FRAMES
    # Source frames 10..23: each exported frame is frame 11.. drawn on, not a neighbour.
    plain = source_frames(tud, SEEK_START - 1, SEEK_FRAMES + 2)
    for j, (got, (index, objects)) in enumerate(zip(frames, objects_by_frame(loaded))):
        assert index == SEEK_START + j
        candidates = [draw_tracks(plain[k].copy(), objects, 1.0) for k in (j, j + 1, j + 2)]
        diffs = [mean_diff(got, candidate) for candidate in candidates]
        assert diffs[1] < min(diffs[0], diffs[2]) * 0.8, (index, diffs)


# -- refusals ------------------------------------------------------------------------------

def refused(run: Path, tmp_path: Path, match: str, **kwargs) -> None:
    target = tmp_path / "refused.mp4"
    with pytest.raises(UserError, match=match) as caught:
        export_annotated(run, target, **kwargs)
    assert "\n" not in str(caught.value)
    assert not target.exists()
    no_partial_files(tmp_path)


def test_a_missing_folder_is_refused(tmp_path) -> None:
    refused(tmp_path / "nowhere", tmp_path, "no such output folder")


def test_a_folder_that_is_no_run_is_refused(tmp_path) -> None:
    (tmp_path / "empty").mkdir()
    refused(tmp_path / "empty", tmp_path, r"not a run's output folder \(no summary.yml\)")


def test_an_unfinished_run_is_refused(tud_run, tmp_path) -> None:
    """The marker a run leaves until it finishes (also after a crash or SIGKILL)."""
    run = copy_run(tud_run, tmp_path / "run")
    folder = OutputFolder(run)
    folder.begin()  # what a run does first: summary.yml says incomplete
    folder.release()  # as a killed run leaves it: no lock, the marker stays
    refused(run, tmp_path, "its run did not finish")


def test_a_run_without_summary_but_partial_results_is_unfinished(tud_run, tmp_path) -> None:
    run = copy_run(tud_run, tmp_path / "run")
    (run / "summary.yml").unlink()
    (run / "results.txt").rename(run / "results.txt.part")
    with pytest.raises(UserError, match="its run has not finished"):
        export_annotated(run, tmp_path / "x.mp4")


@pytest.mark.parametrize("live", ["0", "rtsp://127.0.0.1:9/none"])
def test_a_live_source_is_refused_without_opening_it(tud_run, tmp_path, live) -> None:
    refused(tud_run, tmp_path, "cannot export a live source: nothing to re-read",
            source=live)


def test_a_run_of_a_camera_is_refused(tud_run, tmp_path) -> None:
    run = copy_run(tud_run, tmp_path / "run")
    summary = yaml.safe_load((run / "summary.yml").read_text())
    summary["config"]["Source"]["Path"] = 0
    (run / "summary.yml").write_text(yaml.safe_dump(summary))
    refused(run, tmp_path, "cannot export a live source: nothing to re-read")


def test_a_source_shorter_than_the_run_is_refused(tud_run, tud, tmp_path) -> None:
    short = tmp_path / "short"
    short.mkdir()
    for path in sorted((tud / "img1").glob("*.jpg"))[:10]:
        shutil.copy(path, short / path.name)
    refused(tud_run, tmp_path, "source ended at frame 10, before the run's last frame 30",
            source=str(short))


def test_damaged_results_are_refused_naming_the_file(tud_run, tmp_path) -> None:
    run = copy_run(tud_run, tmp_path / "run", frame_files=False)
    with (run / "results.txt").open("a") as handle:
        handle.write("31,x,1,2,3\n")
    refused(run, tmp_path, r"results.txt: line \d+: not a MOTChallenge row")


# -- cancelling ------------------------------------------------------------------------------

def test_a_cancel_leaves_no_partial_file_and_an_old_one_untouched(tud_run, tmp_path) -> None:
    target = tmp_path / "annotated.mp4"
    target.write_bytes(b"an earlier export")
    seen: list[int] = []

    def stop_at_5(done: int, total: int | None) -> bool:
        seen.append(done)
        return done < 5

    with pytest.raises(ExportCancelled, match="cancelled after 5 of 30 frames"):
        export_annotated(tud_run, target, progress=stop_at_5)
    assert seen == [1, 2, 3, 4, 5]
    assert target.read_bytes() == b"an earlier export"
    no_partial_files(tmp_path)
    target.unlink()
    with pytest.raises(ExportCancelled):
        export_annotated(tud_run, target, progress=lambda done, total: False)
    assert not target.exists()
    no_partial_files(tmp_path)


# -- the command line ----------------------------------------------------------------------

def test_the_command_exports_with_one_summary_line(tud_run, tmp_path) -> None:
    target = tmp_path / "out.mp4"
    done = subprocess.run([sys.executable, "-m", "objecttracker.gui.export", str(tud_run),
                           str(target)], cwd=REPO_ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout == ""
    assert done.stderr.splitlines() == [
        f"objecttracker: exported {FRAMES} frames (640x480, 25 fps) to {target}"]
    assert len(read_video(target)) == FRAMES


def one_error_line(capsys: pytest.CaptureFixture[str], status: int) -> str:
    assert status == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("objecttracker: error: "), err
    return lines[0]


def test_the_command_refuses_bad_input_in_one_line_exit_2(tud_run, tmp_path, capsys) -> None:
    assert "no such output folder" in one_error_line(
        capsys, main([str(tmp_path / "nowhere"), str(tmp_path / "a.mp4")]))
    assert "nothing to re-read" in one_error_line(
        capsys, main([str(tud_run), str(tmp_path / "a.mp4"), "--source", "0"]))
    assert "unknown video type '.txt'" in one_error_line(
        capsys, main([str(tud_run), str(tmp_path / "a.txt")]))
    assert "does not exist" in one_error_line(
        capsys, main([str(tud_run), str(tmp_path / "no" / "a.mp4")]))
    with pytest.raises(SystemExit) as exited:
        main([str(tud_run)])
    assert one_error_line(capsys, exited.value.code).endswith("(see --help)")
    assert not list(tmp_path.iterdir())
