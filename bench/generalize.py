"""The validation protocol: a configuration scored by its worst case over sequences and
the variants a new camera would give, against the strongest peer on each.

    python -m bench.generalize [--data ../shared/data/mot15] [--seqs PETS09-S2L1 TUD-Campus]
        [--variants native half-rate half-size first-half second-half shift-1 shift-2 shift-3]
        [--config LABEL=K=V[,K=V...] ...] [--no-defaults] [--no-peers]
        [--results LABEL=DIR ...] [--cache out/generalize] [--jobs N]
        [--report PATH] [--json PATH]

Every sequence is materialised once per variant as a MOTChallenge sequence of its own
in ``CACHE/SEQ_VARIANT/`` (``img1/`` JPEG frames, ``gt/gt.txt`` renumbered and scaled,
``seqinfo.ini``), so any tool can run on it:

* ``native``: every frame as it is;
* ``half-rate``: every 2nd frame (half the frame rate: twice the motion per frame);
* ``half-size``: every frame downscaled 0.5× (smaller people, the same motion in
  box widths);
* ``first-half``, ``second-half``: each half of the sequence on its own (other people,
  other crossings, a fresh start);
* ``shift-1``, ``shift-2``, ``shift-3``: the sequence from its 2nd, 3rd, 4th frame: the
  same video with a schedule's key frames on other frames (with ``native``, every phase
  of interval 4). A camera does not choose which of its frames are detected, and on
  PETS09-S2L1 that choice alone moves the default's IDF1 by over ten points.

The configured detector (``Network.Model`` of the config, YOLOX-nano by default) runs
once over each variant at a low confidence (cached in ``CACHE/SEQ_VARIANT/det/``);
every configuration then replays those detections through the real pipeline
(``Network.Architecture: detections-file``, the model's own thresholds: equivalent to
running the model, see :func:`objecttracker.evaluation.calibrate.replaying`), and is
scored with motmetrics (MOTA, IDF1, ID switches; all GT rows, devkit filtering).  The peers (:data:`bench.peer.PEERS`:
SORT, OC-SORT, ByteTrack from roboflow ``trackers``, every frame) track the same
detections, each at the best of :data:`bench.peer.PEER_SCORES` *on each variant* (an upper bound
for them, a fair target for us); the *strongest peer* of a column is the best of them.

A configuration's score is its **worst** variant, never the mean: the table shows
every configuration × variant as ``MOTA / IDF1`` with each row's worst MOTA and worst
IDF1 in bold, and the goal check compares, variant by variant, each configuration with
the strongest peer.  ``--results LABEL=DIR`` scores existing result files
``DIR/SEQ_VARIANT.txt`` (another tracker, another commit) as one more row.  Progress on
stderr; ``--report PATH`` writes the Markdown headed by the command and date.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

from bench.common import EXIT_BAD_INPUT, EXIT_OK, REPO_ROOT, SHARED, BenchError  # noqa: E402

PROG = "bench.generalize"
DEFAULT_DATA = SHARED / "data" / "mot15"
DEFAULT_SEQS = ("PETS09-S2L1", "TUD-Campus")
DEFAULT_CACHE = REPO_ROOT / "out" / "generalize"
#: The detections every configuration replays are dumped at this confidence (below
#: every threshold a configuration or a peer uses).
DUMP_CONFIDENCE = 0.1
JPEG_QUALITY = 95
#: Configurations scored unless ``--no-defaults``: the shipped default (and without its
#: re-identification) and the schedules whose identity the issues follow.
DEFAULT_CONFIGS: dict[str, dict[str, Any]] = {
    "default (interval 4 MEDIANFLOW)": {},
    "default without re-identification": {"Tracker.ReidSimilarity": 0.0},
    "every frame": {"Tracker.Scheduler": "every_frame"},
    "adaptive MEDIANFLOW": {"Tracker.Scheduler": "adaptive"},
}


@dataclass(frozen=True)
class Variant:
    """A way a new camera could see a sequence: which frames, at what scale."""

    name: str
    step: int = 1  # keep every step-th frame
    scale: float = 1.0  # resize factor of frames and boxes
    part: int | None = None  # 0: the first half of the frames, 1: the second, None: all
    skip: int = 0  # frames left out at the start

    def frames(self, length: int) -> list[int]:
        """The source frame numbers (1-based) this variant keeps, in order."""
        frames = list(range(1 + self.skip, length + 1))
        if self.part is not None:
            middle = length // 2
            frames = frames[:middle] if self.part == 0 else frames[middle:]
        return frames[::self.step]


VARIANTS = {v.name: v for v in (
    Variant("native"), Variant("half-rate", step=2), Variant("half-size", scale=0.5),
    Variant("first-half", part=0), Variant("second-half", part=1),
    *(Variant(f"shift-{k}", skip=k) for k in (1, 2, 3)))}


# ------------------------------------------------------------------------ materialising
def variant_name(sequence: str, variant: str) -> str:
    return f"{sequence}_{variant}"


def materialize(seq: Any, variant: Variant, cache: Path) -> Path:
    """The variant of ``seq`` as a MOTChallenge sequence folder in ``cache`` (made once;
    remade when the stamp of what it was made from differs)."""
    import cv2
    import numpy as np

    from objecttracker.camera.sources import open_source

    folder = cache / variant_name(seq.name, variant.name)
    length = seq.length or _count_frames(seq)
    stamp = json.dumps({"source": str(seq.require_source()), "gt": str(seq.require_gt()),
                        "length": length, "variant": variant.__dict__,
                        "quality": JPEG_QUALITY}, sort_keys=True)
    stamp_file = folder / ".made-from"
    if stamp_file.is_file() and stamp_file.read_text(encoding="utf-8") == stamp:
        return folder
    kept = variant.frames(length)
    renumber = {old: new for new, old in enumerate(kept, start=1)}
    images = folder / "img1"
    images.mkdir(parents=True, exist_ok=True)
    (folder / "gt").mkdir(exist_ok=True)
    stamp_file.unlink(missing_ok=True)
    size = None
    with open_source(str(seq.require_source())) as source:
        index = 0
        while (frame := source.read()) is not None and index < length:
            index += 1
            if index not in renumber:
                continue
            if variant.scale != 1.0:
                frame = cv2.resize(frame, None, fx=variant.scale, fy=variant.scale,
                                   interpolation=cv2.INTER_AREA)
            size = frame.shape[1], frame.shape[0]
            cv2.imwrite(str(images / f"{renumber[index]:06d}.jpg"), frame,
                        [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if size is None:
        raise BenchError(f"{seq.name}: no frames read from {seq.require_source()}")
    rows = []
    for line in seq.require_gt().read_text(encoding="utf-8").splitlines():
        cells = line.strip().split(",")
        if len(cells) < 6 or int(float(cells[0])) not in renumber:
            continue
        box = np.array(cells[2:6], float) * variant.scale
        rows.append(",".join([str(renumber[int(float(cells[0]))]), cells[1]]
                             + [f"{v:.2f}" for v in box] + cells[6:]))
    (folder / "gt" / "gt.txt").write_text("\n".join(rows) + "\n", encoding="utf-8")
    (folder / "seqinfo.ini").write_text(
        f"[Sequence]\nname={folder.name}\nimDir=img1\nframeRate={seq.fps / variant.step:g}\n"
        f"seqLength={len(kept)}\nimWidth={size[0]}\nimHeight={size[1]}\nimExt=.jpg\n",
        encoding="utf-8")
    stamp_file.write_text(stamp, encoding="utf-8")
    return folder


def _count_frames(seq: Any) -> int:
    from objecttracker.camera.sources import open_source

    with open_source(str(seq.require_source())) as source:
        count = 0
        while source.read() is not None:
            count += 1
    return count


def load_variant(folder: Path) -> Any:
    from objecttracker.evaluation.datasets import find_sequences

    return find_sequences(folder)[0]


def detections(folder: Path, config: Any) -> Path:
    """The configured detector's detections on every frame of the variant in ``folder``
    at :data:`DUMP_CONFIDENCE` (MOT ``det.txt`` rows; cached by model and input size)."""
    from objecttracker.evaluation.calibrate import dump_detections
    from objecttracker.network.profiles import file_sha256

    digest = (file_sha256(config["Network.Model"]) or "unreadable")[:12]
    side = config["Network.InputSize"] or "own"
    path = folder / "det" / f"{Path(config['Network.Model']).stem}-{digest}-{side}.txt"
    if not path.is_file():
        path.parent.mkdir(exist_ok=True)
        print(f"{PROG}: detecting on {folder.name}", file=sys.stderr, flush=True)
        partial = path.with_suffix(".partial")
        dump_detections(load_variant(folder), config, DUMP_CONFIDENCE, partial)
        partial.replace(path)
    return path


# ----------------------------------------------------------------------------- running
def replay_config(config: Any, overrides: dict[str, Any], dets: Path) -> Any:
    """``config`` with ``overrides``, its detector replaced by the dumped detections at
    the model's own thresholds (``auto`` resolved from its profile):
    :func:`objecttracker.evaluation.calibrate.replaying`."""
    from objecttracker.evaluation.calibrate import replaying
    from objecttracker.pipeline.config import score_thresholds

    configured = config.with_overrides(overrides, origin=PROG)
    return replaying(configured, dets, *score_thresholds(configured), origin=PROG)


def score(gt: Path, results: Path) -> dict[str, float]:
    """MOTA and IDF1 (%), ID switches of a result file."""
    from objecttracker.evaluation.metrics import clear_metrics

    metrics = clear_metrics(gt, results)
    return {"mota": 100.0 * metrics["mota"], "idf1": 100.0 * metrics["idf1"],
            "idsw": metrics["num_switches"]}


def run_pipeline(folder: Path, config: Any, overrides: dict[str, Any], dets: Path,
                 results: Path | None = None) -> dict[str, float]:
    """One configuration over one variant; its scores (and its result file)."""
    from objecttracker.evaluation.mot import run_sequence

    seq = load_variant(folder)
    with tempfile.TemporaryDirectory(prefix="objecttracker-generalize-") as scratch:
        path = results or Path(scratch) / "results.txt"
        run_sequence(seq, replay_config(config, overrides, dets), progress=False,
                     results_path=path)
        return score(seq.require_gt(), path)


def run_peers(folder: Path, dets: Path) -> dict[str, dict[str, float]]:
    """Every peer at its best score of :data:`bench.peer.PEER_SCORES` on one variant
    (:func:`bench.peer.best_score`), in this report's units (%)."""
    from bench.peer import PEERS, best_score
    from objecttracker.network.detections_file import read_mot_detections

    seq = load_variant(folder)
    table = read_mot_detections(dets)
    frames = {f: table[table[:, 0] == f][:, 2:7] for f in range(1, (seq.length or 0) + 1)}
    best = {name: best_score(name, seq.fps, frames, seq.require_gt()) for name in PEERS}
    return {name: {"mota": 100.0 * b["mota"], "idf1": 100.0 * b["idf1"], "idsw": b["idsw"],
                   "score": b["score"]} for name, b in best.items()}


