"""Network cameras for the stream tests and ``bench.live``: a local server in a
subprocess of its own, streaming a folder of JPEG frames looped at a frame rate on
127.0.0.1 — ``rtsp``: ``tests/rtsp_server.py`` (GStreamer's gst-rtsp-server, under the
system ``python3``), H.264 over RTP as an IP camera streams; ``mjpeg``:
``tests/mjpeg_server.py`` (the standard library), ``multipart/x-mixed-replace`` over
HTTP.
"""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
SYSTEM_PYTHON = "/usr/bin/python3"
RTSP_SERVER = REPO_ROOT / "tests" / "rtsp_server.py"
MJPEG_SERVER = REPO_ROOT / "tests" / "mjpeg_server.py"
#: Seconds the server may take to listen, and a run to end (a hang, never a rate).
DEADLINE = 60.0


def server_unavailable() -> str | None:
    """Why the RTSP server cannot run here, or ``None``."""
    if not Path(SYSTEM_PYTHON).exists():
        return f"no {SYSTEM_PYTHON} for GStreamer's Python bindings"
    probe = subprocess.run(
        [SYSTEM_PYTHON, "-c", "import gi; gi.require_version('GstRtspServer', '1.0'); "
         "from gi.repository import Gst, GstRtspServer; Gst.init(None); "
         "assert Gst.ElementFactory.find('x264enc') and Gst.ElementFactory.find('rtph264pay')"],
        capture_output=True, text=True)
    if probe.returncode:
        return "gst-rtsp-server with x264enc and rtph264pay is not installed " \
               "(scripts/setup.sh installs it as root)"
    return None


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class Camera:
    """A camera server (``kind``: ``rtsp`` or ``mjpeg``) streaming ``frames`` at ``fps``
    on one port; started again on the same port after :meth:`stop` (a reboot)."""

    def __init__(self, kind: str, frames: Path, fps: int = 25) -> None:
        self.kind, self.frames, self.fps, self.port = kind, frames, fps, free_port()
        self.url = f"rtsp://127.0.0.1:{self.port}/stream" if kind == "rtsp" \
            else f"http://127.0.0.1:{self.port}/video.mjpg"
        self.server: subprocess.Popen | None = None

    def start(self) -> None:
        command = [SYSTEM_PYTHON, str(RTSP_SERVER), str(self.frames / "%06d.jpg")] \
            if self.kind == "rtsp" else [sys.executable, str(MJPEG_SERVER), str(self.frames)]
        self.server = subprocess.Popen([*command, str(self.fps), str(self.port)],
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       text=True)
        line = self.server.stdout.readline()  # "ready URL" once it listens
        if line.split() != ["ready", self.url]:
            error = self.server.stderr.read() if self.server.poll() is not None else ""
            raise RuntimeError(f"{self.kind} server did not start: {line!r} {error}")

    def stop(self) -> None:
        if self.server is not None:
            self.server.terminate()
            self.server.communicate(timeout=DEADLINE)
            self.server = None
