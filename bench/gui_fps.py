"""Pipeline FPS with the GUI open versus headless, on the same input.

    python -m bench.gui_fps [--source PATH] [--model PATH] [--tracker MEDIANFLOW]
                            [--interval 4] [--repeat 2] [--max-frames N] [--write-frames]
                            [--kinds headless gui gui+timeline gui+record]

Runs the same configuration (``Tracker.Scheduler: interval``, ``--interval``, the
visual tracker ``--tracker``; every other key at its default, so a batch run with the
regime controller off; the look-ahead off, as the GUI always runs) alternately headless (``Pipeline.run`` in this process, as
``bench.pipeline_fps`` does) and with the GUI's main window open (:class:`objecttracker.gui.app.
MainWindow`, the pipeline on its worker thread, the views redrawn at the screen's
pace; ``gui`` with the timeline hidden and no recording, ``gui+timeline`` with the
timeline drawn, ``gui+record`` recording every annotated output frame to a video),
``--repeat`` times each after one warm-up run of each kind, and prints a
Markdown report: the pipeline FPS of every run (from the run's summary), the medians,
and the ratio GUI / headless, plus the CPU time of the process and of the GUI's own
thread, and how many frames the GUI actually drew.

Qt's platform is ``QT_QPA_PLATFORM`` when set, else the X server of ``DISPLAY`` (e.g.
under ``xvfb-run -a``), else ``offscreen`` (no X server needed).
``Logger.Status`` is false unless ``--write-frames`` (then both kinds write the
per-frame YAML files into a temporary folder).  Nothing asserts on the figures.

Exit status: 0 done, 2 bad input (a missing asset, a bad setting: one line on stderr).
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

from bench.common import (DEFAULT_MODEL, DEFAULT_SOURCE, EXIT_BAD_INPUT, EXIT_OK, BenchError,
                          offscreen_without_display, positive_int)

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

WARMUP_FRAMES = 16
PROG = "bench.gui_fps"
KINDS = ("headless", "gui", "gui+timeline", "gui+record")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--source", default=str(DEFAULT_SOURCE),
                        help="input (default: the demo video in the asset cache)")
    parser.add_argument("--model", default=str(DEFAULT_MODEL),
                        help="ONNX model (default: yolox_nano.onnx in the asset cache)")
    parser.add_argument("--tracker", default="MEDIANFLOW",
                        help="visual tracker type (default: MEDIANFLOW; CORRELATION: dlib)")
    parser.add_argument("--interval", type=positive_int, default=4,
                        help="detect on every N-th frame (default: 4)")
    parser.add_argument("--repeat", type=positive_int, default=2,
                        help="runs of each kind (default: 2)")
    parser.add_argument("--max-frames", type=positive_int, default=None,
                        help="stop each run after N frames (default: the whole source)")
    parser.add_argument("--write-frames", action="store_true",
                        help="write the per-frame YAML and results.txt in both kinds")
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS,
                        help="what to compare (default: all)")
    return parser




def cpu_seconds() -> float:
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def make_config(args: argparse.Namespace, out_dir: str | None):  # -> Config
    from objecttracker.pipeline.config import load_config
    from objecttracker.tracker.single import TRACKER_TYPES

    kind = args.tracker.strip().upper()
    overrides: dict[str, Any] = {
        "Source.Path": os.path.abspath(args.source),
        "Network.Model": os.path.abspath(args.model),
        "Tracker.Lib": "dlib" if kind in TRACKER_TYPES["dlib"] else "opencv",
        "Tracker.Type": kind,
        "Tracker.Scheduler": "interval",
        "Tracker.Interval": args.interval,
        "Tracker.Lookahead": False,  # as the GUI runs (gui.worker.open_run)
        "Logger.Status": out_dir is not None,
        "GUI.Enabled": False,
    }
    if out_dir is not None:
        overrides["Logger.Path"] = out_dir
    if args.max_frames is not None:
        overrides["Source.MaxFrames"] = args.max_frames
    return load_config(None).with_overrides(overrides, origin=PROG)


def run_headless(config) -> dict[str, Any]:
    from objecttracker.logger.writers import RunWriter
    from objecttracker.pipeline.runner import Pipeline

    pipeline = Pipeline(config)
    writer = RunWriter(config["Logger.Path"], config["Logger.FrameFiles"]) \
        if config["Logger.Status"] else None
    summary = pipeline.run([writer.write_frame] if writer else [])
    if writer:
        writer.close(summary)
    return summary


def run_gui(config, app, kind: str = "gui",
            record_dir: str | None = None) -> tuple[dict[str, Any], dict[str, int], str]:
    """One run with the main window open; returns its summary, frames drawn per view,
    and what the window drew on (its display rate, overlays, track list)."""
    from PyQt5.QtCore import QEventLoop, QTimer

    from objecttracker.gui.app import MainWindow
    from objecttracker.gui.worker import open_run

    if kind == "gui+record":  # the recording goes where the output would
        config = config.with_overrides({"Logger.Status": True, "Logger.FrameFiles": False,
                                        "Logger.Path": record_dir}, origin=PROG)
    window = MainWindow(config, opened=open_run(config))
    window.set_timeline_visible(kind == "gui+timeline")
    window.show()
    if kind == "gui+record":
        while window.worker.opened_info() is None:
            app.processEvents()
        window.set_recording(True)
    loop = QEventLoop()
    poll = QTimer()
    poll.timeout.connect(lambda: None if window.worker.alive else loop.quit())
    poll.start(50)
    loop.exec_()
    poll.stop()
    app.processEvents()
    drawn = {name: view.frames_shown for name, view in window.views.items()}
    overlays = [name for name in ("labels", "scores", "trails", "follow")
                if getattr(window.overlay, name)]
    drawing = f"display timer {window.display_fps:.0f} Hz; Output overlays: " \
        f"{', '.join(overlays) or 'none'}; track list " \
        f"{'shown' if window.docks['tracks'].isVisible() else 'hidden'}"
    summary = window.worker.summary
    error = window.worker.error
    window.close()
    app.processEvents()
    if error:
        raise BenchError(f"the GUI run failed: {error.splitlines()[0]}")
    return summary, drawn, drawing


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    offscreen_without_display()
    from objecttracker.core.errors import UserError

    try:
        for what, path in (("source", args.source), ("model", args.model)):
            if not Path(path).exists():
                raise BenchError(f"{what} not found: {path} (run scripts/setup.sh)")
        from PyQt5.QtWidgets import QApplication

        app = QApplication.instance() or QApplication([PROG])
        args.load_before = load_average()
        with tempfile.TemporaryDirectory(prefix="objecttracker-guibench-") as tmp:
            out = tmp if args.write_frames else None
            config = make_config(args, out)
            warm = config.with_overrides({"Source.MaxFrames": WARMUP_FRAMES}, origin=PROG)
            print(f"{PROG}: warm-up ({WARMUP_FRAMES} frames each, not counted)",
                  file=sys.stderr, flush=True)
            record_dir = os.path.join(tmp, "recording")
            for kind in args.kinds:
                if kind == "headless":
                    run_headless(warm)
                else:
                    run_gui(warm, app, kind, record_dir)
            rows: list[tuple[str, int, dict[str, Any], float, dict[str, int] | None,
                     float | None]] = []
            started = time.monotonic()
            drawing = "no window"
            for rep in range(1, args.repeat + 1):
                kinds = list(args.kinds) if rep % 2 else list(reversed(args.kinds))
                for kind in kinds:
                    before, gui_before = cpu_seconds(), time.thread_time()
                    if kind == "headless":
                        summary, drawn = run_headless(config), None
                    else:
                        summary, drawn, drawing = run_gui(config, app, kind, record_dir)
                    cpu = cpu_seconds() - before
                    # The GUI's own thread (this one; the pipeline runs on others).
                    gui_cpu = None if drawn is None else time.thread_time() - gui_before
                    rows.append((kind, rep, summary, cpu, drawn, gui_cpu))
                    print(f"{PROG}: {kind:<8} run {rep}/{args.repeat}: "
                          f"{summary['frames_out']} frames, {summary['fps_pipeline']:.2f} FPS "
                          f"pipeline, {summary['wall_seconds']:.1f} s wall, {cpu:.1f} s CPU"
                          + (f", drawn {drawn}" if drawn else ""),
                          file=sys.stderr, flush=True)
            elapsed = time.monotonic() - started
    except (BenchError, UserError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    print(report(args, argv, rows, elapsed, drawing), flush=True)
    return EXIT_OK


def load_average() -> str:
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except OSError:
        return "n/a"


def qt_platform() -> str:
    from PyQt5.QtGui import QGuiApplication

    name = QGuiApplication.platformName()
    return f"{name} (DISPLAY {os.environ['DISPLAY']})" if name == "xcb" else name


def report(args: argparse.Namespace, argv: Sequence[str], rows, elapsed: float,
           drawing: str) -> str:
    def med(kind: str, key: str) -> float:
        return statistics.median(r[2][key] for r in rows if r[0] == kind)

    def med_cpu(kind: str, column: int = 3) -> float | None:
        values = [r[column] for r in rows if r[0] == kind and r[column] is not None]
        return statistics.median(values) if values else None

    from PyQt5.QtCore import PYQT_VERSION_STR, QT_VERSION_STR

    from bench.pipeline_fps import core_count, cpu_model, versions

    load = load_average()
    lines = [
        "## GUI vs headless pipeline FPS",
        "",
        f"- command: `{shlex.join(['python', '-m', PROG, *argv])}`",
        f"- machine: {cpu_model()}, {core_count()} cores, {platform.system()} "
        f"{platform.release()}; load average (1 min) before / after: {args.load_before} / "
        f"{load} (other processes count too)",
        "- versions: " + ", ".join(f"{name} {ver}" for name, ver in versions().items())
        + f", Qt {QT_VERSION_STR}, PyQt5 {PYQT_VERSION_STR}",
        f"- Qt platform: {qt_platform()}; {drawing}",
        f"- source: {rows[0][2]['source']}; tracker {args.tracker.upper()}, interval "
        f"{args.interval}; output: "
        + ("per-frame YAML + results.txt" if args.write_frames else "none (Logger.Status false)"),
        f"- runs: {args.repeat} of each kind, alternating, after one warm-up of each; "
        f"{elapsed:.0f} s in all",
        "",
        "| kind | run | frames | detections | FPS pipeline | FPS network | FPS tracker | "
        "wall s | CPU s | GUI thread CPU s | frames drawn (input/output/network/tracker) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for kind, rep, summary, cpu, drawn, gui_cpu in rows:
        shown = "/".join(str(drawn[k]) for k in ("input", "output", "network", "tracker")) \
            if drawn else "-"
        lines.append(f"| {kind} | {rep} | {summary['frames_out']} | "
                     f"{summary['detections_run']} | {summary['fps_pipeline']:.2f} | "
                     f"{summary['fps_network']:.2f} | {summary['fps_tracker']:.2f} | "
                     f"{summary['wall_seconds']:.1f} | {cpu:.1f} | "
                     f"{'-' if gui_cpu is None else f'{gui_cpu:.2f}'} | {shown} |")
    kinds = list(dict.fromkeys(r[0] for r in rows))
    lines += ["", "| kind | median FPS pipeline | vs headless | median CPU s | "
              "median GUI thread CPU s |", "|---|---:|---:|---:|---:|"]
    headless = med("headless", "fps_pipeline") if "headless" in kinds else float("nan")
    for kind in kinds:
        fps = med(kind, "fps_pipeline")
        ratio = fps / headless if headless else float("nan")
        gui_cpu = med_cpu(kind, 5)
        lines.append(f"| {kind} | {fps:.2f} | {(ratio - 1) * 100:+.1f} % | "
                     f"{med_cpu(kind):.1f} | {'-' if gui_cpu is None else f'{gui_cpu:.2f}'} |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
