"""A local MJPEG-over-HTTP camera for the tests (the standard library only):

    python tests/mjpeg_server.py FOLDER FPS PORT

serves the ``.jpg`` files of FOLDER in name order, looped, at FPS frames a second as
``multipart/x-mixed-replace`` on ``http://127.0.0.1:PORT/video.mjpg``, as many IP
cameras do; prints ``ready URL`` once it listens and stops on SIGTERM (or SIGINT).
"""

import signal
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

BOUNDARY = "frame"


def main() -> int:
    folder, fps, port = Path(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    frames = [path.read_bytes() for path in sorted(folder.glob("*.jpg"))]
    if not frames:
        print(f"no .jpg files in {folder}", file=sys.stderr)
        return 1

    class Camera(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 - http.server's name
            if self.path != "/video.mjpg":
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
            self.end_headers()
            started, sent = time.monotonic(), 0
            try:
                while True:  # each frame at its time, from the connection on
                    data = frames[sent % len(frames)]
                    self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                                     f"Content-Length: {len(data)}\r\n\r\n".encode())
                    self.wfile.write(data + b"\r\n")
                    sent += 1
                    time.sleep(max(0.0, started + sent / fps - time.monotonic()))
            except (BrokenPipeError, ConnectionResetError):
                pass

        def log_message(self, *args) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", port), Camera)
    server.daemon_threads = True
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    threading.Thread(target=server.serve_forever, daemon=True).start()
    print(f"ready http://127.0.0.1:{port}/video.mjpg", flush=True)
    stop.wait()
    server.shutdown()
    server.server_close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
