"""What the timeline and the recorder cost the GUI thread, per frame.

    python -m bench.timeline [--frames 1000,10000,100000] [--ticks 60] [--record 200]
                             [--source PATH] [--no-matplotlib]

Four measurements, each the median over ``--ticks`` (or ``--record``) repeats, printed
as a Markdown report:

* ``Timeline.add``: one record appended to the data (no Qt), per frame.
* the widget (:class:`objecttracker.gui.timeline.TimelineWidget`, 800x200) holding N
  frames: one display tick = add one frame + ``refresh()`` (hands the data to
  pyqtgraph), and the same tick plus a full paint of the widget (``QWidget.grab``: what
  the screen would cost), for each N of ``--frames``.
* for comparison, matplotlib (Agg, the renderer behind ``FigureCanvasQTAgg``) drawing
  the same three FPS lines and the kind strip once per tick (``--no-matplotlib`` skips).
* :meth:`objecttracker.gui.recorder.VideoRecorder.write` per 768x576 frame, for each
  codec the recorder uses (``mp4v`` in .mp4, ``MJPG`` in .avi), into a temporary
  folder, and ``save_snapshot`` of one such frame as PNG and JPEG.  The frames are the
  demo video's (PETS09-S2L1, 768x576) when it is in the asset cache, else TUD-Campus
  scaled to 768x576.

Qt's platform is ``QT_QPA_PLATFORM`` when set, else the X server of ``DISPLAY``, else
``offscreen``.  Nothing asserts on the figures: they depend on the machine and on what
else it is doing.

Exit status: 0 done, 2 bad input (no frames to record: one line on stderr).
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
from typing import Callable, Sequence

from bench.common import (DEFAULT_SOURCE, EXIT_BAD_INPUT, EXIT_OK, SHARED, BenchError,
                          offscreen_without_display, positive_int)
from bench.pipeline_fps import cpu_model

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

PROG = "bench.timeline"
WIDGET_SIZE = (800, 200)
RECORD_SIZE = (768, 576)
PATTERN = ("network", "tracker", "tracker", "tracker")  # interval 4, 1 % dropped
TUD_CAMPUS = SHARED / "data" / "mot15" / "TUD-Campus" / "img1"


def frame_counts(text: str) -> list[int]:
    try:
        counts = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers like 1000,10000, got {text!r}") \
            from None
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"expected numbers >= 1, got {text!r}")
    return counts


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=frame_counts, default=[1000, 10000, 100000],
                        help="timeline lengths to measure, comma-separated "
                             "(default: 1000,10000,100000)")
    parser.add_argument("--ticks", type=positive_int, default=60,
                        help="display ticks measured per length (default: 60)")
    parser.add_argument("--record", type=positive_int, default=200,
                        help="frames recorded per codec (default: 200)")
    parser.add_argument("--source", default=str(DEFAULT_SOURCE),
                        help="video whose frames are recorded (default: the demo video)")
    parser.add_argument("--no-matplotlib", action="store_true",
                        help="skip the matplotlib comparison")
    return parser


def median_ms(samples: Sequence[float]) -> float:
    return statistics.median(samples) * 1e3


def timed(step: Callable[[], object], repeats: int) -> list[float]:
    samples = []
    for _ in range(repeats):
        started = time.perf_counter()
        step()
        samples.append(time.perf_counter() - started)
    return samples


class Records:
    """Synthetic frames: interval-4 kinds, one in a hundred dropped, smooth FPS figures."""

    def __init__(self) -> None:
        import math

        from objecttracker.gui.timeline import TimelineRecord

        self.record, self.sin, self.next = TimelineRecord, math.sin, 1

    def take(self, count: int) -> list:
        out = []
        for i in range(self.next, self.next + count):
            kind = "dropped" if i % 100 == 37 else PATTERN[i % len(PATTERN)]
            out.append(self.record(i, kind, 12 + 2 * self.sin(i / 50), 28 + self.sin(i / 7),
                                   24 + self.sin(i / 30)))
        self.next += count
        return out


def bench_add(ticks: int) -> float:
    """µs per ``Timeline.add`` of one record, appended one at a time past 10,000."""
    from objecttracker.gui.timeline import Timeline

    timeline, records = Timeline(), Records()
    batch = records.take(10_000 + ticks * 100)
    started = time.perf_counter()
    for record in batch:
        timeline.add(record)
    return (time.perf_counter() - started) / len(batch) * 1e6


def bench_widget(counts: Sequence[int], ticks: int) -> list[tuple[int, float, float]]:
    """Per N: (N, ms of add + refresh, ms of add + refresh + paint) per display tick."""
    from PyQt5.QtWidgets import QApplication

    from objecttracker.gui.timeline import TimelineWidget

    app = QApplication.instance() or QApplication([PROG])
    rows = []
    for count in counts:
        widget = TimelineWidget(max_rate=None)  # a redraw on every tick
        widget.resize(*WIDGET_SIZE)
        widget.show()
        app.processEvents()
        records = Records()
        widget.add(records.take(count))
        widget.refresh()
        widget.grab()  # first paint: fonts, caches

        def tick() -> None:
            widget.add(records.take(1))
            widget.set_current(records.next - 1)
            widget.refresh()

        def tick_and_paint() -> None:
            tick()
            widget.grab()

        refresh = median_ms(timed(tick, ticks))
        painted = median_ms(timed(tick_and_paint, ticks))
        rows.append((count, refresh, painted))
        widget.close()
        widget.deleteLater()
        app.processEvents()
    return rows


def bench_matplotlib(counts: Sequence[int], ticks: int) -> list[tuple[int, float]]:
    """Per N: ms of one full Agg draw of the same figure (what FigureCanvasQTAgg does)."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from objecttracker.gui.timeline import FPS_COLORS, Timeline, strip_image

    matplotlib.rcParams["path.simplify"] = True
    rows = []
    for count in counts:
        timeline, records = Timeline(), Records()
        timeline.add(records.take(count))
        figure = Figure(figsize=(WIDGET_SIZE[0] / 100, WIDGET_SIZE[1] / 100), dpi=100)
        canvas = FigureCanvasAgg(figure)
        top, bottom = figure.subplots(2, 1, sharex=True, height_ratios=(2, 1))
        lines = [top.plot([], [], lw=1, color=[c / 255 for c in color])[0]
                 for color in FPS_COLORS]
        image = bottom.imshow(strip_image(timeline.strip()[2]).transpose(1, 0, 2),
                              aspect="auto", interpolation="nearest", origin="lower")

        def tick() -> None:
            timeline.add(records.take(1))
            x, fps = timeline.indices, timeline.fps
            for column, line in enumerate(lines):
                line.set_data(x, fps[:, column])
            first, span, counts_ = timeline.strip()
            image.set_data(strip_image(counts_).transpose(1, 0, 2))
            image.set_extent((first - 0.5, first + span - 0.5, 0, 1))
            top.relim()
            top.autoscale_view()
            canvas.draw()

        tick()
        rows.append((count, median_ms(timed(tick, ticks))))
    return rows


