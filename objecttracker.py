"""objecttracker: real-time multi-object detection and identity-preserving tracking.

As a library (``docs/library.md``)::

    from objecttracker import Detection, Tracker
    with Tracker(kind="MOSSE") as tracker:
        objects = tracker.update(frame, [Detection((x, y, w, h), 0.9, 0, "person")])
        objects = tracker.track(next_frame)  # between detections

``run(config)`` runs the whole threaded pipeline headless, ``Pipeline`` gives its
results frame by frame.  As a command::

    objecttracker [CONFIG] [--no-gui] [--source S] [--output DIR]
                  [--set Section.Key=VALUE ...] [--realtime]
                  [--screenshot PNG] [--quit-after SECONDS]
    objecttracker batch SOURCES... --output DIR
    objecttracker fetch-assets [--from DIR]

It runs the Camera, Network and Tracker threads over one source and writes, per input
frame, ``OUT/frames/NNNNNN.yml``, the MOTChallenge rows in ``OUT/results.txt`` and a
run summary in ``OUT/summary.yml``.  With ``GUI.Enabled``, a display and no
``--no-gui`` it shows the PyQt5 window (:mod:`objecttracker.gui.app`); otherwise it runs
headless, and then nothing from Qt is imported.  Exit status: 0 done, 2 bad input (one
line on stderr), 130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 129 hung up
(SIGHUP: the terminal closed; stopped as cleanly as SIGTERM), 1 internal error, a
source that failed mid-run (corrupt image, truncated video: the frames before it are
written) or a run whose every detection failed.  One run owns its output folder
(:mod:`objecttracker.logger.folder`); signals stop it cleanly
(:mod:`objecttracker.pipeline.signals`).
"""

from __future__ import annotations

import os as _os

# The repository root is this package's folder: the wheel ships this file as
# objecttracker/__init__.py beside camera/, network/, ... (pyproject.toml), and from a
# clone the same __path__ makes ``objecttracker.camera`` the clone's camera/.  Any module
# with a __path__ is a package (the import system's rule), so both read the same code.
__path__ = [_os.path.dirname(_os.path.abspath(__file__))]

import argparse
import importlib
import importlib.util
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, Sequence

from objecttracker.pipeline.exits import EXIT_BAD_INPUT, EXIT_SIGINT, OneLineParser

if TYPE_CHECKING:
    from objecttracker.core.errors import ConfigError, UserError
    from objecttracker.core.types import Box, Detection, FrameResult, RunSummary, TrackedObject
    from objecttracker.network.base import Detector
    from objecttracker.pipeline.config import Config, load_config
    from objecttracker.pipeline.runner import Pipeline, build_detector
    from objecttracker.pipeline.signals import StopSignals
    from objecttracker.tracker.multi import MultiObjectTracker as Tracker

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # keep OpenCV's own warnings off stderr
# ... and FFmpeg's ("[tcp @ 0x..] Connection refused", "[mjpeg @ 0x..] overread"): the
# one-line error names the problem; set OPENCV_FFMPEG_LOGLEVEL=24 to see them again.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

__version__ = "0.2.0"

#: The public API: each name is imported on first use (PEP 562), so ``import
#: objecttracker`` stays light and a headless program never loads Qt.
_PUBLIC = {
    "Box": "objecttracker.core.types",
    "Detection": "objecttracker.core.types",
    "TrackedObject": "objecttracker.core.types",
    "FrameResult": "objecttracker.core.types",
    "RunSummary": "objecttracker.core.types",
    "Tracker": "objecttracker.tracker.multi:MultiObjectTracker",
    "Detector": "objecttracker.network.base",
    "build_detector": "objecttracker.pipeline.runner",
    "Pipeline": "objecttracker.pipeline.runner",
    "Config": "objecttracker.pipeline.config",
    "load_config": "objecttracker.pipeline.config",
    "UserError": "objecttracker.core.errors",
    "ConfigError": "objecttracker.core.errors",
}
__all__ = [*_PUBLIC, "run", "main", "cli", "__version__"]


