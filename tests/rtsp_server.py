"""A local RTSP server for the tests (GStreamer's gst-rtsp-server through PyGObject, so
the system ``python3``, not the virtual environment, runs it):

    /usr/bin/python3 tests/rtsp_server.py PATTERN FPS PORT

serves the JPEG frames ``PATTERN`` (a printf pattern from frame 1, e.g. a MOT
sequence's ``img1/%06d.jpg``) at FPS frames a second as H.264 over RTP on
``rtsp://127.0.0.1:PORT/stream``, as an IP camera does; prints ``ready URL`` once it
listens and stops on SIGTERM (or SIGINT).
"""

import signal
import sys

import gi

gi.require_version("Gst", "1.0")
gi.require_version("GstRtspServer", "1.0")
from gi.repository import GLib, Gst, GstRtspServer  # noqa: E402


def main() -> int:
    pattern, fps, port = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    Gst.init(None)
    server = GstRtspServer.RTSPServer.new()
    server.set_address("127.0.0.1")
    server.set_service(port)
    factory = GstRtspServer.RTSPMediaFactory.new()
    factory.set_launch(
        f'( multifilesrc location="{pattern}" start-index=1 index=1 loop=true caps="image/jpeg,framerate={fps}/1" '
        "! jpegdec ! videoconvert ! clocksync ! x264enc tune=zerolatency speed-preset=ultrafast "
        f"key-int-max={fps} ! rtph264pay name=pay0 pt=96 config-interval=1 )")
    factory.set_shared(True)
    server.get_mount_points().add_factory("/stream", factory)
    if server.attach(None) == 0:
        print(f"cannot listen on 127.0.0.1:{port}", file=sys.stderr)
        return 1
    loop = GLib.MainLoop()
    for signum in (signal.SIGTERM, signal.SIGINT):
        GLib.unix_signal_add(GLib.PRIORITY_DEFAULT, signum, loop.quit)
    print(f"ready rtsp://127.0.0.1:{port}/stream", flush=True)
    loop.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
