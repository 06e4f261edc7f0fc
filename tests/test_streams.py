"""Network cameras as users have them, each a server in a subprocess of its own,
streaming TUD-Campus's frames looped at 25 fps on 127.0.0.1:

* ``rtsp``: GStreamer's gst-rtsp-server (Debian ``gir1.2-gst-rtsp-server-1.0``,
  ``python3-gi``, ``gstreamer1.0-plugins-{base,good,bad,ugly}``) running
  ``tests/rtsp_server.py`` under the system ``python3``: H.264 over RTP, as an IP camera
  streams; skipped, with the reason, when it cannot run here;
* ``mjpeg``: ``tests/mjpeg_server.py`` (the standard library), JPEG frames as
  ``multipart/x-mixed-replace`` over HTTP.

``objecttracker`` reads both through OpenCV's FFmpeg like any ``scheme://`` source.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Iterator

import pytest

from tests.cameras import DEADLINE, Camera, server_unavailable
from tests.test_cli import (frame_files, live_latency_bound, model_args, read_yaml,
                            run_cli, start_cli)


@pytest.fixture(params=["rtsp", "mjpeg"])
def camera(request, tud_campus: Path) -> Iterator[Camera]:
    """TUD-Campus streamed at 25 fps by each kind of camera; stopped after the test."""
    reason = server_unavailable() if request.param == "rtsp" else None
    if reason:
        pytest.skip(reason)
    camera = Camera(request.param, tud_campus / "img1")
    try:
        camera.start()
        yield camera
    finally:
        camera.stop()


def run_until(camera: Camera, out: Path, frames: int, *args: str,
              then=lambda: None) -> tuple[int, str]:
    """A headless run of the camera into ``out``; once it has written ``frames`` frame
    files the server stops and ``then()`` runs.  Its exit status and stderr."""
    run = start_cli("--no-gui", "--source", camera.url, "--output", str(out),
                    *model_args(), *args)
    try:
        deadline = time.monotonic() + DEADLINE
        while frame_files(out) < frames and run.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert run.poll() is None and frame_files(out) >= frames, run.communicate()[1]
        camera.stop()
        then()
        _, stderr = run.communicate(timeout=DEADLINE)
    finally:
        if run.poll() is None:
            run.kill()
            run.communicate()
    return run.returncode, stderr


def test_an_camera_is_tracked_live_without_drops(camera, tmp_path: Path) -> None:
    """100 frames of the camera: a live run, no frame dropped, every frame's latency
    within the bound that follows from the run's own detector cost (the frames FFmpeg
    buffered while the run got ready are skipped, not delivered late in a burst)."""
    url = camera.url
    out = tmp_path / "out"
    proc = run_cli("--no-gui", "--source", url, "--output", str(out),
                   "--set", "Source.MaxFrames=100", *model_args(), timeout=DEADLINE)
    assert proc.returncode == 0, proc.stderr
    summary = read_yaml(out / "summary.yml")
    assert summary["live"] and summary["source"] == f"stream {url}"
    assert summary["frames_in"] == summary["frames_out"] == 100
    assert summary["frames_dropped"] == 0
    latencies = [read_yaml(path)["latency_ms"] for path in sorted((out / "frames").glob("*.yml"))]
    bound = live_latency_bound(summary)
    assert max(latencies) <= bound, (round(bound), latencies)


def test_a_camera_that_stops_mid_stream_ends_the_run_in_one_line(camera,
                                                                 tmp_path: Path) -> None:
    """The server stops after the run's 30th frame: the run ends by itself (the
    connection closes, or the read times out), every frame it read written, one
    summary line on stderr, exit 0."""
    out = tmp_path / "out"
    status, stderr = run_until(camera, out, 30)
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert status == 0, stderr
    assert len(lines) == 1 and lines[0].startswith("objecttracker: ") and \
        "end: end_of_stream" in lines[0], stderr
    summary = read_yaml(out / "summary.yml")
    assert summary["frames_in"] == summary["frames_out"] == frame_files(out) >= 30
    assert summary["reconnects"] == 0 and (out / "results.txt").exists()


def test_a_camera_that_comes_back_is_reconnected_numbered_on(camera,
                                                            tmp_path: Path) -> None:
    """``Source.Reconnect``: the server stops after the 30th frame and starts again on
    the same port; the run opens the stream again and goes on to 80 frames, numbered
    1-80 with no hole, one reconnect in the summary, the frames after it later than
    the outage (received from the new server, not buffered from the old)."""
    out = tmp_path / "out"
    status, stderr = run_until(camera, out, 30, "--set", "Source.Reconnect=30",
                               "--set", "Source.MaxFrames=80", then=camera.start)
    assert status == 0, stderr
    summary = read_yaml(out / "summary.yml")
    assert summary["reconnects"] == 1
    assert summary["frames_in"] == summary["frames_out"] == 80
    frames = [read_yaml(path) for path in sorted((out / "frames").glob("*.yml"))]
    assert [f["frame"] for f in frames] == list(range(1, 81))
    gaps = [b["timestamp"] - a["timestamp"] for a, b in zip(frames, frames[1:])]
    assert max(gaps) > 3 * (1 / 25), gaps  # the outage shows in the timestamps