def __getattr__(name: str) -> Any:
    """The public names of :data:`_PUBLIC`, imported when first asked for."""
    where = _PUBLIC.get(name)
    if where is None:
        raise AttributeError(f"module 'objecttracker' has no attribute {name!r}")
    module, _, attribute = where.partition(":")
    value = getattr(importlib.import_module(module), attribute or name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def run(config: Config | str | os.PathLike[str] | None = None, *,
        realtime: bool = False, progress: bool = False) -> RunSummary:
    """Run the pipeline headless over ``config``'s source and write its output.

    ``config``: a :class:`Config`, a config file, or ``None`` for the shipped one.  The
    output goes where ``Logger.*`` says (``Logger.Status: false`` writes nothing).
    Returns the run's summary (``end_reason`` says how it ended); bad input raises
    :class:`UserError` before anything is written.  ``realtime`` replays a file at its
    frame rate like a camera; ``progress`` shows a bar on a terminal.
    """
    from objecttracker.pipeline.config import Config, load_with_overrides
    from objecttracker.pipeline.headless import run_headless

    if not isinstance(config, Config):
        config = load_with_overrides(config, [])
    return run_headless(config, realtime=realtime, progress=progress).summary


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="objecttracker",
        description="Detect objects with an ONNX network and track them with persistent "
                    "IDs through a delayed-real-time frame buffer.",
        epilog="Examples:\n"
               "  objecttracker --no-gui --source video.avi --output out\n"
               "  objecttracker --no-gui --set Tracker.Scheduler=interval "
               "--set Tracker.Interval=4\n"
               "  objecttracker my.yml --source 0 --realtime   # webcam 0\n"
               "  objecttracker batch videos/ list.txt --output out   # many sources, "
               "see 'objecttracker batch --help'\n"
               "  objecttracker fetch-assets --from DIR   # the default model and demo "
               "video into the asset cache\n"
               "Exit status: 0 ok, 2 bad input, 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP\n"
               "(terminal closed), 1 internal error or source failed mid-run.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("config", nargs="?", default=None,
                        help="configuration file (default: the shipped objecttracker.yml)")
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
    from objecttracker.pipeline.config import load_with_overrides

    settings = list(args.overrides)
    if args.source is not None:
        settings.append(f"Source.Path={args.source}")
    if args.output is not None:
        settings.append(f"Logger.Path={args.output}")
    return load_with_overrides(args.config, settings)


def gui_installed() -> bool:
    """Whether PyQt5 (the ``gui`` extra) is installed; nothing is imported."""
    return importlib.util.find_spec("PyQt5") is not None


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


def run_command(args: argparse.Namespace, signals: StopSignals | None = None) -> int:
    """Run one pipeline (GUI or headless); raises ``UserError`` for bad input,
    ``Interrupted`` for a stop signal during start-up (acted on at the checkpoints
    between the start-up steps)."""
    from objecttracker.pipeline.headless import run_headless

    config = load_effective_config(args)
    if config.settings.gui.enabled and not args.no_gui:
        if not gui_installed():
            from objecttracker.core.extras import install_hint

            print(f"objecttracker: the GUI needs PyQt5 ({install_hint('PyQt5')}); "
                  "running headless", file=sys.stderr)
        elif display_available():
            from objecttracker.gui.app import run_gui  # the only place Qt gets imported

            return run_gui(config, args, signals)
        if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
            print("objecttracker: cannot connect to the display; running headless",
                  file=sys.stderr)
    outcome = run_headless(config, realtime=args.realtime, signals=signals)
    print(f"objecttracker: {outcome.line}", file=sys.stderr)
    return outcome.status


def main(argv: Sequence[str] | None = None, *, exiting: bool = False) -> int:
    """Run the command and return its exit status (for callers in this process;
    ``exiting``: the process ends next, so the stop-signal handlers stay)."""
    from objecttracker.core.errors import UserError
    from objecttracker.pipeline.signals import Interrupted, StopSignals

    argv = list(sys.argv[1:] if argv is None else argv)
    # From the start: a signal never lands mid-import.
    with StopSignals(restore=not exiting) as signals:
        try:
            try:
                if argv[:1] == ["batch"]:
                    from objecttracker.pipeline.batch import main as batch_main

                    return batch_main(argv[1:], signals)
                if argv[:1] == ["fetch-assets"]:
                    from objecttracker.core.assets import main as fetch_main

                    return fetch_main(argv[1:])
                return run_command(build_parser().parse_args(argv), signals)
            except UserError:
                # A step that failed after a stop signal (a stream open cut short) is
                # reported as the signal: the user asked to stop.
                signals.check()
                raise
        except UserError as exc:
            print(f"objecttracker: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except Interrupted as stop:  # during start-up: nothing was written
            print(f"objecttracker: {stop.reason}", file=sys.stderr)
            return stop.exit_status
        except KeyboardInterrupt:
            print("objecttracker: interrupted", file=sys.stderr)
            return EXIT_SIGINT


class _LossyStream:
    """A text stream (``sys.stderr``, ``sys.stdout``) whose writes never fail: what the
    other end no longer takes is dropped.  A closed terminal (SIGHUP, then ``EIO`` on
    every write) or a reader that left a pipe (``EPIPE``) must not turn a run that
    stopped cleanly, its output written, into a traceback and exit status 1: the
    report line goes nowhere, the status stays the run's."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except OSError:
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError:
            pass

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)  # isatty, fileno, encoding, ...


def cli() -> NoReturn:
    """Console entry point: :func:`main`, then end the process at once.

    Every output file is closed by then, so the process skips the interpreter's
    shutdown (``os._exit`` after flushing stdout and stderr): the shutdown resets the
    signal handlers, so a late second Ctrl-C would kill the process by its signal, and
    it would stop a pipeline thread abandoned inside OpenCV in C++ code, which aborts
    the process (``terminate called without an active exception``).  Its report lines
    cannot fail it (:class:`_LossyStream`).
    """
    sys.stdout, sys.stderr = _LossyStream(sys.stdout), _LossyStream(sys.stderr)
    status = main(exiting=True)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


if __name__ == "__main__":
    cli()
