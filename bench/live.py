"""Live mode: latency, drops, accuracy and memory of live runs with the default config.

    python -m bench.live [--cases pets7,tud25,pets25,heavy960,mem1080|grid|dial|rtsp] [--dial]
                         [--frames N] [--plot PNG]

Each case runs the real pipeline (default configuration, YOLOX-nano, MEDIANFLOW,
interval 4, look-ahead on, ``Live.MaxLatency`` 50 ms) in a process of its own, so its
peak RSS is its own:

* ``pets7``: PETS09-S2L1 replayed as a 7 fps camera (``--realtime --set Source.Fps=7``);
* ``tud25``: TUD-Campus replayed at its 25 fps;
* ``pets25``: PETS09-S2L1 replayed as a 25 fps camera;
* ``heavy960``: the first 600 frames of PETS09-S2L1 as a 30 fps camera with
  ``Network.InputSize`` 960 (a detector slower than the frame period);
* ``tud25_rtsp``: TUD-Campus's frames streamed at 25 fps as H.264 over RTSP by a local
  gst-rtsp-server (``tests/cameras.py``), as many frames as ``tud25`` (latency and
  drops only: the stream starts wherever its loop is);
* ``mem1080``: a batch run over a folder of 1080p frames (PETS09-S2L1 upscaled, made in
  a temporary folder) with ``Tracker.Interval`` and ``Tracker.MaxAge`` 100000, the
  look-ahead's worst case.

The offline default runs (``pets_offline``, ``tud_offline``) are scored beside them.
``--cases grid``: TUD-Campus at 25 fps with every fixed (``Network.InputSize``,
``Tracker.Interval``) pair of 320/416/640 × 1/2/4/8, ``Network.InputSize: auto``
(``tud25_auto``) and auto with the adaptive scheduler (``tud25_auto_adaptive``); the
``sides`` column counts the detections per input side.
``--cases rtsp``: ``tud25`` and ``tud25_rtsp`` in turn, :data:`RTSP_PAIRS` times.
``--dial`` (``--cases dial``): ``Live.MaxLatency`` at each of :data:`DIAL_MS` on PETS09-S2L1 as its
7 fps camera and TUD-Campus as its 25 fps one (``dial_pets7_MS``, ``dial_tud25_MS``),
beside the offline runs; ``--plot PNG`` draws each sequence's latency p95 against MOTA
and IDF1 (offline dashed), one point per setting.
Printed: capture→result latency p50/p95/max over the processed frames, drops by
reason, the share of processed frames a later detection corrected before they left the
look-ahead (``corrected %``), detections, the detector's own mean latency, MOTA/IDF1 (devkit GT convention,
``evaluation.mot``), peak RSS and RSS at the first and last quarter of the run, and the
documented memory bound (``docs/architecture.md#memory-bound``) where it applies.
Needs ``../shared`` (MOT15 ground truth) and the set-up assets.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from bench.common import (DEFAULT_MODEL, DEFAULT_SOURCE, EXIT_BAD_INPUT, EXIT_OK, REPO_ROOT, SHARED,
                          BenchError, positive_int)
from bench.long_run import rss_mib

PROG = "bench.live"
MOT15 = SHARED / "data" / "mot15"
RSS_EVERY = 25  # frames between RSS samples
#: case -> (sequence, realtime, overrides)
CASES: dict[str, tuple[str, bool, dict[str, Any]]] = {
    "pets_offline": ("PETS09-S2L1", False, {}),
    "pets7": ("PETS09-S2L1", True, {"Source.Fps": 7.0}),
    "pets25": ("PETS09-S2L1", True, {"Source.Fps": 25.0}),
    "heavy960": ("PETS09-S2L1", True, {"Source.Fps": 30.0, "Network.InputSize": 960,
                                       "Source.MaxFrames": 600}),
    "tud_offline": ("TUD-Campus", False, {}),
    "tud25": ("TUD-Campus", True, {}),
    "mem1080": ("1080p", False, {"Tracker.Interval": 100000, "Tracker.MaxAge": 100000}),
}
#: The operating-point grid at 25 fps (TUD-Campus): every fixed (input side, interval)
#: pair, and the automatic one (``Network.InputSize: auto``, the default interval 4).
GRID_SIDES, GRID_INTERVALS = (320, 416, 640), (1, 2, 4, 8)
for _side in GRID_SIDES:
    for _interval in GRID_INTERVALS:
        CASES[f"tud25_{_side}_i{_interval}"] = (
            "TUD-Campus", True, {"Network.InputSize": _side, "Tracker.Interval": _interval})
CASES["tud25_auto"] = ("TUD-Campus", True, {"Network.InputSize": "auto"})
CASES["tud25_auto_adaptive"] = ("TUD-Campus", True, {"Network.InputSize": "auto",
                                                     "Tracker.Scheduler": "adaptive"})
GRID_CASES = tuple(c for c in CASES if c.startswith("tud25_"))
#: ``Live.MaxLatency`` settings of the latency-accuracy dial (ms).
DIAL_MS = (0, 40, 80, 160, 320, 2000)  # 2000: the default look-ahead fits at 7 fps
for _ms in DIAL_MS:
    CASES[f"dial_pets7_{_ms}"] = ("PETS09-S2L1", True, {"Source.Fps": 7.0,
                                                       "Live.MaxLatency": _ms})
    CASES[f"dial_tud25_{_ms}"] = ("TUD-Campus", True, {"Live.MaxLatency": _ms})
DIAL_CASES = ("pets_offline", "tud_offline",
              *(f"dial_{seq}_{ms}" for seq in ("pets7", "tud25") for ms in DIAL_MS))
#: Cases read from a local camera server (``tests/cameras.py``) streaming the sequence's
#: frames looped at its rate: case -> (sequence, server kind).  The stream's first
#: frame is wherever the loop was, so only latency and drops are scored.
STREAM_CASES = {"tud25_rtsp": ("TUD-Campus", "rtsp")}
CASES.update({name: (sequence, True, {}) for name, (sequence, _) in STREAM_CASES.items()})
DEFAULT_CASES = ("pets_offline", "pets7", "tud_offline", "tud25", "tud25_rtsp", "pets25",
                 "heavy960", "mem1080")
#: RTSP against the same frames replayed from disk, interleaved pairs: what a real
#: stream adds to latency, beside the machine's run-to-run noise.
RTSP_PAIRS = 3
RTSP_CASES = ("tud25", "tud25_rtsp") * RTSP_PAIRS
FRAMES_1080P = 300


def make_1080p_folder(folder: Path, frames: int) -> Path:
    """PETS09-S2L1's first ``frames`` frames upscaled to 1920x1080, as JPEG files."""
    import cv2

    capture = cv2.VideoCapture(str(DEFAULT_SOURCE))
    try:
        for index in range(1, frames + 1):
            ok, frame = capture.read()
            if not ok:
                raise BenchError(f"cannot read frame {index} of {DEFAULT_SOURCE}")
            big = cv2.resize(frame, (1920, 1080), interpolation=cv2.INTER_LINEAR)
            cv2.imwrite(str(folder / f"{index:06d}.jpg"), big, [cv2.IMWRITE_JPEG_QUALITY, 90])
    finally:
        capture.release()
    return folder