def _job(job: tuple[str, str, Path, dict[str, Any], Path | None]) -> tuple[str, str, Any]:
    """One unit of work in a worker process: a configuration (or the peers) on a variant."""
    from objecttracker.pipeline.config import load_config

    label, kind, folder, payload, config_path = job
    config = load_config(config_path)
    dets = detections(folder, config)
    if kind == "peers":
        return label, folder.name, run_peers(folder, dets)
    return label, folder.name, run_pipeline(folder, config, payload, dets)


# ----------------------------------------------------------------------------- reporting
def worst(cells: dict[str, dict[str, float]], key: str) -> tuple[str, float]:
    """The variant with the lowest ``key`` and that value."""
    name = min(cells, key=lambda v: cells[v][key])
    return name, cells[name][key]


def strongest_peer(peers: dict[str, dict[str, dict[str, float]]]) -> dict[str, dict[str, Any]]:
    """Per variant, the best peer's MOTA and the best peer's IDF1 (each column's
    strongest, possibly two different peers)."""
    out = {}
    for variant, by_peer in peers.items():
        mota = max(by_peer, key=lambda p: by_peer[p]["mota"])
        idf1 = max(by_peer, key=lambda p: by_peer[p]["idf1"])
        out[variant] = {"mota": by_peer[mota]["mota"], "idf1": by_peer[idf1]["idf1"],
                        "mota_by": mota, "idf1_by": idf1}
    return out


