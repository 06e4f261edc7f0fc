"""The slider's frame preview (objecttracker.gui.preview): ``frame_at`` gives exactly the
frame sequential decoding gives at that position, in any order of requests, for the
PETS09-S2L1 video, an mp4v video (key frames every few frames), TUD-Campus's images, an
image folder in natural order and a MOT sequence stored as a video; out of range is
``None``; cameras and streams are unavailable without being opened."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from objecttracker.camera.sources import open_source
from objecttracker.gui.preview import FORWARD_FRAMES, FramePreview
from objecttracker.gui.recorder import VideoRecorder
from tests.conftest import demo_video


def sequential(spec: str | Path, wanted: set[int]) -> dict[int, np.ndarray]:
    """The frames at ``wanted`` positions (1-based) by reading the source from its start,
    keeping only those (a whole video would not fit in memory)."""
    kept = {}
    with open_source(spec) as source:
        for index, frame in enumerate(source, start=1):
            if index in wanted:
                kept[index] = frame
            if index >= max(wanted):
                break
    return kept


def assert_exact(spec: str | Path, order: list[int]) -> None:
    expected = sequential(spec, set(order))
    assert set(expected) == set(order)
    with FramePreview(spec) as preview:
        assert preview.available
        for index in order:
            frame = preview.frame_at(index)
            assert frame is not None, index
            assert np.array_equal(frame, expected[index]), f"frame {index} differs"


def test_the_pets09_video_frames_are_those_of_sequential_decoding() -> None:
    video = demo_video()
    count = int(cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT))
    assert count > 700
    # Forward steps, a forward jump past FORWARD_FRAMES, backward seeks, both ends.
    order = [1, 2, 3, 5, 5 + FORWARD_FRAMES, 300, 120, 121, 119, 517, count, count - 1,
             400, 10, 1, count - 2]
    assert_exact(video, order)


def test_out_of_range_is_none() -> None:
    video = demo_video()
    count = int(cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT))
    with FramePreview(str(video)) as preview:
        assert preview.frame_at(0) is None
        assert preview.frame_at(-3) is None
        assert preview.frame_at(count + 1) is None
        assert preview.frame_at(10**9) is None
        assert preview.frame_at(count) is not None  # and it still works after those


@pytest.fixture
def mp4v_video(tud_campus: Path, tmp_path: Path) -> Path:
    """40 TUD-Campus frames in mp4v (FFmpeg's mpeg4 puts a key frame every 12 frames),
    the way the GUI's recordings are written."""
    target = tmp_path / "tud.mp4"
    with VideoRecorder().start(target, 25.0, (640, 480)) as recorder:
        for path in sorted((tud_campus / "img1").glob("*.jpg"))[:40]:
            recorder.write(cv2.imread(str(path)))
    return target


def test_an_mp4v_video_is_sought_exactly(mp4v_video: Path) -> None:
    assert_exact(mp4v_video, [1, 13, 12, 25, 24, 40, 7, 38, 2, 30, 1, 39])


def test_tud_campus_images_are_those_of_sequential_decoding(tud_campus: Path) -> None:
    count = len(list((tud_campus / "img1").glob("*.jpg")))
    assert_exact(tud_campus, [1, count, 35, 2, 36, 10, count - 1, 1])
    with FramePreview(tud_campus) as preview:
        assert preview.frame_at(count + 1) is None and preview.frame_at(0) is None


def test_an_image_folder_is_in_the_sources_natural_order(tud_campus: Path,
                                                         tmp_path: Path) -> None:
    images = sorted((tud_campus / "img1").glob("*.jpg"))
    folder = tmp_path / "frames"
    folder.mkdir()
    for number, source in zip((1, 2, 10), images):  # 10.jpg sorts after 2.jpg
        shutil.copy(source, folder / f"{number}.jpg")
    (folder / "notes.txt").write_text("not an image")
    with FramePreview(str(folder)) as preview:
        third = preview.frame_at(3)
        assert third is not None
        assert np.array_equal(third, cv2.imread(str(images[2])))
        assert preview.frame_at(4) is None
    assert_exact(folder, [3, 1, 2])


def test_a_mot_sequence_stored_as_a_video(tud_campus: Path, tmp_path: Path) -> None:
    """No image folder beside seqinfo.ini, a video instead: read forward, exactly."""
    sequence = tmp_path / "SEQ"
    sequence.mkdir()
    (sequence / "seqinfo.ini").write_text(
        "[Sequence]\nname=SEQ\nimDir=img1\nframeRate=25\nseqLength=20\n"
        "imWidth=640\nimHeight=480\nimExt=.jpg\n")
    writer = cv2.VideoWriter(str(sequence / "seq.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 25,
                             (640, 480))
    for path in sorted((tud_campus / "img1").glob("*.jpg"))[:20]:
        writer.write(cv2.imread(str(path)))
    writer.release()
    assert_exact(sequence, [1, 5, 4, 20, 2, 19])
    with FramePreview(sequence) as preview:
        assert preview.frame_at(21) is None


def test_frames_are_cached_and_read_only(tud_campus: Path) -> None:
    with FramePreview(tud_campus) as preview:
        first = preview.frame_at(5)
        assert first is not None and preview.frame_at(5) is first
        with pytest.raises(ValueError):
            first[0, 0, 0] = 1  # shared with the cache: never drawn on
        for index in range(6, 30):
            preview.frame_at(index)
        again = preview.frame_at(5)
        assert again is not first and np.array_equal(again, first)  # evicted, re-read


@pytest.mark.parametrize("live", [0, "0", "3", "rtsp://127.0.0.1:9/none",
                                  "http://127.0.0.1:9/cam.mjpg"])
def test_a_camera_or_a_stream_is_unavailable(live: object) -> None:
    preview = FramePreview(live)  # type: ignore[arg-type]
    assert not preview.available
    assert preview.frame_at(1) is None
    preview.close()


def test_construction_decodes_nothing_and_a_missing_path_becomes_unavailable(
        tmp_path: Path) -> None:
    preview = FramePreview(tmp_path / "missing.avi")  # no error: nothing opened yet
    assert preview.available
    assert preview.frame_at(1) is None
    assert not preview.available
    preview.close()


def test_a_closed_preview_opens_again(tud_campus: Path) -> None:
    preview = FramePreview(tud_campus)
    first = preview.frame_at(3)
    preview.close()
    again = preview.frame_at(3)
    assert first is not None and again is not None and np.array_equal(first, again)
    preview.close()
