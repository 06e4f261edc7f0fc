"""Recording the Output view (objecttracker.gui.recorder): videos read back by OpenCV
with the right frame count and size, snapshots, one-line errors for paths that cannot
be written, and never a temporary file left behind.  Real TUD-Campus frames (640x480),
annotated the way the Output view draws them."""

from __future__ import annotations

import gc
from pathlib import Path

import cv2
import numpy as np
import pytest

from objecttracker.core.errors import UserError
from objecttracker.core.types import TrackedObject
from objecttracker.gui.recorder import (CODECS, RecordingInfo, VideoRecorder, letterbox,
                                        save_snapshot, temporary_name)
from objecttracker.gui.render import draw_caption, draw_tracks
from tests.test_bad_inputs import no_partial_files


def tud_frames(tud: Path, count: int) -> list[np.ndarray]:
    """The first ``count`` TUD-Campus frames, each with a drawn track and a caption."""
    frames = []
    for i, path in enumerate(sorted((tud / "img1").glob("*.jpg"))[:count], start=1):
        image = cv2.imread(str(path))
        assert image is not None, path
        person = TrackedObject(i % 3 + 1, (100.0 + 4 * i, 120.0, 80.0, 200.0), 0.9, 0, "person")
        frames.append(draw_caption(draw_tracks(image.copy(), [person], 1.0), f"frame {i}"))
    return frames


def read_back(path: Path) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened(), path
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


@pytest.mark.parametrize("name, fourcc", [("run.mp4", "mp4v"), ("run.avi", "MJPG")])
def test_a_recording_reads_back_with_its_frames_and_size(tud_campus, tmp_path, name,
                                                         fourcc) -> None:
    frames = tud_frames(tud_campus, 20)
    height, width = frames[0].shape[:2]
    target = tmp_path / name
    recorder = VideoRecorder()
    assert not recorder.recording
    recorder.start(target, fps=25.0, size=(width, height))
    assert recorder.recording and recorder.path == target and not target.exists()
    for frame in frames:
        before = frame.copy()
        recorder.write(frame)
        assert np.array_equal(frame, before)  # the view's frame is not touched
    assert recorder.frames == 20
    info = recorder.stop()
    assert info == RecordingInfo(target, 20, (width, height), 25.0)
    assert not recorder.recording and CODECS[target.suffix] == fourcc
    back = read_back(target)
    assert len(back) == 20 and back[0].shape == (height, width, 3)
    capture = cv2.VideoCapture(str(target))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 20
    assert round(capture.get(cv2.CAP_PROP_FPS)) == 25
    capture.release()
    # lossy, but the same pictures: each frame is closest to its own original
    for i in (0, 10, 19):
        errors = [float(np.mean(cv2.absdiff(back[i], f))) for f in frames]
        assert int(np.argmin(errors)) == i and errors[i] < 12, errors[i]
    no_partial_files(tmp_path)


def test_frames_of_another_size_are_fitted_and_sizes_made_even(tud_campus, tmp_path) -> None:
    frames = tud_frames(tud_campus, 3)  # 640x480
    target = tmp_path / "small.mp4"
    with VideoRecorder().start(target, fps=10, size=(321, 181)) as recorder:
        assert recorder.size == (320, 180)  # MPEG-4 wants even sizes
        recorder.write(frames[0])  # 4:3 into 16:9: scaled, centred on black
        recorder.write(cv2.resize(frames[1], (1280, 960)))
        recorder.write(cv2.cvtColor(frames[2], cv2.COLOR_BGR2GRAY))  # grey is converted
    back = read_back(target)
    assert len(back) == 3 and {f.shape for f in back} == {(180, 320, 3)}
    assert back[0][:, :10].max() < 40 and back[0][:, 160].mean() > 40  # black bars at the sides
    fitted = letterbox(frames[0], (320, 180))
    assert fitted.shape == (180, 320, 3) and letterbox(frames[0], (640, 480)) is frames[0]
    no_partial_files(tmp_path)