def table(rows: dict[str, dict[str, dict[str, float]]], variants: list[str]) -> str:
    """Markdown: a row per configuration, ``MOTA / IDF1`` per variant, the row's worst
    MOTA and worst IDF1 in bold and in the last column."""
    from objecttracker.evaluation.mot import markdown

    header = ["configuration"] + variants + ["worst MOTA / IDF1"]
    body = []
    for label, cells in rows.items():
        present = {v: cells[v] for v in variants if v in cells}
        if not present:
            continue
        low_mota, low_idf1 = worst(present, "mota"), worst(present, "idf1")
        line = [label]
        for variant in variants:
            if variant not in present:
                line.append("—")
                continue
            mota, idf1 = (f"{present[variant][k]:.1f}" for k in ("mota", "idf1"))
            mota = f"**{mota}**" if variant == low_mota[0] else mota
            idf1 = f"**{idf1}**" if variant == low_idf1[0] else idf1
            line.append(f"{mota} / {idf1}")
        line.append(f"{low_mota[1]:.1f} / {low_idf1[1]:.1f}")
        body.append(line)
    return markdown(header, body)


def goal_check(rows: dict[str, dict[str, dict[str, float]]],
               peer: dict[str, dict[str, Any]], variants: list[str]) -> str:
    """Markdown: per configuration, the variants where it trails the strongest peer."""
    from objecttracker.evaluation.mot import markdown

    body = []
    for label, cells in rows.items():
        behind = []
        for variant in variants:
            if variant not in cells or variant not in peer:
                continue
            for key, name in (("mota", "MOTA"), ("idf1", "IDF1")):
                gap = cells[variant][key] - peer[variant][key]
                if gap < 0:
                    behind.append(f"{variant} {name} {gap:+.1f}")
        body.append([label, "none" if not behind else ", ".join(behind)])
    return markdown(["configuration", "variants behind the strongest peer"], body, "ll")


