"""Tests for camera.sources: every source kind, metadata, and one-line errors for bad input."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from objecttracker.camera.sources import (FrameSource, ReconnectingSource, SourceInfo,
                                         SourceReadError, open_source)
from objecttracker.core.errors import UserError

VIDEO_FRAMES = 10
VIDEO_FPS = 12.0
VIDEO_SIZE = (64, 48)  # (w, h)


def _square_frame(i: int) -> np.ndarray:
    w, h = VIDEO_SIZE
    frame = np.zeros((h, w, 3), np.uint8)
    x = 4 + 4 * i
    cv2.rectangle(frame, (x, 16), (x + 12, 28), (0, 200, 255), thickness=-1)
    return frame


def _write_video(path: Path) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), VIDEO_FPS, VIDEO_SIZE)
    assert writer.isOpened(), "OpenCV cannot write MJPG .avi here"
    for i in range(VIDEO_FRAMES):
        writer.write(_square_frame(i))
    writer.release()
    return path


@pytest.fixture
def video(tmp_path: Path) -> Path:
    return _write_video(tmp_path / "square.avi")


def _assert_frame(frame: np.ndarray, size: tuple[int, int]) -> None:
    assert frame.dtype == np.uint8
    assert frame.shape == (size[1], size[0], 3)


def _assert_one_line_error(exc: pytest.ExceptionInfo[UserError], needle: str) -> None:
    message = str(exc.value)
    assert "\n" not in message
    assert needle in message


# ---------------------------------------------------------------- TUD-Campus (shared data)


def test_mot_directory(tud_campus: Path) -> None:
    with open_source(str(tud_campus)) as src:
        assert isinstance(src, FrameSource)
        assert src.info.kind == "mot"
        assert src.info.fps == 25
        assert src.info.frame_count == 71
        assert src.info.size == (640, 480)
        assert src.info.is_live is False
        assert "TUD-Campus" in src.info.description
        first = src.read()
        assert first is not None
        np.testing.assert_array_equal(first, cv2.imread(str(tud_campus / "img1" / "000001.jpg")))
        rest = list(src)
    assert len(rest) == 70
    for frame in rest[:3]:
        _assert_frame(frame, (640, 480))
    np.testing.assert_array_equal(rest[-1], cv2.imread(str(tud_campus / "img1" / "000071.jpg")))


def test_mot_fps_override(tud_campus: Path) -> None:
    with open_source(tud_campus, fps=10) as src:
        assert src.info.fps == 10
        assert src.info.frame_count == 71


def test_image_folder(tud_campus: Path) -> None:
    with open_source(str(tud_campus / "img1")) as src:
        assert src.info.kind == "images"
        assert src.info.fps is None
        assert src.info.frame_count == 71
        assert src.info.size == (640, 480)
        frames = list(src)
    assert len(frames) == 71
    np.testing.assert_array_equal(frames[0], cv2.imread(str(tud_campus / "img1" / "000001.jpg")))
    assert src.read() is None  # closed / exhausted


def test_printf_pattern(tud_campus: Path) -> None:
    with open_source(str(tud_campus / "img1" / "%06d.jpg"), fps=25) as src:
        assert src.info.kind == "images"
        assert src.info.fps == 25
        assert src.info.frame_count == 71
        frames = list(src)
    assert len(frames) == 71
    np.testing.assert_array_equal(frames[0], cv2.imread(str(tud_campus / "img1" / "000001.jpg")))


# ---------------------------------------------------------------- synthetic inputs


def test_video_file(video: Path) -> None:
    with open_source(str(video)) as src:
        info = src.info
        assert isinstance(info, SourceInfo)
        assert info.kind == "video"
        assert info.frame_count == VIDEO_FRAMES
        assert info.fps == pytest.approx(VIDEO_FPS)
        assert info.size == VIDEO_SIZE
        assert info.is_live is False
        frames = list(src)
    assert len(frames) == VIDEO_FRAMES
    for frame in frames:
        _assert_frame(frame, VIDEO_SIZE)
    # the square moves right: its brightest column drifts with the frame index
    centers = [np.nonzero(f.sum(axis=(0, 2)) > 1000)[0].mean() for f in frames]
    assert centers == sorted(centers) and centers[-1] - centers[0] > 20


def test_video_fps_override(video: Path) -> None:
    with open_source(video, fps=30) as src:
        assert src.info.fps == 30
        assert src.info.frame_count == VIDEO_FRAMES


def test_mot_with_video_beside_seqinfo(tmp_path: Path) -> None:
    seq = tmp_path / "SEQ-01"
    seq.mkdir()
    _write_video(seq / "SEQ-01.avi")
    (seq / "seqinfo.ini").write_text(
        "[Sequence]\nname=SEQ-01\nimDir=img1\nframeRate=7\nseqLength=10\n"
        "imWidth=64\nimHeight=48\nimExt=.jpg\n"
    )
    with open_source(seq) as src:
        assert src.info.kind == "mot"
        assert src.info.fps == 7  # seqinfo wins over the video's 12 fps
        assert src.info.frame_count == VIDEO_FRAMES
        assert src.info.size == VIDEO_SIZE
        assert len(list(src)) == VIDEO_FRAMES


def test_grayscale_images_become_bgr(tmp_path: Path) -> None:
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"g{i}.png"), np.full((10, 20), 40 * i, np.uint8))
    with open_source(tmp_path) as src:
        frames = list(src)
    assert len(frames) == 3
    for frame in frames:
        _assert_frame(frame, (20, 10))


def test_natural_sort(tmp_path: Path) -> None:
    for i in (1, 2, 10):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((4, 4, 3), i, np.uint8))
    with open_source(tmp_path) as src:
        values = [int(f[0, 0, 0]) for f in src]
    assert values == [1, 2, 10]


def test_pattern_starting_at_zero_stops_at_gap(tmp_path: Path) -> None:
    for i in (0, 1, 2, 4):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), np.zeros((4, 4, 3), np.uint8))
    with open_source(str(tmp_path / "%03d.png")) as src:
        assert src.info.frame_count == 3
        assert len(list(src)) == 3


def test_corrupt_image_mid_folder(tmp_path: Path, tud_campus: Path) -> None:
    for i in (1, 2, 3):
        shutil.copy(tud_campus / "img1" / f"{i:06d}.jpg", tmp_path / f"{i:06d}.jpg")
    (tmp_path / "000002.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    with open_source(tmp_path) as src:
        assert src.read() is not None
        with pytest.raises(SourceReadError) as exc:
            src.read()
    assert isinstance(exc.value, UserError)
    _assert_one_line_error(exc, "000002.jpg")


# ---------------------------------------------------------------- bad inputs


def test_missing_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope.mp4"
    with pytest.raises(UserError) as exc:
        open_source(str(missing))
    _assert_one_line_error(exc, str(missing))


def test_text_file_named_avi(tmp_path: Path) -> None:
    fake = tmp_path / "x.avi"
    fake.write_text("this is not a video\n")
    with pytest.raises(UserError) as exc:
        open_source(str(fake))
    _assert_one_line_error(exc, f"not a readable video: {fake}")


def test_empty_dir(tmp_path: Path) -> None:
    with pytest.raises(UserError) as exc:
        open_source(str(tmp_path))
    _assert_one_line_error(exc, f"no images in folder {tmp_path}")


def test_dir_without_images(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "data.csv").write_text("1,2,3")
    (tmp_path / "sub.jpg").mkdir()  # a directory with an image-like name is not an image
    with pytest.raises(UserError) as exc:
        open_source(str(tmp_path))
    _assert_one_line_error(exc, f"no images in folder {tmp_path}")


def test_pattern_matching_nothing(tmp_path: Path) -> None:
    pattern = tmp_path / "%06d.jpg"
    with pytest.raises(UserError) as exc:
        open_source(str(pattern))
    _assert_one_line_error(exc, str(pattern))


def test_bad_device_index() -> None:
    with pytest.raises(UserError) as exc:
        open_source(57)
    _assert_one_line_error(exc, "cannot open camera device 57")
    with pytest.raises(UserError) as exc:
        open_source("57")
    _assert_one_line_error(exc, "cannot open camera device 57")


def test_unreachable_stream_fails_in_one_line() -> None:
    url = "rtsp://127.0.0.1:9/none"  # nothing listens: refused at once
    with pytest.raises(UserError) as exc:
        open_source(url, stream_timeout_ms=1000)
    _assert_one_line_error(exc, f"cannot open stream {url}")


def test_a_silent_stream_is_given_up_after_the_stream_timeout() -> None:
    """A server that accepts the connection and never answers: the open ends by the
    1 s timeout while the server still holds the connection.  FFmpeg's own default
    (30 s) would take past the bound, which is 20 times the timeout so that a loaded
    machine cannot miss it."""
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))
    accepted: list[socket.socket] = []
    threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True).start()
    url = f"rtsp://127.0.0.1:{server.getsockname()[1]}/silent"
    started = time.monotonic()
    try:
        with pytest.raises(UserError) as exc:
            open_source(url, stream_timeout_ms=1000)
        elapsed = time.monotonic() - started
        assert accepted, "the source never connected"
        assert elapsed < 20, f"the stream timeout did not bound the open ({elapsed:.1f} s)"
    finally:
        for conn in accepted:
            conn.close()
        server.close()
    _assert_one_line_error(exc, f"cannot open stream {url}")


@pytest.mark.parametrize(
    "content, needle",
    [
        ("this is not an ini file\n", "seqinfo.ini"),
        ("[Other]\nframeRate=25\n", "no [Sequence] section"),
        ("[Sequence]\nname=X\nimDir=img1\n", "frameRate"),
        ("[Sequence]\nframeRate=fast\n", "frameRate"),
        ("[Sequence]\nframeRate=25\nseqLength=many\n", "seqLength"),
    ],
)
def test_malformed_seqinfo(tmp_path: Path, content: str, needle: str) -> None:
    (tmp_path / "seqinfo.ini").write_text(content)
    (tmp_path / "img1").mkdir()
    cv2.imwrite(str(tmp_path / "img1" / "000001.jpg"), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(UserError) as exc:
        open_source(tmp_path)
    _assert_one_line_error(exc, needle)
    assert str(tmp_path) in str(exc.value)


def test_mot_without_frames(tmp_path: Path) -> None:
    (tmp_path / "seqinfo.ini").write_text("[Sequence]\nframeRate=25\nimDir=img1\n")
    with pytest.raises(UserError) as exc:
        open_source(tmp_path)
    _assert_one_line_error(exc, str(tmp_path))


# -- non-ASCII digits, extreme rates, oversized images, VFR (issue 15) -----------------------

def test_only_ascii_digits_sort_as_numbers() -> None:
    from objecttracker.camera.sources import _natural_key

    names = ["img10.jpg", "img2.jpg", "frame_²³.jpg", "٠١٢.jpg", "img٣.jpg"]
    ordered = sorted((Path(n) for n in names), key=_natural_key)
    assert [p.name for p in ordered][:2] == ["frame_²³.jpg", "img2.jpg"]
    assert all(isinstance(part, str) for n in names[2:] for part in _natural_key(Path(n)))


@pytest.mark.parametrize("spec", ["²³", "٣"])
def test_non_ascii_digits_are_not_a_device(spec: str, tmp_path: Path) -> None:
    with pytest.raises(UserError, match="path does not exist"):
        open_source(spec)


@pytest.mark.parametrize("index", [10**20, 2**31])
def test_device_index_beyond_a_c_int(index: int) -> None:
    with pytest.raises(UserError, match=f"cannot open camera device {index}"):
        open_source(index)


@pytest.mark.parametrize("rate", ["1e-300", "1e9", "٢٥", "inf"])
def test_seqinfo_frame_rate_out_of_range(rate: str, tmp_path: Path) -> None:
    (tmp_path / "img1").mkdir()
    cv2.imwrite(str(tmp_path / "img1" / "000001.jpg"), _square_frame(0))
    (tmp_path / "seqinfo.ini").write_text(f"[Sequence]\nframeRate={rate}\n")
    with pytest.raises(UserError, match="frameRate"):
        open_source(tmp_path)


@pytest.mark.parametrize("fps", [0.0, 1e-300, 1e9, float("nan")])
def test_fps_override_out_of_range(fps: float, video: Path) -> None:
    with pytest.raises(UserError, match="fps must be from 0.001 to 1000"):
        open_source(video, fps=fps)


def test_variable_frame_rate_video_is_not_truncated(tmp_path: Path, tud_campus: Path) -> None:
    from tests.test_bad_inputs import write_vfr_mkv

    write_vfr_mkv(tmp_path / "vfr.mkv", tud_campus, frames=12)
    with open_source(tmp_path / "vfr.mkv", fps=5) as source:  # an override changes nothing
        assert source.info.frame_count > 12
        assert len(list(source)) == 12


def test_start_at_begins_at_the_requested_frame(tud_campus: Path) -> None:
    import cv2

    from objecttracker.camera.sources import start_at

    source = start_at(open_source(str(tud_campus)), 10)
    assert source.info.first_index == 10 and source.info.frame_count == 62
    frame = source.read()
    expected = cv2.imread(str(tud_campus / "img1" / "000010.jpg"))
    assert np.array_equal(frame, expected)
    rest = 0
    while source.read() is not None:
        rest += 1
    assert rest == 61
    source.close()
    assert start_at(open_source(str(tud_campus)), 1).info.first_index == 1
    with pytest.raises(UserError, match="start at 1"):
        start_at(open_source(str(tud_campus)), 0)


# -- Source.Reconnect ------------------------------------------------------------------------

class _Frames(FrameSource):
    """``count`` small frames numbered in their first pixel, then the end."""

    def __init__(self, first: int, count: int) -> None:
        self.info = SourceInfo("stream", "stream rtsp://camera/x", 25.0, None, (4, 4), True)
        self._next, self._last = first, first + count - 1
        self.closed = False

    def read(self) -> np.ndarray | None:
        if self._next > self._last:
            return None
        frame = np.full((4, 4, 3), self._next, np.uint8)
        self._next += 1
        return frame

    def close(self) -> None:
        self.closed = True


class _FakeClock:
    def __init__(self) -> None:
        self.now, self.slept = 0.0, []

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def test_a_stream_that_stops_is_opened_again_and_goes_on_numbered_on() -> None:
    """On a fake clock: the stream ends after 3 frames; two opens fail a second apart,
    the third answers and its frames follow the first ones; the old one is closed."""
    clock = _FakeClock()
    first = _Frames(1, 3)
    answers: list = [UserError("cannot open stream"), UserError("cannot open stream"),
                     _Frames(4, 2)]

    def reopen() -> FrameSource:
        answer = answers.pop(0)
        if isinstance(answer, Exception):
            raise answer
        return answer

    source = ReconnectingSource(first, reopen, 10.0, clock=lambda: clock.now,
                                sleep=clock.sleep)
    assert [int(source.read()[0, 0, 0]) for _ in range(5)] == [1, 2, 3, 4, 5]
    assert first.closed and clock.slept == [1.0, 1.0] and source.reconnects == 1


def test_a_stream_not_back_in_time_ends_with_a_source_error() -> None:
    """Every open fails: after ``seconds`` of tries (the last sleep cut to what is left)
    a one-line SourceReadError naming the stream and the time."""
    clock = _FakeClock()

    def reopen() -> FrameSource:
        raise UserError("cannot open stream")

    source = ReconnectingSource(_Frames(1, 1), reopen, 2.5, clock=lambda: clock.now,
                                sleep=clock.sleep)
    assert source.read() is not None
    with pytest.raises(SourceReadError) as exc:
        source.read()
    assert clock.slept == [1.0, 1.0, 0.5] and source.reconnects == 0
    assert str(exc.value) == "stream rtsp://camera/x stopped and did not answer again " \
                             "within 2.5 s"