def record_frames(source: str, count: int) -> tuple[list, str]:
    """``count`` 768x576 BGR frames and where they came from."""
    import cv2

    frames = []
    if Path(source).is_file():
        capture = cv2.VideoCapture(source)
        while len(frames) < count:
            ok, frame = capture.read()
            if not ok:
                break
            frames.append(cv2.resize(frame, RECORD_SIZE) if frame.shape[1::-1] != RECORD_SIZE
                          else frame)
        capture.release()
        if frames:
            return frames, f"{source} (first {len(frames)} frames)"
    images = sorted(TUD_CAMPUS.glob("*.jpg"))[:count]
    for path in images:
        frames.append(cv2.resize(cv2.imread(str(path)), RECORD_SIZE))
    if not frames:
        raise BenchError(f"no frames to record: neither {source} nor {TUD_CAMPUS} exists")
    return frames, f"{TUD_CAMPUS} ({len(frames)} frames scaled to 768x576)"


def bench_recorder(frames: list, count: int) -> list[tuple[str, float, float, float]]:
    """Per codec: (file type, ms per write, ms of stop, MB per 100 frames)."""
    from objecttracker.gui.recorder import CODECS, VideoRecorder, save_snapshot

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-timeline-") as tmp:
        for suffix in (".mp4", ".avi"):
            target = Path(tmp) / f"recording{suffix}"
            recorder = VideoRecorder().start(target, 25.0, RECORD_SIZE)
            recorder.write(frames[0])  # the encoder's first frame, not counted
            samples = []
            for i in range(count):
                frame = frames[i % len(frames)]
                started = time.perf_counter()
                recorder.write(frame)
                samples.append(time.perf_counter() - started)
            started = time.perf_counter()
            info = recorder.stop()
            stop = time.perf_counter() - started
            megabytes = target.stat().st_size / 1e6 * 100 / info.frames
            rows.append((f"{suffix} ({CODECS[suffix]})", median_ms(samples), stop * 1e3,
                         megabytes))
        for suffix in (".png", ".jpg"):
            samples = timed(lambda: save_snapshot(Path(tmp) / f"snapshot{suffix}", frames[0]),
                            max(5, count // 20))
            size = (Path(tmp) / f"snapshot{suffix}").stat().st_size / 1e6
            rows.append((f"snapshot {suffix}", median_ms(samples), 0.0, size))
    return rows


def report(argv: Sequence[str], args: argparse.Namespace, add_us: float, widget_rows,
           mpl_rows, recorder_rows, frames_from: str) -> str:
    import cv2
    import numpy
    import pyqtgraph
    from PyQt5.QtCore import QT_VERSION_STR
    from PyQt5.QtGui import QGuiApplication

    mpl = dict(mpl_rows)
    lines = [
        "## Timeline and recorder benchmark",
        "",
        f"- command: `{shlex.join(['python', '-m', PROG, *argv])}`",
        f"- machine: {cpu_model()}, {os.cpu_count()} cores, {platform.system()} "
        f"{platform.release()}; Qt platform {QGuiApplication.platformName()}",
        f"- versions: Python {platform.python_version()}, Qt {QT_VERSION_STR}, pyqtgraph "
        f"{pyqtgraph.__version__}, OpenCV {cv2.__version__}, numpy {numpy.__version__}"
        + (f", matplotlib {matplotlib_version()}" if mpl else ""),
        f"- `Timeline.add`: {add_us:.2f} µs per frame (appended one at a time)",
        "",
        f"Timeline widget {WIDGET_SIZE[0]}x{WIDGET_SIZE[1]}, one display tick (median of "
        f"{args.ticks}):",
        "",
        "| frames held | add 1 + refresh, ms | add 1 + refresh + paint, ms |"
        + (" matplotlib Agg draw, ms |" if mpl else ""),
        "|---:|---:|---:|" + ("---:|" if mpl else ""),
    ]
    for count, refresh, painted in widget_rows:
        lines.append(f"| {count:,} | {refresh:.2f} | {painted:.2f} |"
                     + (f" {mpl[count]:.1f} |" if mpl else ""))
    lines += [
        "",
        f"Recorder, 768x576 frames (median of {args.record} writes; frames: {frames_from}):",
        "",
        "| file | ms per frame | stop(), ms | MB per 100 frames (snapshot: MB) |",
        "|---|---:|---:|---:|",
    ]
    for name, write, stop, size in recorder_rows:
        lines.append(f"| {name} | {write:.2f} | {stop:.1f} | {size:.2f} |")
    return "\n".join(lines)


def matplotlib_version() -> str:
    import matplotlib

    return matplotlib.__version__


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    offscreen_without_display()
    try:
        frames, frames_from = record_frames(args.source, min(args.record, 100))
        print(f"{PROG}: Timeline.add", file=sys.stderr)
        add_us = bench_add(args.ticks)
        print(f"{PROG}: widget at {', '.join(map(str, args.frames))} frames", file=sys.stderr)
        widget_rows = bench_widget(args.frames, args.ticks)
        mpl_rows = []
        if not args.no_matplotlib:
            print(f"{PROG}: matplotlib", file=sys.stderr)
            mpl_rows = bench_matplotlib(args.frames, max(5, args.ticks // 4))
        print(f"{PROG}: recorder", file=sys.stderr)
        recorder_rows = bench_recorder(frames, args.record)
    except BenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    print(report(argv, args, add_us, widget_rows, mpl_rows, recorder_rows, frames_from),
          flush=True)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