def test_nothing_at_the_target_until_stop_and_only_a_hidden_file_meanwhile(tud_campus,
                                                                            tmp_path) -> None:
    target = tmp_path / "clip.avi"
    target.write_bytes(b"the previous recording")
    recorder = VideoRecorder().start(target, 15, (640, 480))
    recorder.write(tud_frames(tud_campus, 1)[0])
    (tmp,) = [p for p in tmp_path.iterdir() if p != target]
    assert tmp.name.startswith(".clip.avi.") and tmp.suffix == ".avi"
    assert target.read_bytes() == b"the previous recording"  # old file until the new is whole
    recorder.stop()
    assert len(read_back(target)) == 1 and sorted(tmp_path.iterdir()) == [target]
    assert temporary_name(target) != temporary_name(target)


def test_an_abandoned_recording_leaves_nothing(tud_campus, tmp_path) -> None:
    frame = tud_frames(tud_campus, 1)[0]
    recorder = VideoRecorder().start(tmp_path / "aborted.mp4", 25, (640, 480))
    recorder.write(frame)
    recorder.abort()
    assert not recorder.recording and list(tmp_path.iterdir()) == []
    recorder.abort()  # again: nothing to do

    with pytest.raises(KeyError):  # an exception inside the block aborts the recording
        with VideoRecorder().start(tmp_path / "failed.mp4", 25, (640, 480)) as rec:
            rec.write(frame)
            raise KeyError("boom")
    assert list(tmp_path.iterdir()) == []

    dropped = VideoRecorder().start(tmp_path / "dropped.mp4", 25, (640, 480))
    dropped.write(frame)
    del dropped  # never stopped: the finalizer deletes the temporary file
    gc.collect()
    assert list(tmp_path.iterdir()) == []


def test_a_recording_of_no_frames_writes_nothing(tmp_path) -> None:
    info = VideoRecorder().start(tmp_path / "empty.mp4", 25, (640, 480)).stop()
    assert info.frames == 0 and list(tmp_path.iterdir()) == []
    (tmp_path / "kept.avi").write_bytes(b"an older recording")
    assert VideoRecorder().start(tmp_path / "kept.avi", 25, (640, 480)).stop().frames == 0
    assert (tmp_path / "kept.avi").read_bytes() == b"an older recording"
    assert sorted(tmp_path.iterdir()) == [tmp_path / "kept.avi"]


def test_the_recorder_can_record_again_after_stop(tud_campus, tmp_path) -> None:
    frames = tud_frames(tud_campus, 4)
    recorder = VideoRecorder()
    recorder.start(tmp_path / "one.mp4", 25, (640, 480))
    with pytest.raises(RuntimeError, match="already recording"):
        recorder.start(tmp_path / "two.mp4", 25, (640, 480))
    recorder.write(frames[0])
    assert recorder.stop().frames == 1
    with pytest.raises(RuntimeError, match="not recording"):
        recorder.write(frames[1])
    with pytest.raises(RuntimeError, match="not recording"):
        recorder.stop()
    recorder.start(tmp_path / "two.mp4", 25, (640, 480))
    for frame in frames[1:]:
        recorder.write(frame)
    assert recorder.stop().frames == 3
    assert len(read_back(tmp_path / "one.mp4")) == 1 and len(read_back(tmp_path / "two.mp4")) == 3
    no_partial_files(tmp_path)


def unwritable(tmp_path: Path, suffix: str) -> list[tuple[Path, str]]:
    """Paths that cannot be written (even by root) and what the message must say."""
    (tmp_path / "a-file").write_text("not a folder")
    (tmp_path / f"a-folder{suffix}").mkdir()
    return [(tmp_path / "missing" / f"out{suffix}", "does not exist"),
            (tmp_path / "a-file" / f"out{suffix}", "is not a folder"),
            (tmp_path / f"a-folder{suffix}", "it is a folder"),
            (tmp_path / f"bad\0name{suffix}", f"bad\\0name{suffix}: a path cannot hold a NUL")]