def run_case(name: str, frames: int | None) -> dict[str, Any]:
    """Run one case in this process; the figures as a JSON-able mapping."""
    from objecttracker.evaluation.datasets import load_sequence
    from objecttracker.evaluation.mot import evaluate_sequence
    from objecttracker.pipeline.config import load_config
    from objecttracker.pipeline.runner import Pipeline

    sequence, realtime, overrides = CASES[name]
    values: dict[str, Any] = {"Network.Model": str(DEFAULT_MODEL), "Logger.Status": False,
                              "GUI.Enabled": False, **overrides}
    seq = None
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        if sequence == "1080p":
            values["Source.Path"] = str(make_1080p_folder(Path(tmp), frames or FRAMES_1080P))
        elif name in STREAM_CASES:
            stack.enter_context(_stream(name, values, frames))
            realtime = False  # a stream is live by itself
        else:
            seq = load_sequence(MOT15 / sequence, video_dir=DEFAULT_SOURCE.parent)
            values["Source.Path"] = str(seq.require_source())
            values.setdefault("Source.Fps", float(seq.fps))
        if frames:
            values["Source.MaxFrames"] = min(frames, values.get("Source.MaxFrames") or frames)
        config = load_config(None).with_overrides(values, origin=PROG)
        pipeline = Pipeline(config, realtime=realtime)
        latencies: list[float] = []
        corrected: list[bool] = []  # a later detection reached the frame before it left
        drops: dict[str, int] = {}
        hyp: dict[int, np.ndarray] = {}
        rss: list[float] = []
        sides: dict[int, int] = {}

        def sink(result) -> None:
            if (side := result.input_side) is not None:
                sides[side] = sides.get(side, 0) + 1
            hyp[result.index] = np.array([[o.id, *o.box, o.score] for o in result.objects],
                                         dtype=float).reshape(-1, 6)
            if result.source == "dropped":
                drops[result.drop_reason] = drops.get(result.drop_reason, 0) + 1
            else:
                latencies.append(result.latency_ms)
                corrected.append(bool(result.lookahead and result.lookahead["corrected"]))
            if result.index % RSS_EVERY == 0:
                rss.append(rss_mib())

        width, height = pipeline.source.info.size or (0, 0)
        started = time.monotonic()
        summary = pipeline.run([sink])
        wall = time.monotonic() - started
    figures: dict[str, Any] = {
        "case": name, "frames": summary["frames_in"], "wall_s": round(wall, 1),
        "detections": summary["detections_run"], "drops": drops,
        "latency_ms": [round(float(v), 1) for v in np.percentile(latencies, [50, 95, 100])]
        if latencies else None,
        "corrected_pct": round(100.0 * sum(corrected) / len(corrected)) if corrected else None,
        "detector_ms": round(1000.0 / summary["fps_network"], 1) if summary["fps_network"] else None,
        "frame_period_ms": round(1000.0 / values["Source.Fps"], 1)
        if realtime and values.get("Source.Fps") else None,
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "rss_quarters_mib": [round(rss[len(rss) // 4], 1), round(rss[-1], 1)] if len(rss) >= 4
        else None,
        "frame_mib": round(width * height * 3 / 2**20, 2),
        "buffer_size": config["Source.BufferSize"],
        "sides": {str(k): v for k, v in sorted(sides.items())},
    }
    if seq is not None:
        score = evaluate_sequence(seq, hyp, last_frame=summary["frames_in"])
        figures["mota"] = round(100 * score.metrics["mota"], 1)
        figures["idf1"] = round(100 * score.metrics["idf1"], 1)
    return figures


@contextlib.contextmanager
def _stream(name: str, values: dict[str, Any], frames: int | None) -> Iterator[None]:
    """Serve a stream case's sequence from a local camera server while the case runs;
    ``values`` get its URL and as many frames as the sequence has (or ``frames``)."""
    from objecttracker.evaluation.datasets import load_sequence
    from tests.cameras import Camera, server_unavailable

    sequence, kind = STREAM_CASES[name]
    reason = server_unavailable() if kind == "rtsp" else None
    if reason:
        raise BenchError(f"{name}: {reason}")
    seq = load_sequence(MOT15 / sequence)
    camera = Camera(kind, seq.folder / "img1", fps=round(seq.fps))  # img1/%06d.jpg
    camera.start()
    try:
        values["Source.Path"] = camera.url
        values["Source.MaxFrames"] = frames or seq.length
        yield
    finally:
        camera.stop()


def table(rows: list[dict[str, Any]]) -> str:
    header = ["case", "frames", "detections", "sides", "drops", "latency p50/p95/max ms",
              "corrected %", "detector ms", "frame period ms", "MOTA", "IDF1", "peak RSS MiB",
              "RSS 1st quarter → end MiB"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        latency = "/".join(f"{v:.0f}" for v in row["latency_ms"]) if row["latency_ms"] else "-"
        quarters = " → ".join(f"{v:.0f}" for v in row["rss_quarters_mib"]) \
            if row["rss_quarters_mib"] else "-"
        drops = ", ".join(f"{n} {why}" for why, n in row["drops"].items()) or "0"
        lines.append("| " + " | ".join(str(v) for v in [
            row["case"], row["frames"], row["detections"],
            ", ".join(f"{k}×{n}" for k, n in row.get("sides", {}).items()) or "-", drops, latency,
            "-" if row.get("corrected_pct") is None else row["corrected_pct"],
            row["detector_ms"] or "-", row["frame_period_ms"] or "-", row.get("mota", "-"),
            row.get("idf1", "-"), row["peak_rss_mib"], quarters]) + " |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"python -m {PROG}", description=__doc__.split("\n")[0])
    parser.add_argument("--cases", default=",".join(DEFAULT_CASES),
                        help="comma-separated case names (see the module docstring); "
                        "'grid': the 25 fps operating-point grid (tud25_SIDE_iINTERVAL and "
                        "tud25_auto); 'dial': Live.MaxLatency on both sequences; 'rtsp': "
                        "tud25 and tud25_rtsp, interleaved, three times")
    parser.add_argument("--dial", action="store_true", help="the same as --cases dial")
    parser.add_argument("--plot", type=Path, default=None,
                        help="with the dial: write its latency-accuracy plot (PNG) here")
    parser.add_argument("--frames", type=positive_int, default=None,
                        help="stop every case after N frames (default: whole sequences)")
    parser.add_argument("--one", help=argparse.SUPPRESS)  # a child process: one case, JSON out
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.one:
            print(json.dumps(run_case(args.one, args.frames)))
            return EXIT_OK
        cases = [c.strip() for c in ("dial" if args.dial else args.cases).split(",")
                 if c.strip()]
        groups = {"grid": GRID_CASES, "dial": DIAL_CASES, "rtsp": RTSP_CASES}
        cases = [g for c in cases for g in groups.get(c, (c,))]
        unknown = [c for c in cases if c not in CASES]
        if unknown:
            raise BenchError(f"unknown case {unknown[0]!r} (one of {', '.join(CASES)})")
        for needed in (MOT15, DEFAULT_SOURCE, DEFAULT_MODEL):
            if not needed.exists():
                raise BenchError(f"missing {needed} (run scripts/setup.sh; ../shared is needed)")
    except BenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    rows = []
    for case in cases:
        print(f"{PROG}: {case} ...", file=sys.stderr, flush=True)
        command = [sys.executable, "-m", PROG, "--one", case]
        if args.frames:
            command += ["--frames", str(args.frames)]
        done = subprocess.run(command, cwd=REPO_ROOT, capture_output=True, text=True)
        if done.returncode != 0:
            print(f"{PROG}: {case} failed:\n{done.stderr}", file=sys.stderr)
            return 1
        rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
        print(f"{PROG}: {json.dumps(rows[-1])}", file=sys.stderr, flush=True)
    print(f"`{' '.join(['python -m', PROG, *(argv or sys.argv[1:])])}`, "
          f"{time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores\n")
    print(table(rows))
    if args.plot is not None:
        plot_dial(rows, args.plot)
        print(f"\nplot: `{args.plot}`")
    return EXIT_OK


def plot_dial(rows: list[dict[str, Any]], path: Path) -> None:
    """Latency p95 against MOTA and IDF1 for each sequence's dial cases (a point per
    ``Live.MaxLatency``, labelled), the offline run's scores dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_case = {row["case"]: row for row in rows}
    figure, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    for axis, metric in zip(axes, ("mota", "idf1")):
        for seq, offline, colour in (("pets7", "pets_offline", "tab:blue"),
                                     ("tud25", "tud_offline", "tab:orange")):
            points = [(by_case[c]["latency_ms"][1], by_case[c][metric], ms) for ms in DIAL_MS
                      if (c := f"dial_{seq}_{ms}") in by_case]
            if not points:
                continue
            axis.plot([p[0] for p in points], [p[1] for p in points], "o-", color=colour,
                      label=seq)
            for x, y, ms in points:
                axis.annotate(f"{ms}", (x, y), textcoords="offset points", xytext=(3, 4),
                              fontsize=8)
            if offline in by_case:
                axis.axhline(by_case[offline][metric], color=colour, linestyle="--",
                             label=f"{seq} offline")
        axis.set_xlabel("latency p95 (ms); labels: Live.MaxLatency (ms)")
        axis.set_ylabel(metric.upper() + " (%)")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


if __name__ == "__main__":
    sys.exit(main())