def parse_config(item: str) -> tuple[str, dict[str, Any]]:
    """``LABEL=K=V[,K=V...]`` → ``(LABEL, overrides)``."""
    from objecttracker.pipeline.config import parse_override

    label, sep, rest = item.partition("=")
    if not sep or not label.strip():
        raise BenchError(f"--config: expected LABEL=Section.Key=value[,...], got {item!r}")
    pairs = [p for p in rest.split(",") if p.strip()]
    try:
        return label.strip(), dict(parse_override(p) for p in pairs)
    except Exception as exc:  # noqa: BLE001 - a malformed override is bad input
        raise BenchError(f"--config {item!r}: {exc}") from None


def parse_results(item: str) -> tuple[str, Path]:
    label, sep, path = item.partition("=")
    if not sep or not label.strip() or not Path(path).is_dir():
        raise BenchError(f"--results: expected LABEL=DIR with DIR a folder, got {item!r}")
    return label.strip(), Path(path)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"python -m {PROG}",
                                     description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--seqs", nargs="+", default=list(DEFAULT_SEQS))
    parser.add_argument("--video-dir", default="asset:",
                        help="where sequences without img1/ find their video")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS),
                        choices=list(VARIANTS))
    parser.add_argument("--config", action="append", default=[], metavar="LABEL=K=V,...",
                        help="a configuration to score (repeatable)")
    parser.add_argument("--base", type=Path, default=None,
                        help="the configuration file every row starts from "
                             "(default: objecttracker.yml)")
    parser.add_argument("--no-defaults", action="store_true",
                        help=f"skip the built-in rows ({', '.join(DEFAULT_CONFIGS)})")
    parser.add_argument("--no-peers", action="store_true")
    parser.add_argument("--results", action="append", default=[], metavar="LABEL=DIR",
                        help="score DIR/SEQ_VARIANT.txt as one more row (repeatable)")
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--report", type=Path, help="write the Markdown report here")
    parser.add_argument("--json", type=Path, help="write every score here")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return _main(args, list(sys.argv[1:] if argv is None else argv))
    except BenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _main(args: argparse.Namespace, argv: list[str]) -> int:
    from objecttracker.core.errors import UserError
    from objecttracker.evaluation.datasets import find_sequences
    from objecttracker.pipeline.config import load_config

    configs = {} if args.no_defaults else dict(DEFAULT_CONFIGS)
    configs.update(parse_config(item) for item in args.config)
    existing = dict(parse_results(item) for item in args.results)
    try:
        base = load_config(args.base)
        sequences = find_sequences(args.data, args.seqs, video_dir=args.video_dir)
        folders = [materialize(seq, VARIANTS[v], args.cache)
                   for seq in sequences for v in args.variants]
        for folder in folders:  # dumped here, once, before the workers need them
            detections(folder, base)
    except UserError as exc:
        raise BenchError(str(exc)) from None
    jobs = [(label, "pipeline", folder, overrides, args.base)
            for label, overrides in configs.items() for folder in folders]
    if not args.no_peers:
        jobs += [("peers", "peers", folder, {}, args.base) for folder in folders]
    rows: dict[str, dict[str, dict[str, float]]] = {label: {} for label in configs}
    peers: dict[str, dict[str, dict[str, float]]] = {}
    for number, (label, variant, cells) in enumerate(_run(jobs, args.jobs), start=1):
        print(f"{PROG}: {number}/{len(jobs)} {label} on {variant}", file=sys.stderr,
              flush=True)
        (peers if label == "peers" else rows[label])[variant] = cells
    for label, directory in existing.items():
        rows[label] = {}
        for folder in folders:
            results = directory / f"{folder.name}.txt"
            if results.is_file():
                rows[label][folder.name] = score(folder / "gt" / "gt.txt", results)
    names = [f.name for f in folders]
    text = _report(rows, peers, names, sequences)
    print(text)
    stamp = f"`python -m {PROG} {' '.join(shlex.quote(a) for a in argv)}`"
    if args.report:
        from objecttracker.logger.writers import write_report

        write_report(args.report, "Validation protocol", PROG, argv, text)
    if args.json:
        args.json.write_text(json.dumps({"command": stamp, "rows": rows, "peers": peers},
                                        indent=1) + "\n", encoding="utf-8")
    return EXIT_OK