def test_an_unwritable_video_path_is_one_user_error(tmp_path) -> None:
    for path, fragment in unwritable(tmp_path, ".mp4") + [
            (tmp_path / "out.xyz", "unknown video type '.xyz'"),
            (tmp_path / "out", "unknown video type '(no extension)'")]:
        recorder = VideoRecorder()
        with pytest.raises(UserError) as caught:
            recorder.start(path, 25, (640, 480))
        message = str(caught.value)
        assert fragment in message and "\n" not in message, message
        assert message.startswith("cannot record to "), message
        assert not recorder.recording
    no_partial_files(tmp_path)


def test_a_write_opencv_reports_failed_drops_the_recording(tmp_path, monkeypatch) -> None:
    """OpenCV 5's ``VideoWriter.write`` says whether it wrote (a full disk, a broken
    encoder): a stand-in writer that creates its file and then fails."""
    class FailingWriter:
        def __init__(self, name, *args) -> None:
            Path(name).write_bytes(b"header")

        def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
            return True

        def write(self, frame) -> bool:
            return False

        def release(self) -> None:
            pass

    monkeypatch.setattr(cv2, "VideoWriter", FailingWriter)
    recorder = VideoRecorder().start(tmp_path / "full.mp4", 25, (64, 48))
    with pytest.raises(UserError, match=r"full\.mp4: OpenCV failed to write frame 1; the "
                                        r"recording is dropped$"):
        recorder.write(np.zeros((48, 64, 3), np.uint8))
    assert not recorder.recording and list(tmp_path.iterdir()) == []


def test_bad_arguments_are_programming_errors(tmp_path) -> None:
    recorder = VideoRecorder()
    for fps in (0, -5, float("nan"), "fast"):
        with pytest.raises(ValueError, match="fps"):
            recorder.start(tmp_path / "x.mp4", fps, (640, 480))
    with pytest.raises(ValueError, match="size"):
        recorder.start(tmp_path / "x.mp4", 25, (1, 480))
    recorder.start(tmp_path / "x.mp4", 25, (64, 48))
    with pytest.raises(ValueError):
        recorder.write(np.zeros((48, 64, 3), np.float32))
    recorder.abort()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["shot.png", "shot.jpg"])
def test_a_snapshot_reads_back_equal_in_size(tud_campus, tmp_path, name) -> None:
    frame = tud_frames(tud_campus, 1)[0]
    target = save_snapshot(tmp_path / name, frame)
    assert target == tmp_path / name
    back = cv2.imread(str(target))
    assert back is not None and back.shape == frame.shape
    if name.endswith(".png"):  # lossless
        assert np.array_equal(back, frame)
    else:
        assert float(np.mean(cv2.absdiff(back, frame))) < 5
    save_snapshot(target, np.zeros_like(frame))  # overwriting replaces it whole
    assert not cv2.imread(str(target)).any()
    assert sorted(tmp_path.iterdir()) == [target]


def test_an_unwritable_snapshot_path_is_one_user_error(tud_campus, tmp_path) -> None:
    frame = tud_frames(tud_campus, 1)[0]
    for path, fragment in unwritable(tmp_path, ".png") + [
            (tmp_path / "shot.xyz", "unknown image type '.xyz'")]:
        with pytest.raises(UserError) as caught:
            save_snapshot(path, frame)
        message = str(caught.value)
        assert fragment in message and "\n" not in message, message
        assert message.startswith("cannot save snapshot "), message
    no_partial_files(tmp_path)


def test_a_recording_into_a_folder_that_is_not_utf8_is_written(tmp_path) -> None:
    """OpenCV's VideoWriter crashes on a str with an undecodable byte: it writes under
    an ASCII temporary name, moved onto the target when done."""
    import os

    folder = Path(os.fsdecode(os.fsencode(tmp_path) + b"/rec\xff"))
    folder.mkdir()
    target = folder / "annotated.mp4"
    with VideoRecorder().start(target, fps=10, size=(64, 48)) as recorder:
        for i in range(5):
            recorder.write(np.full((48, 64, 3), 40 * i, np.uint8))
    assert target.stat().st_size > 0 and list(folder.iterdir()) == [target]
