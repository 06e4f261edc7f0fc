"""objecttracker: real-time multi-object detection and identity-preserving tracking.

    python objecttracker.py [CONFIG] [--no-gui] [--source S] [--output DIR]
                            [--set Section.Key=VALUE ...] [--realtime]
                            [--screenshot PNG] [--quit-after SECONDS]

Runs the Camera, Network and Tracker threads over one source and writes, per input
frame, ``OUT/frames/NNNNNN.yml``, the MOTChallenge rows in ``OUT/results.txt`` and a
run summary in ``OUT/summary.yml``.  With ``GUI.Enabled``, a display and no
``--no-gui`` it shows the PyQt5 window (:mod:`gui.app`); otherwise it runs headless, and
then nothing from Qt is imported.  Exit status: 0 done, 2 bad input (one line on stderr), 130 interrupted
(Ctrl-C), 143 terminated (SIGTERM), 1 internal error or a source that failed mid-run
(corrupt image, truncated video: the frames before it are written).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Any, Sequence

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # keep OpenCV's own warnings off stderr
# ... and FFmpeg's ("[tcp @ 0x..] Connection refused", "[mjpeg @ 0x..] overread"): the
# one-line error names the problem; set OPENCV_FFMPEG_LOGLEVEL=24 to see them again.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

REPO_ROOT = Path(__file__).resolve().parent
DEFAULT_CONFIG = REPO_ROOT / "objecttracker.yml"

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SOURCE_ERROR = EXIT_INTERNAL  # the source failed mid-run; its frames are written
EXIT_SIGINT, EXIT_SIGTERM = 130, 143


class Terminated(Exception):
    """SIGTERM arrived: stop like Ctrl-C, with exit status 143."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="objecttracker",
        description="Detect objects with an ONNX network and track them with persistent "
                    "IDs through a delayed-real-time frame buffer.",
        epilog="Examples:\n"
               "  objecttracker --no-gui --source video.avi --output out\n"
               "  objecttracker --no-gui --set Tracker.Scheduler=interval "
               "--set Tracker.Interval=4\n"
               "  objecttracker my.yml --source 0 --realtime   # webcam 0\n"
               "Exit status: 0 ok, 2 bad input, 130 Ctrl-C, 143 SIGTERM, 1 internal error\n"
               "or source failed mid-run.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("config", nargs="?", default=None,
                        help=f"configuration file (default: {DEFAULT_CONFIG.name} beside "
                             "this script)")
    parser.add_argument("--source", metavar="S",
                        help="override Source.Path: video, image folder, pattern "
                             "(img/%%06d.jpg), MOT sequence folder, device index or URL")
    parser.add_argument("--output", metavar="DIR", help="override Logger.Path")
    parser.add_argument("--set", metavar="Section.Key=VALUE", action="append", default=[],
                        dest="overrides", help="override any config key (repeatable); "
                                               "VALUE is read as YAML")
    parser.add_argument("--realtime", action="store_true",
                        help="replay a file at its frame rate like a live camera "
                             "(frames may be dropped, the regime controller is on)")
    parser.add_argument("--no-gui", action="store_true", help="run headless")
    parser.add_argument("--screenshot", metavar="PNG",
                        help="GUI: save the window as a PNG when it closes")
    parser.add_argument("--quit-after", metavar="SECONDS", type=_seconds,
                        help="GUI: close the window after SECONDS (stops the run, writes "
                             "the logs)")
    return parser


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") \
            from None
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"expected a number of seconds >= 0, got {text!r}")
    return value


def load_effective_config(args: argparse.Namespace):  # -> pipeline.config.Config
    """The config file plus ``--set``, ``--source`` and ``--output`` overrides."""
    from pipeline.config import load_config, parse_override

    config = load_config(args.config if args.config is not None else DEFAULT_CONFIG)
    overrides: dict[str, Any] = dict(parse_override(item) for item in args.overrides)
    if args.source is not None:
        overrides["Source.Path"] = parse_override(f"Source.Path={args.source}")[1]
    if args.output is not None:
        overrides["Logger.Path"] = parse_override(f"Logger.Path={args.output}")[1]
    return config.with_overrides(overrides)


def display_available() -> bool:
    """A display the GUI can open: ``DISPLAY`` (an X server that answers) or
    ``WAYLAND_DISPLAY`` (its socket exists).  Qt aborts the process when it cannot
    connect, so a stale ``DISPLAY`` (ssh without X forwarding) must not get that far."""
    x_display = os.environ.get("DISPLAY")
    if x_display:
        return _x_server_answers(x_display)
    wayland = os.environ.get("WAYLAND_DISPLAY")
    if wayland:
        path = Path(os.environ.get("XDG_RUNTIME_DIR", "/run/user/0"), wayland)
        return path.exists()
    return False