def _run(jobs: list[Any], workers: int) -> Iterable[tuple[str, str, Any]]:
    if workers <= 1:
        yield from map(_job, jobs)
        return
    with ProcessPoolExecutor(workers) as pool:
        yield from pool.map(_job, jobs)


def _report(rows: dict[str, dict[str, dict[str, float]]],
            peers: dict[str, dict[str, dict[str, float]]], names: list[str],
            sequences: list[Any]) -> str:
    """The Markdown report: per sequence the configurations' rows (``rows``) and the
    peers' (``peers``: variant -> peer -> scores), the worst cases, the goal check."""
    shown = dict(rows)
    for peer in sorted({p for by_peer in peers.values() for p in by_peer}):
        shown[f"peer {peer} (best score per variant)"] = {
            v: by_peer[peer] for v, by_peer in peers.items() if peer in by_peer}
    strongest = strongest_peer(peers)
    if strongest:
        shown["strongest peer (best per column)"] = strongest
    parts = []
    for seq in sequences:
        columns = [n for n in names if n.startswith(f"{seq.name}_")]
        short = {n: n[len(seq.name) + 1:] for n in columns}
        renamed = {label: {short[v]: c for v, c in cells.items() if v in short}
                   for label, cells in shown.items()}
        parts.append(f"## {seq.name}\n\nMOTA / IDF1 (%) per variant; bold: the row's "
                     f"worst.\n\n" + table(renamed, list(short.values())))
    parts.append("## Worst case over every sequence and variant\n\n" + _overall(shown, names))
    if strongest:
        parts.append("## Against the strongest peer\n\n" + goal_check(rows, strongest, names))
        parts.append("Peers' score thresholds per variant: " + "; ".join(
            f"{v}: " + ", ".join(f"{p} {c['score']:g}" for p, c in sorted(by_peer.items()))
            for v, by_peer in peers.items()))
    return "\n\n".join(parts)


def _overall(rows: dict[str, dict[str, dict[str, float]]], names: list[str]) -> str:
    from objecttracker.evaluation.mot import markdown

    body = []
    for label, cells in rows.items():
        present = {v: cells[v] for v in names if v in cells}
        if not present:
            continue
        (mv, mota), (iv, idf1) = worst(present, "mota"), worst(present, "idf1")
        body.append([label, f"{mota:.1f}", mv, f"{idf1:.1f}", iv])
    return markdown(["configuration", "worst MOTA", "on", "worst IDF1", "on"], body, "lrlrl")


if __name__ == "__main__":
    sys.exit(main())
