"""The speed benchmark suite: every scheduler and visual tracker against the peer pipeline.

    python -m bench.suite [--sequences PETS09-S2L1 TUD-Campus] [--quick] [--repeat N]
                          [--max-frames N] [--no-heavy] [--no-overlap]
                          [--plot docs/img/speed_accuracy.png] [--report PATH] [--json PATH]

For each sequence it runs, each in its own child process (``python -m bench.suite
--one CONFIG_JSON``, which prints one JSON line), so peak RSS is per configuration:

* the peer pipelines (:mod:`bench.peer`: OpenCV decode → the same YOLOX-nano detector →
  roboflow ``trackers`` SORT, OC-SORT or ByteTrack, every frame, one loop), each at its
  best score threshold on the sequence (:func:`bench.peer.best_score` over one
  detection pass, before the timed runs), first; ByteTrack again last: the mean FPS
  of its two runs is the reference every FPS is also given as a ratio to (**×peer**),
  and the *strongest peer* row takes each accuracy column's best peer;
* ``every_frame``; ``interval`` 2/4/8 × MOSSE, MEDIANFLOW, KCF; interval 4 with the
  motion model alone (``NONE``) and MOSSE/MEDIANFLOW without ``Tracker.Lookahead``; the
  ``buffer`` scheduler (MEDIANFLOW); ``adaptive`` (MEDIANFLOW, MOSSE, KCF, the motion
  model); the automatic operating point (``Network.InputSize: auto`` with a 50 FPS
  ``Tracker.TargetFps``, on interval 4 and on adaptive);

and measures end-to-end FPS, per-stage mean time (decode: the camera thread's
``read()``; detect: a network thread's busy time per detection (every_frame runs one
per core, so its detections overlap); track: the tracker's
work per frame, without its waits), per-frame latency p50/p95 (capture → result,
``FrameResult.latency_ms``), output delay (frames read by the camera but not yet
delivered when a result reaches the consumer), peak RSS and MOTA/IDF1
(:func:`objecttracker.evaluation.metrics.clear_metrics`).

Then, on the first sequence: the heavy-detector regime (``--realtime`` at
``Source.Fps`` 30, YOLOX-nano at ``Network.InputSize`` 960, ~5-7× the cost of its own
416) with the buffer and the adaptive scheduler, and the overlap settings (``Network.Threads`` = every core with and
without spin-waiting, and one core fewer, on every_frame with one network thread and on
interval 4 MOSSE;
``Tracker.Workers`` 1/2 on interval 4 MEDIANFLOW).

Prints a Markdown report on stdout (progress on stderr; ``--report PATH`` also writes
it, headed by the command and date) and, with ``--plot PATH``, the
speed–accuracy plot (docs/img/speed_accuracy.png is the docs' figure: only a full run
should write it).  ``--quick``: PETS09-S2L1 only, 100 frames, a few configurations
(smoke check).  Nothing asserts on timings.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

from bench.common import DEFAULT_MODEL, DEFAULT_SOURCE, REPO_ROOT, SHARED  # noqa: E402
from bench.peer import (PEERS, best_scores, peak_rss_mib, percentile, run_peer,  # noqa: E402
                        truncated_gt)
from bench.pipeline_fps import core_count, cpu_model, load_average, versions  # noqa: E402

MOT15 = SHARED / "data" / "mot15"
PROG = "bench.suite"
HEAVY_INPUT_SIZE = 960  # YOLOX-nano's input for the heavy-detector regime (its own: 416)
REALTIME_FPS = 30
#: The peer whose mean FPS (first and last run) is the suite's speed reference.
REFERENCE_PEER = "ByteTrack"


def sequence_paths(name: str) -> tuple[str, str]:
    """``(source, gt)`` for a sequence name (or a MOTChallenge sequence folder)."""
    if name == "PETS09-S2L1":
        return (str(DEFAULT_SOURCE),
                str(MOT15 / "PETS09-S2L1" / "gt" / "gt.txt"))
    folder = Path(name) if Path(name).is_dir() else MOT15 / name
    return str(folder), str(folder / "gt" / "gt.txt")


# ----------------------------------------------------------------------- configurations
def spec(label: str, sequence: str, scheduler: str | None = None, tracker: str = "MEDIANFLOW",
         interval: int | None = None, **extra: Any) -> dict[str, Any]:
    """One configuration to run: a pipeline (``scheduler`` given) or, with ``peer=NAME``
    in ``extra``, a peer pipeline."""
    overrides: dict[str, Any] = {}
    if scheduler is not None:
        overrides = {"Tracker.Scheduler": scheduler, "Tracker.Type": tracker}
        if interval is not None:
            overrides["Tracker.Interval"] = interval
    overrides.update(extra.pop("overrides", {}))
    return {"label": label, "sequence": sequence, "kind": "peer" if scheduler is None
            else "pipeline", "overrides": overrides, **extra}


NO_LOOKAHEAD = {"Tracker.Lookahead": False}
#: The automatic operating point in batch: the input side from a throughput target.
AUTO_TARGET = 50
AUTO = {"Network.InputSize": "auto", "Tracker.TargetFps": AUTO_TARGET}


def peer_configs(sequence: str) -> list[dict[str, Any]]:
    return [spec(f"peer {name}", sequence, peer=name) for name in PEERS]


def main_configs(sequence: str, quick: bool) -> list[dict[str, Any]]:
    if quick:
        return [*peer_configs(sequence),
                spec("every_frame", sequence, "every_frame"),
                spec("interval 4 MOSSE", sequence, "interval", "MOSSE", 4),
                spec("interval 4 MEDIANFLOW", sequence, "interval", "MEDIANFLOW", 4),
                spec("adaptive MEDIANFLOW", sequence, "adaptive")]
    configs = [*peer_configs(sequence), spec("every_frame", sequence, "every_frame")]
    for interval in (2, 4, 8):
        for tracker in ("MOSSE", "MEDIANFLOW", "KCF"):
            configs.append(spec(f"interval {interval} {tracker}", sequence, "interval",
                                tracker, interval))
    configs += [spec("interval 4 NONE (motion only)", sequence, "interval", "NONE", 4),
                spec("interval 4 MOSSE, no look-ahead", sequence, "interval", "MOSSE", 4,
                     overrides=NO_LOOKAHEAD),
                spec("interval 4 MEDIANFLOW, no look-ahead", sequence, "interval",
                     "MEDIANFLOW", 4, overrides=NO_LOOKAHEAD),
                spec("buffer MEDIANFLOW", sequence, "buffer"),
                spec("adaptive MEDIANFLOW", sequence, "adaptive"),
                spec("adaptive MOSSE", sequence, "adaptive", "MOSSE"),
                spec("adaptive KCF", sequence, "adaptive", "KCF"),
                spec("adaptive NONE (motion only)", sequence, "adaptive", "NONE"),
                spec(f"auto: interval 4 MEDIANFLOW, InputSize auto, {AUTO_TARGET} FPS target",
                     sequence, "interval", "MEDIANFLOW", 4, overrides=AUTO),
                spec(f"auto: adaptive MEDIANFLOW, InputSize auto, {AUTO_TARGET} FPS target",
                     sequence, "adaptive", overrides=AUTO),
                spec(f"peer {REFERENCE_PEER} (again)", sequence, peer=REFERENCE_PEER)]
    return configs


def heavy_configs(sequence: str) -> list[dict[str, Any]]:
    # adaptive gets the input rate as its throughput budget (Tracker.TargetFps)
    return [spec(f"heavy {name}", sequence, name, realtime=True,
                 overrides={"Source.Fps": REALTIME_FPS,
                            "Network.InputSize": HEAVY_INPUT_SIZE, **extra})
            for name, extra in (("buffer", {}),
                                ("adaptive", {"Tracker.TargetFps": REALTIME_FPS}))]


def overlap_configs(sequence: str) -> list[dict[str, Any]]:
    """onnxruntime threads and spin-waiting against the other stages, on the two kinds
    of load: the detector back to back (every_frame, on one network thread: the
    default runs one per core) and a detection every 4th frame; then the tracker pool."""
    from objecttracker.pipeline.runner import usable_cores

    cores = usable_cores()
    one = {"Network.Workers": 1}
    threads = [(f"threads {cores}, spin", {**one, "Network.Threads": cores,
                                           "Network.SpinWait": True}),
               (f"threads {cores}, no spin", {**one, "Network.Threads": cores,
                                              "Network.SpinWait": False})]
    if cores > 1:
        threads.append((f"threads {cores - 1}", {**one, "Network.Threads": cores - 1}))
    configs = [spec(f"every_frame, 1 network thread, {name}", sequence, "every_frame",
                    overrides=extra) for name, extra in threads]
    configs += [spec(f"interval 4 MOSSE, {name}", sequence, "interval", "MOSSE", 4,
                     overrides=extra) for name, extra in threads]
    configs += [spec(f"interval 4 MEDIANFLOW, workers {workers}", sequence, "interval",
                     "MEDIANFLOW", 4, overrides={"Tracker.Workers": workers})
                for workers in (1, 2)]
    return configs


# ----------------------------------------------------------------------- one run (child)
class TimedSource:
    """A frame source whose ``read()`` time and count are measured (the decode stage)."""

    def __init__(self, inner) -> None:
        self.inner, self.info = inner, inner.info
        self.frames_read = 0
        self.seconds = 0.0

    def read(self):
        started = time.perf_counter()
        frame = self.inner.read()
        self.seconds += time.perf_counter() - started
        if frame is not None:
            self.frames_read += 1
        return frame

    def close(self) -> None:
        self.inner.close()


def run_pipeline_config(cfg: dict[str, Any], model: str) -> dict[str, Any]:
    from objecttracker.camera.sources import open_source
    from objecttracker.logger.writers import mot_rows
    from objecttracker.pipeline.config import load_config
    from objecttracker.pipeline.runner import Pipeline

    source_path, gt = sequence_paths(cfg["sequence"])
    values: dict[str, Any] = {"Source.Path": source_path, "Network.Model": model,
                              "Logger.Status": False, "GUI.Enabled": False}
    if cfg.get("max_frames"):
        values["Source.MaxFrames"] = cfg["max_frames"]
    values.update(cfg["overrides"])
    config = load_config(None).with_overrides(values, origin=PROG)
    source = TimedSource(open_source(config["Source.Path"], fps=config["Source.Fps"]))
    pipeline = Pipeline(config, realtime=bool(cfg.get("realtime")), source=source)
    latencies: list[float] = []
    delays: list[int] = []
    rows: list[str] = []
    drops: dict[str, int] = {}

    def sink(result) -> None:
        delays.append(source.frames_read - result.index)
        if result.source == "dropped":
            drops[result.drop_reason or "?"] = drops.get(result.drop_reason or "?", 0) + 1
            return
        latencies.append(result.latency_ms)
        rows.append(mot_rows(result))

    from objecttracker.pipeline.watchdog import StageStalled

    try:
        summary = pipeline.run([sink])
    except StageStalled:  # the stuck threads are still there: show where they wait
        import faulthandler

        faulthandler.dump_traceback(sys.stderr, all_threads=True)
        raise
    fps_in = source.info.fps or REALTIME_FPS
    out: dict[str, Any] = {
        "frames": summary["frames_out"], "wall_s": summary["wall_seconds"],
        "fps": summary["fps_pipeline"],
        "decode_ms": 1000 * source.seconds / max(source.frames_read, 1),
        "detect_ms": 1000 / summary["fps_network"] if summary["fps_network"] else 0.0,
        # the tracker stage's busy time per frame it tracked (not the waits)
        "track_ms": 1000 / summary["fps_tracker"] if summary["fps_tracker"] else 0.0,
        "detections_run": summary["detections_run"],
        "latency_p50_ms": percentile(latencies, 50), "latency_p95_ms": percentile(latencies, 95),
        "latency_max_ms": max(latencies) if latencies else float("nan"),
        "delay_max_frames": max(delays) if delays else 0,
        "delay_p95_frames": percentile(delays, 95),
        "delay_max_ms": 1000 * max(delays) / fps_in if delays else 0.0,
        "delay_p95_ms": 1000 * percentile(delays, 95) / fps_in,
        "dropped": summary["frames_dropped"], "drop_reasons": drops,
        "buffer_size": config["Source.BufferSize"], "input_fps": fps_in,
    }
    from objecttracker.evaluation.metrics import clear_metrics

    with tempfile.TemporaryDirectory(prefix="objecttracker-suite-") as folder:
        results = Path(folder) / "results.txt"
        results.write_text("".join(rows), encoding="utf-8")
        metrics = clear_metrics(truncated_gt(gt, cfg.get("max_frames"), folder), results)
    out["mota"], out["idf1"] = metrics["mota"], metrics["idf1"]
    return out


def run_one(cfg: dict[str, Any]) -> dict[str, Any]:
    model = cfg.get("model") or str(DEFAULT_MODEL)
    if cfg["kind"] == "sweep":  # each peer's best score threshold on the sequence
        source, gt = sequence_paths(cfg["sequence"])
        return best_scores(PEERS, source, model, gt, cfg.get("max_frames"))
    if cfg["kind"] == "peer":
        source, gt = sequence_paths(cfg["sequence"])
        out = run_peer(source, model, peer=cfg["peer"], score=cfg["score"], gt=gt,
                       max_frames=cfg.get("max_frames"))
    else:
        out = run_pipeline_config(cfg, model)
    out["peak_rss_mb"] = round(peak_rss_mib(), 1)
    return out


def run_child(cfg: dict[str, Any]) -> dict[str, Any]:
    """``cfg`` in a fresh interpreter (own peak RSS); its JSON result."""
    command = [sys.executable, "-m", PROG, "--one", json.dumps(cfg)]
    done = subprocess.run(command, cwd=REPO_ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{cfg['label']} on {cfg['sequence']} failed "
                           f"(exit {done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------- report
def _f(value: Any, digits: int = 1) -> str:
    try:
        return f"{float(value):.{digits}f}"
    except (TypeError, ValueError):
        return "–"


def strongest_peer(rows: list[dict[str, Any]]) -> dict[str, float]:
    """The best peer run's MOTA and the best peer run's IDF1 (each column's own best)."""
    peers = [r for r in rows if r["kind"] == "peer"]
    return {key: max(r[key] for r in peers) for key in ("mota", "idf1")}


def main_table(rows: list[dict[str, Any]], peer_fps: float) -> str:
    lines = ["| config | FPS | ×peer | decode ms | detect ms | track ms | detections | "
             "latency p50/p95 ms | delay frames p95/max | peak RSS MB | MOTA | IDF1 |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        name = (f"**{r['label']}** (score {r['score']:g})" if r["kind"] == "peer"
                else r["label"])
        lines.append(
            f"| {name} | {_f(r['fps'])} | {_f(r['fps'] / peer_fps, 2)} | {_f(r['decode_ms'])} "
            f"| {_f(r['detect_ms'])} | {_f(r['track_ms'])} | {r['detections_run']} "
            f"| {_f(r['latency_p50_ms'], 0)}/{_f(r['latency_p95_ms'], 0)} "
            f"| {_f(r['delay_p95_frames'], 0)}/{r['delay_max_frames']} "
            f"| {_f(r['peak_rss_mb'], 0)} | {_f(100 * r['mota'])} | {_f(100 * r['idf1'])} |")
    if any(r["kind"] == "peer" for r in rows):
        best = strongest_peer(rows)
        lines.append("| **strongest peer** (best per column) |" + " |" * 9
                     + f" {_f(100 * best['mota'])} | {_f(100 * best['idf1'])} |")
    return "\n".join(lines)


def heavy_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| config | FPS out | detect ms | detections | dropped (why) | "
             "delay p95/max frames | delay p95/max ms | latency p95/max ms | BufferSize | "
             "MOTA | IDF1 |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        why = ", ".join(f"{k} {v}" for k, v in sorted(r["drop_reasons"].items())) or "none"
        lines.append(
            f"| {r['label']} | {_f(r['fps'])} | {_f(r['detect_ms'])} | {r['detections_run']} "
            f"| {r['dropped']} ({why}) | {_f(r['delay_p95_frames'], 0)}/{r['delay_max_frames']} "
            f"| {_f(r['delay_p95_ms'], 0)}/{_f(r['delay_max_ms'], 0)} "
            f"| {_f(r['latency_p95_ms'], 0)}/{_f(r['latency_max_ms'], 0)} | {r['buffer_size']} "
            f"| {_f(100 * r['mota'])} | {_f(100 * r['idf1'])} |")
    return "\n".join(lines)


def goals(by_seq: dict[str, list[dict[str, Any]]], peers: dict[str, float]) -> list[str]:
    out = []
    for seq, rows in by_seq.items():
        peer_fps = peers[seq]
        best = strongest_peer(rows)
        peer_mota, peer_idf1 = best["mota"], best["idf1"]
        get = {r["label"]: r for r in rows}
        for name in ("interval 4 MOSSE", "interval 4 MEDIANFLOW"):
            if name in get:
                r = get[name]
                ok = r["fps"] >= 2.5 * peer_fps and r["mota"] >= peer_mota
                out.append(f"- {seq}, {name} ≥ 2.5× peer FPS at ≥ the strongest peer's MOTA: "
                           f"**{'met' if ok else 'not met'}** ({r['fps'] / peer_fps:.3f}×, "
                           f"MOTA {100 * r['mota']:.1f} vs {100 * peer_mota:.1f})")
        if "every_frame" in get:
            ratio = get["every_frame"]["fps"] / peer_fps
            out.append(f"- {seq}, every_frame ≥ 1.15× peer: **{'met' if ratio >= 1.15 else 'not met'}**"
                       f" ({ratio:.3f}×)")
        for tracker in ("MOSSE", "MEDIANFLOW", "KCF"):
            fixed = [r for r in rows if r["label"] in
                     {f"interval {n} {tracker}" for n in (2, 4, 8)}]
            adaptive = [r for r in rows if r["label"].startswith("adaptive")
                        and tracker in r["label"]]
            if not fixed or not adaptive:
                continue
            beaten = {f["label"] for a in adaptive for f in fixed
                      if a["fps"] > f["fps"] and a["mota"] >= f["mota"]
                      and a["idf1"] >= f["idf1"]}
            best = ", ".join(f"{a['label']} {a['fps']:.1f} FPS / {100 * a['mota']:.1f} / "
                             f"{100 * a['idf1']:.1f}" for a in adaptive)
            out.append(f"- {seq}, adaptive {tracker} faster at ≥ MOTA and IDF1 than interval "
                       f"2, 4 and 8 {tracker}: **{'met' if len(beaten) == len(fixed) else 'not met'}**"
                       f" (beats {len(beaten)} of {len(fixed)}: {', '.join(sorted(beaten)) or '-'};"
                       f" {best})")
        cheap = [r for r in rows if r["label"] in
                 ("adaptive MOSSE", "adaptive NONE (motion only)")]
        if seq == "PETS09-S2L1" and cheap:
            ok = [r["label"] for r in cheap if r["fps"] >= 3 * peer_fps
                  and r["mota"] >= peer_mota and r["idf1"] >= peer_idf1]
            out.append(f"- {seq}, adaptive MOSSE or motion model ≥ 3× peer FPS at ≥ the "
                       "strongest peer's MOTA and "
                       f"IDF1: **{'met' if ok else 'not met'}** ("
                       + "; ".join(f"{r['label']} {r['fps'] / peer_fps:.2f}×, "
                                   f"{100 * r['mota']:.1f} / {100 * r['idf1']:.1f}" for r in cheap)
                       + f"; strongest peer {100 * peer_mota:.1f} / {100 * peer_idf1:.1f})")
    pets = by_seq.get("PETS09-S2L1")
    if pets:
        peak = max(r["peak_rss_mb"] for r in pets)
        out.append(f"- peak RSS ≤ 400 MB on PETS09-S2L1: **{'met' if peak <= 400 else 'not met'}** "
                   f"(largest of any configuration: {peak:.0f} MB)")
    return out


def plot(by_seq: dict[str, list[dict[str, Any]]], peers: dict[str, float], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(by_seq), figsize=(7 * len(by_seq), 5.5), squeeze=False)
    markers = {"MOSSE": "s", "MEDIANFLOW": "o", "KCF": "^", "NONE": "v"}
    for ax, (seq, rows) in zip(axes[0], by_seq.items()):
        for r in rows:
            x, y = r["fps"], 100 * r["mota"]
            if r["kind"] == "peer":
                ax.scatter([x], [y], s=220, marker="*", color="crimson", zorder=5)
                ax.annotate(r["label"], (x, y), textcoords="offset points", xytext=(6, -12),
                            color="crimson", fontsize=8)
                continue
            tracker = next((t for t in markers if t in r["label"]), "NONE")
            color = ("tab:orange" if r["label"].startswith("auto") else
                     "tab:green" if r["label"].startswith("adaptive") else
                     "tab:purple" if r["label"].startswith("buffer") else
                     "black" if r["label"] == "every_frame" else "tab:blue")
            ax.scatter([x], [y], marker=markers[tracker] if r["label"] != "every_frame" else "D",
                       color=color, s=50, zorder=4)
            ax.annotate(r["label"], (x, y), textcoords="offset points", xytext=(5, 4), fontsize=7)
        ax.axvline(peers[seq], color="crimson", lw=0.8, ls="--")
        ax.set_title(f"{seq}: FPS vs MOTA (same run, same detector)")
        ax.set_xlabel("end-to-end FPS")
        ax.set_ylabel("MOTA (%)")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------- driver
def reference_fps(rows: list[dict[str, Any]]) -> float:
    """The speed reference of a sequence: the mean FPS of its :data:`REFERENCE_PEER` runs."""
    fps = [r["fps"] for r in rows if r.get("peer") == REFERENCE_PEER]
    return sum(fps) / len(fps) if fps else float("nan")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"python -m {PROG}",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--sequences", nargs="+", default=["PETS09-S2L1", "TUD-Campus"])
    parser.add_argument("--quick", action="store_true",
                        help="PETS09-S2L1, 100 frames, 5 configurations + short heavy regime")
    parser.add_argument("--max-frames", type=int, default=None)
    parser.add_argument("--no-heavy", action="store_true")
    parser.add_argument("--no-overlap", action="store_true")
    parser.add_argument("--plot", metavar="PATH", help="write the speed-accuracy plot here")
    parser.add_argument("--repeat", type=int, default=1,
                        help="runs per configuration; the one with the median FPS is "
                             "reported (default 1)")
    parser.add_argument("--report", default=None, metavar="PATH",
                        help="also write the Markdown report here, headed by the command "
                             "and date")
    parser.add_argument("--json", default=None, help="also write every raw result here")
    parser.add_argument("--one", metavar="CONFIG_JSON", default=None, help=argparse.SUPPRESS)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.one is not None:
        print(json.dumps(run_one(json.loads(args.one))), flush=True)
        return 0
    if args.repeat < 1:
        print(f"{PROG}: error: --repeat must be at least 1", file=sys.stderr)
        return 2
    sequences = ["PETS09-S2L1"] if args.quick else args.sequences
    max_frames = args.max_frames or (100 if args.quick else None)
    for seq in sequences:
        for path in sequence_paths(seq):
            if not Path(path).exists():
                print(f"{PROG}: error: not found: {path} (scripts/setup.sh; ../shared holds "
                      "the MOT15 sequences)", file=sys.stderr)
                return 2
    started, load_before = time.monotonic(), load_average()
    loads: list[float] = []
    plan: list[tuple[str, dict[str, Any]]] = []
    for seq in sequences:
        print(f"{PROG}: {seq}: picking each peer's score threshold", file=sys.stderr, flush=True)
        # In a child too: Linux keeps a process's peak RSS across fork and exec, so a
        # parent that had loaded the detector would raise every child's figure.
        best = run_child({"label": "score thresholds", "sequence": seq, "kind": "sweep",
                          "max_frames": max_frames})
        for cfg in main_configs(seq, args.quick):
            if cfg["kind"] == "peer":
                cfg["score"] = best[cfg["peer"]]["score"]
            plan.append(("main", cfg))
    if not args.no_heavy:
        plan += [("heavy", c) for c in heavy_configs(sequences[0])]
    if not args.no_overlap and not args.quick:
        plan += [("overlap", c) for c in overlap_configs(sequences[0])]
    results: list[tuple[str, dict[str, Any]]] = []
    failed: list[str] = []
    for number, (group, cfg) in enumerate(plan, 1):
        if max_frames:
            cfg["max_frames"] = max_frames
        t0 = time.monotonic()
        try:
            runs = sorted((run_child(cfg) for _ in range(args.repeat)), key=lambda r: r["fps"])
            out = {**cfg, **runs[len(runs) // 2], "fps_runs": [r["fps"] for r in runs]}
        except RuntimeError as exc:  # one failed configuration does not sink the suite
            reason = [line for line in str(exc).splitlines() if line.strip()][-1]
            failed.append(f"{cfg['sequence']} {cfg['label']}: {reason}")
            print(f"{PROG}: [{number}/{len(plan)}] FAILED {exc}", file=sys.stderr, flush=True)
            continue
        loads.append(os.getloadavg()[0])
        results.append((group, out))
        if args.json:  # written as it goes, so a cut-off run keeps what it measured
            Path(args.json).write_text(json.dumps([r for _, r in results], indent=1),
                                       encoding="utf-8")
        print(f"{PROG}: [{number}/{len(plan)}] {cfg['sequence']} {cfg['label']}: "
              f"{out['fps']:.1f} FPS, MOTA {100 * out['mota']:.1f}, "
              f"{out['peak_rss_mb']:.0f} MB, {time.monotonic() - t0:.0f} s",
              file=sys.stderr, flush=True)
    by_seq: dict[str, list[dict[str, Any]]] = {}
    for group, r in results:
        if group == "main":
            by_seq.setdefault(r["sequence"], []).append(r)
    peers = {seq: reference_fps(rows) for seq, rows in by_seq.items()}
    lib = versions()
    try:
        from importlib.metadata import version

        import trackers  # noqa: F401
        lib["trackers"], lib["supervision"] = version("trackers"), version("supervision")
    except Exception:  # noqa: BLE001 - the report only
        pass
    lines = [
        f"- machine: {cpu_model()}, {core_count()} cores, {platform.system()} {platform.release()}",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in lib.items()),
        f"- frames: {max_frames or 'all'} per sequence; each configuration in its own process, "
        + ("one run each" if args.repeat == 1 else
           f"{args.repeat} runs each, the one with the median FPS reported")
        + f"; {time.monotonic() - started:.0f} s in all",
        f"- load average (1 min): {load_before} before, {min(loads):.1f}–{max(loads):.1f} during, "
        f"{load_average()} after (on {os.cpu_count()} cores; other processes count too)", ""]
    for seq, rows in by_seq.items():
        runs = sum(1 for r in rows if r.get("peer") == REFERENCE_PEER)
        lines += [f"### {seq} (×peer: against peer {REFERENCE_PEER}, mean of {runs} "
                  f"run{'s' if runs != 1 else ''}, "
                  f"{peers[seq]:.1f} FPS)", "", main_table(rows, peers[seq]), ""]
    heavy = [r for g, r in results if g == "heavy"]
    if heavy:
        lines += [f"### Heavy-detector regime ({heavy[0]['sequence']}, --realtime at "
                  f"{REALTIME_FPS} FPS input, YOLOX-nano at input {HEAVY_INPUT_SIZE})",
                  "", heavy_table(heavy), ""]
    overlap = [r for g, r in results if g == "overlap"]
    if overlap:
        peer_fps = peers[overlap[0]["sequence"]]
        lines += [f"### Overlap ({overlap[0]['sequence']}; the defaults, Network.Threads 0 and "
                  "SpinWait auto, are every core with spin for every_frame, one core fewer "
                  "otherwise)", "",
                  main_table(overlap, peer_fps), ""]
    if failed:
        lines += ["### Failed configurations (not in the tables)", ""] + \
            [f"- {line}" for line in failed] + [""]
    lines += ["### Goals", ""] + goals(by_seq, peers)
    report = "\n".join(lines)
    print(report, flush=True)
    if args.report:
        from objecttracker.logger.writers import write_report

        write_report(args.report, "Benchmark suite", PROG, argv, report)
    if args.plot:
        plot(by_seq, peers, Path(args.plot))
        print(f"{PROG}: plot written to {args.plot}", file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps([r for _, r in results], indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