def _x_server_answers(display: str) -> bool:
    """Whether the X server of ``display`` (``[host]:N[.S]``) accepts a connection."""
    import socket

    host, _, rest = display.rpartition(":")
    number = rest.split(".")[0]
    if not number.isdigit():
        return False
    try:
        if host in ("", "unix") or host.startswith("/"):
            path = host if host.startswith("/") else f"/tmp/.X11-unix/X{number}"
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
                sock.settimeout(1.0)
                try:
                    sock.connect(path)
                except OSError:  # Linux X servers also listen on an abstract socket
                    sock.connect(f"\0{path}")
        else:
            socket.create_connection((host, 6000 + int(number)), timeout=1.0).close()
    except OSError:
        return False
    return True


def run(args: argparse.Namespace) -> int:
    """Run one pipeline; raises ``UserError`` for bad input."""
    from logger.progress import ProgressBar
    from logger.writers import RunWriter
    from pipeline.errors import UserError
    from pipeline.buffer import StageStalled
    from pipeline.runner import Pipeline

    config = load_effective_config(args)
    if config["GUI.Enabled"] and not args.no_gui:
        if display_available():
            from gui.app import run_gui  # the only place Qt gets imported

            return run_gui(config, args)
        if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
            print("objecttracker: cannot connect to the display; running headless",
                  file=sys.stderr)
    pipeline = Pipeline(config, realtime=args.realtime)
    try:
        writer = RunWriter(config["Logger.Path"], config["Logger.FrameFiles"]) \
            if config["Logger.Status"] else None
    except UserError:
        pipeline.close()
        raise
    sinks = [writer.write_frame] if writer else []
    progress = ProgressBar(pipeline.total_frames, enabled=not pipeline.live)
    sinks.append(progress.update)
    status = EXIT_OK
    try:
        summary = pipeline.run(sinks)
    except KeyboardInterrupt:
        status, summary = EXIT_SIGINT, pipeline.summary()
    except StageStalled:
        status, summary = EXIT_INTERNAL, pipeline.summary()  # reported below, one line
    except Terminated:
        status, summary = EXIT_SIGTERM, pipeline.summary()
        summary["end_reason"] = "terminated"
    except OSError as exc:  # a writer failed (disk full, folder removed)
        progress.close()
        if writer:
            writer.abandon()
        raise UserError(f"cannot write output in {config['Logger.Path']}: "
                        f"{exc.strerror or exc}") from None
    except BaseException:
        progress.close()
        if writer:
            writer.close(pipeline.summary())
        raise
    progress.close()
    if writer:
        try:
            writer.close(summary)
        except OSError as exc:  # disk full while finishing results.txt / summary.yml
            raise UserError(f"cannot write output in {config['Logger.Path']}: "
                            f"{exc.strerror or exc}") from None
    reason = summary["end_reason"]
    if status == EXIT_INTERNAL:  # the watchdog: its reason names the stage and frame
        print(f"objecttracker: error: {reason}; {summary['frames_out']} frames written"
              + (f" to {config['Logger.Path']}" if writer else ""), file=sys.stderr)
        return status
    if status == EXIT_OK and reason.startswith("source_error"):
        # The source broke mid-stream (corrupt image, truncated video): the frames before
        # it are written, complete; say so in one line and fail the command.
        print(f"objecttracker: error: the source failed after frame {summary['frames_in']}: "
              f"{reason.partition(': ')[2]}"
              + (f"; output for those frames in {config['Logger.Path']}" if writer else ""),
              file=sys.stderr)
        return EXIT_SOURCE_ERROR
    print(f"objecttracker: {summary['frames_out']} frames "
          f"({summary['frames_dropped']} dropped, {summary['detections_run']} detections) "
          f"in {summary['wall_seconds']:.1f} s, {summary['fps_pipeline']:.1f} FPS; "
          f"end: {summary['end_reason']}"
          + (f"; output in {config['Logger.Path']}" if writer else ""), file=sys.stderr)
    return status


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    from pipeline.errors import UserError

    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        return run(args)
    except UserError as exc:
        print(f"objecttracker: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("objecttracker: interrupted", file=sys.stderr)
        return EXIT_SIGINT
    except Terminated:
        print("objecttracker: terminated", file=sys.stderr)
        return EXIT_SIGTERM
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
