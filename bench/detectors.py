"""Detector zoo benchmark: latency and person AP@0.5 per model × variant × backend × input size.

    python -m bench.detectors [--runs 30] [--warmup 5] [--models yolox nanodet fastestdet]
                              [--backends onnxruntime opencv openvino:bf16] [--sizes 320 416 640]
                              [--pets-step 5] [--no-int8] [--threads 0]

For each shared COCO model (``../shared/models``) and, unless ``--no-int8``, its int8
variants made on the fly in a temporary folder with :mod:`objecttracker.network.quantize` (dynamic,
and static QDQ calibrated on 8 evenly spaced TUD-Campus frames), on each backend and
input size the detector accepts:

- **latency**: median wall time of ``detector.detect(frame)`` (preprocess, inference,
  decode, NMS) on TUD-Campus frame 1 (640×480) over ``--runs`` runs after ``--warmup``
  runs, with the p10–p90 spread; every detector stays open and the runs are
  interleaved (one run of each per round), so a busy spell of the machine spreads over
  all rows;
- **person AP@0.5** (VOC all points, :mod:`objecttracker.evaluation.ap`, continuous IoU, NMS 0.45)
  on the 71 TUD-Campus frames, and on PETS09-S2L1 (every ``--pets-step``-th frame of
  the demo video (asset cache) against ``../shared/data/mot15/PETS09-S2L1/gt/gt.txt``)
  when the video is there; twice from one inference pass: over the whole curve
  (scores >= :data:`objecttracker.evaluation.ap.WHOLE_CURVE_FLOOR`, how the shared references were
  made) and at the model's stated deployment threshold (the curve ended there).

The public detections (SORT's Faster R-CNN ``det.txt``, ``detections-file``) are
scored the same way as a reference row. An architecture that is not registered, a
backend a model does not run on, or a size it cannot take is skipped with a note, so
the command works on any state of the zoo. The shared files all declare a fixed
input; other sizes run only because the backends rewrite or reshape it at load time
(YOLOX: 320/416/640; the NanoDet graph hard-codes 320), and a detector that still
runs at its own size is reported once, as such. A row slower than ``--max-ms`` per
frame (OpenCV running dynamic-int8 ``ConvInteger``: 0.1-0.8 s) is timed but not
scored, which keeps the whole run to minutes.

The Markdown report goes to stdout, progress to stderr. Exit status 0, or 2 with one
line when an asset is missing.
"""

from __future__ import annotations

import argparse
import logging
import os
import shlex
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from bench.common import DEFAULT_SOURCE, EXIT_BAD_INPUT, EXIT_OK, SHARED, BenchError

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

MODELS_DIR = SHARED / "models"
TUD = SHARED / "data" / "mot15" / "TUD-Campus"
PETS_GT = SHARED / "data" / "mot15" / "PETS09-S2L1" / "gt" / "gt.txt"
PETS_VIDEO = DEFAULT_SOURCE
PROG = "bench.detectors"
NMS = 0.45
CALIBRATION_IMAGES = 8


@dataclass(frozen=True)
class Model:
    """A shared model, its reference threshold and AP, and the sizes tried by default."""

    arch: str
    file: str
    confidence: float
    reference_ap: float
    sizes: tuple[int, ...]


MODELS: dict[str, Model] = {
    "yolox": Model("yolox", "yolox_nano.onnx", 0.30, 0.748, (320, 416, 640)),
    # The NanoDet file's graph fixes its input size (Reshape constants): 320 only.
    "nanodet": Model("nanodet", "nanodet_m_320.onnx", 0.35, 0.785, (320,)),
    "fastestdet": Model("fastestdet", "fastestdet_352.onnx", 0.50, 0.777, (352,)),
}


@dataclass
class Row:
    model: str
    variant: str
    backend: str
    size: str
    latency: float | None = None
    spread: str = ""
    ap_tud: float | None = None  # at the model's stated threshold
    ap_pets: float | None = None
    curve_tud: float | None = None  # over the whole curve
    curve_pets: float | None = None
    reference: str = ""
    notes: list[str] = field(default_factory=list)
    detector: Any = field(default=None, repr=False)  # open until the latency rounds end
    times: list[float] = field(default_factory=list, repr=False)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=f"python -m {PROG}",
        description="Latency and person AP@0.5 of the detector zoo (float and int8) per "
                    "backend and input size; Markdown on stdout.",
        epilog="Quick look: python -m bench.detectors --runs 5 --models yolox --no-int8")
    parser.add_argument("--runs", type=int, default=30, help="timed runs per row (>= 1)")
    parser.add_argument("--warmup", type=int, default=5, help="untimed runs first")
    parser.add_argument("--models", nargs="+", choices=sorted(MODELS), default=list(MODELS))
    parser.add_argument("--backends", nargs="+", default=["onnxruntime", "opencv"],
                        help="backends to run, a precision after a colon (openvino:bf16; "
                             "default f32)")
    parser.add_argument("--sizes", nargs="+", type=int, default=None,
                        help="input sides to try for every model (default: YOLOX 320 416 "
                             "640, NanoDet 320, FastestDet 352)")
    parser.add_argument("--pets-step", type=int, default=5,
                        help="score every N-th PETS09-S2L1 frame (default 5)")
    parser.add_argument("--no-int8", action="store_true", help="skip the int8 variants")
    parser.add_argument("--threads", type=int, default=0,
                        help="inference threads (0: the backend's default)")
    parser.add_argument("--max-ms", type=float, default=200.0,
                        help="rows slower than this per frame are timed but not scored for "
                             "AP (default 200; 0: score every row)")
    return parser



#: The temporary folder of the int8 files, left out of the notes (set by main).
WORK_DIR: list[str] = []


def _short(exc: BaseException, limit: int = 120) -> str:
    """One line of ``exc``, temporary paths removed, cut at a word near ``limit``."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    for work in WORK_DIR:
        text = text.replace(work + os.sep, "")
    if len(text) > limit:
        text = text[:limit].rsplit(" ", 1)[0] + " …"
    return text


# ----------------------------------------------------------------------- data
def load_data(pets_step: int) -> dict[str, Any]:
    from objecttracker.evaluation.ap import iter_frames, person_boxes

    if not (TUD / "img1").is_dir():
        raise BenchError(f"TUD-Campus frames not found: {TUD / 'img1'} (../shared holds them)")
    data: dict[str, Any] = {}
    tud = list(iter_frames(TUD))
    data["tud"] = (tud, person_boxes(TUD / "gt" / "gt.txt", frames=[f for f, _ in tud]))
    data["frame"] = tud[0][1]
    if PETS_VIDEO.is_file() and PETS_GT.is_file():
        pets = list(iter_frames(PETS_VIDEO, step=pets_step))
        data["pets"] = (pets, person_boxes(PETS_GT, frames=[f for f, _ in pets]))
    return data


# ----------------------------------------------------------------------- measuring
def time_interleaved(rows: list[Row], frame: np.ndarray, runs: int, warmup: int) -> None:
    """Latency of every open detector, measured in rounds (each once per round).

    Interleaving spreads a slow spell of the machine (other processes) over all rows
    instead of spoiling the few that happened to run during it.
    """
    timed = [r for r in rows if r.detector is not None]
    for row in timed:
        for _ in range(warmup):
            row.detector.detect(frame, 1)
    for done in range(runs):
        for row in timed:
            started = time.perf_counter()
            row.detector.detect(frame, 1)
            row.times.append((time.perf_counter() - started) * 1000.0)
        if (done + 1) % 10 == 0:
            _progress(f"latency round {done + 1}/{runs} over {len(timed)} detectors")
    for row in timed:
        row.latency = statistics.median(row.times)
        p10, p90 = np.percentile(row.times, [10, 90])
        row.spread = f"{p10:.1f}–{p90:.1f}"


def person_ap(detector: Any, frames: list, gt: dict,
              threshold: float | None = None) -> tuple[float, float]:
    """``(AP over the whole curve, AP at threshold)`` from one pass of ``detector``,
    which must have been built with a confidence at or below both."""
    from objecttracker.evaluation.ap import above, average_precision, collect_detections

    detections = collect_detections(detector, frames)
    gt = {f: gt.get(f, np.zeros((0, 4))) for f in detections}
    whole = float(average_precision(detections, gt)["ap"])
    if threshold is None:
        return whole, whole
    return whole, float(average_precision(above(detections, threshold), gt)["ap"])


def make_int8(model: Model, path: Path, work: Path) -> dict[str, Path | str]:
    """The int8 variants of ``path``: variant name -> file, or -> the reason it failed."""
    from objecttracker.network.quantize import quantize

    variants: dict[str, Path | str] = {}
    for name, kwargs in (("int8 dynamic", {}),
                         ("int8 static", {"calibration": TUD, "arch": model.arch,
                                          "max_images": CALIBRATION_IMAGES})):
        out = work / f"{path.stem}_{name.split()[1]}.onnx"
        started = time.monotonic()
        try:
            quantize(path, out, **kwargs)
            variants[name] = out
            _progress(f"quantized {path.name} ({name}) in {time.monotonic() - started:.1f} s")
        except Exception as exc:  # noqa: BLE001 - UserError or the quantizer's own: reported
            variants[name] = f"quantization failed: {_short(exc)}"
    return variants


def bench_model(model: Model, args: argparse.Namespace, data: dict[str, Any],
                work: Path) -> list[Row]:
    from objecttracker.evaluation.ap import WHOLE_CURVE_FLOOR
    from objecttracker.network.registry import DetectorSettings, available, create_detector

    rows: list[Row] = []
    path = MODELS_DIR / model.file
    if model.arch not in available():
        return [Row(model.file, "—", "—", "—", notes=[f"architecture '{model.arch}' not "
                                                        "registered: skipped"])]
    if not path.is_file():
        return [Row(model.file, "—", "—", "—", notes=[f"model missing: {path}"])]
    variants: dict[str, Path | str] = {"fp32": path}
    if not args.no_int8:
        variants.update(make_int8(model, path, work))
    sizes = tuple(args.sizes) if args.sizes else model.sizes
    native = declared_side(path)
    for variant, file in variants.items():
        if isinstance(file, str):
            rows.append(Row(model.file, variant, "—", "—", notes=[file]))
            continue
        for spec in args.backends:
            backend, _, precision = spec.partition(":")
            seen: set[int] = set()
            for size in sizes:
                row = Row(model.file, variant, spec, str(size))
                try:
                    detector = create_detector(DetectorSettings.of(file, model.arch,
                                                                   confidence=WHOLE_CURVE_FLOOR,
                                                                   nms=NMS, input_size=size,
                                                                   classes=["person"],
                                                                   dataset="COCO", backend=backend,
                                                                   threads=args.threads,
                                                                   precision=precision or "f32"))
                except Exception as exc:  # noqa: BLE001 - UserError or a backend's own
                    row.notes.append(f"not run: {_short(exc)}")
                    rows.append(row)
                    _progress(f"{model.file} {variant} {backend} {size}: {row.notes[0]}")
                    continue
                try:
                    actual = int(getattr(detector, "input_size", size) or size)
                    if actual in seen:
                        detector.close()
                        continue  # the model ignored the size: already measured
                    seen.add(actual)
                    if actual != size:
                        row.size = str(actual)
                        row.notes.append(f"asked {size}, model runs at {actual} (fixed input)")
                    slow = _first_ms(detector, data["frame"])
                    if args.max_ms and slow > args.max_ms:
                        row.notes.append(f"AP not scored: {slow:.0f} ms per frame > --max-ms "
                                         f"{args.max_ms:g}")
                    else:
                        _score(row, detector, data, model.confidence)
                    detector.confidence = model.confidence  # timed as deployed
                    row.detector = detector  # timed later, interleaved with the others
                    if variant == "fp32" and actual == native:
                        row.reference = f"{model.reference_ap:.3f}"
                except Exception as exc:  # noqa: BLE001 - one row's failure, reported
                    row.notes.append(f"failed: {_short(exc)}")
                    detector.close()
                rows.append(row)
                _progress(_row_text(row))
    return rows


def declared_side(path: Path) -> int | None:
    """The input height the ONNX file declares (``None`` when symbolic)."""
    import onnx

    model = onnx.load(str(path), load_external_data=False)
    initializers = {t.name for t in model.graph.initializer}
    for inp in model.graph.input:
        if inp.name not in initializers:
            dims = inp.type.tensor_type.shape.dim
            return dims[2].dim_value or None if len(dims) == 4 else None
    return None


def _first_ms(detector: Any, frame: np.ndarray) -> float:
    """Milliseconds of a second ``detect`` (the first one warms the backend up)."""
    detector.detect(frame, 1)
    started = time.perf_counter()
    detector.detect(frame, 1)
    return (time.perf_counter() - started) * 1000.0


def _score(row: Row, detector: Any, data: dict[str, Any], threshold: float) -> None:
    row.curve_tud, row.ap_tud = person_ap(detector, *data["tud"], threshold)
    if "pets" in data:
        row.curve_pets, row.ap_pets = person_ap(detector, *data["pets"], threshold)


def bench_public(data: dict[str, Any]) -> list[Row]:
    """SORT's Faster R-CNN public detections (every row, no NMS) scored the same way."""
    import objecttracker.network.detections_file  # noqa: F401 - registers "detections-file"
    from objecttracker.network.registry import DetectorSettings, create_detector

    rows = []
    row = Row("SORT Faster R-CNN det.txt", "public", "detections-file", "—")
    sources = {"tud": TUD / "det" / "det.txt", "pets": PETS_GT.parent.parent / "det" / "det.txt"}
    for key, det_file in sources.items():
        if key not in data or not det_file.is_file():
            continue
        detector = create_detector(DetectorSettings.of(det_file, "detections-file", confidence=0.0,
                                                       nms=1.0, input_size=None,
                                                       classes=["person"], dataset="COCO"))
        frames = [(f, None) for f, _ in data[key][0]]
        value, _ = person_ap(detector, frames, data[key][1])
        if key == "tud":
            row.ap_tud = row.curve_tud = value
        else:
            row.ap_pets = row.curve_pets = value
    row.notes.append("all rows (scores >= 0.5 in the files), no NMS; no inference")
    rows.append(row)
    return rows


# ----------------------------------------------------------------------- report
def _fmt(value: float | None, digits: int = 3) -> str:
    return "—" if value is None or value != value else f"{value:.{digits}f}"


def _row_text(row: Row) -> str:
    return (f"{row.model} {row.variant} {row.backend} {row.size}: "
            f"AP TUD {_fmt(row.curve_tud)} whole curve / {_fmt(row.ap_tud)} at threshold, "
            f"PETS {_fmt(row.curve_pets)} / {_fmt(row.ap_pets)}"
            + (f" ({'; '.join(row.notes)})" if row.notes else ""))


def table(rows: list[Row]) -> str:
    lines = ["| model | variant | backend | input | latency ms (median) | p10–p90 | "
             "AP TUD whole curve | reference | AP TUD at threshold | AP PETS whole curve | "
             "AP PETS at threshold | notes |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r.model} | {r.variant} | {r.backend} | {r.size} | "
                     f"{_fmt(r.latency, 1)} | {r.spread or '—'} | {_fmt(r.curve_tud)} | "
                     f"{r.reference or '—'} | {_fmt(r.ap_tud)} | {_fmt(r.curve_pets)} | "
                     f"{_fmt(r.ap_pets)} | {'; '.join(r.notes)} |")
    return "\n".join(lines)


def report(args: argparse.Namespace, argv: Sequence[str], rows: list[Row],
           data: dict[str, Any], elapsed: float) -> str:
    import platform

    from bench.pipeline_fps import core_count, cpu_model, load_average, versions
    from objecttracker.evaluation.ap import WHOLE_CURVE_FLOOR

    pets = (f"{len(data['pets'][0])} frames of {PETS_VIDEO.name} (every {args.pets_step}th, "
            f"from frame 1) against {PETS_GT.relative_to(SHARED.parent)}"
            if "pets" in data else f"not scored ({PETS_VIDEO} missing)")
    lines = [
        "## Detector benchmark",
        "",
        f"- command: `{shlex.join(['python', '-m', PROG, *argv])}`",
        f"- machine: {cpu_model()}, {core_count()} cores, {platform.system()} "
        f"{platform.release()}; load average (1 min) at the start "
        f"{getattr(args, 'load_before', 'n/a')}, at the end {load_average()} (other "
        "processes count too)",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in versions().items()),
        f"- latency: `detect()` on TUD-Campus frame 1 (640×480), preprocess + inference + "
        f"decode + NMS, {args.runs} runs after {args.warmup} warm-up runs, interleaved "
        f"over all rows (one run of each per round), threads {args.threads or 'default'}; "
        f"rows slower than {args.max_ms:g} ms are not scored for AP",
        "- AP: person AP@0.5, VOC all points, continuous IoU (evaluation/ap.py), NMS "
        f"{NMS}, from one pass per row: *whole curve* = every detection scoring >= "
        f"{WHOLE_CURVE_FLOOR} (how the shared references were made), *at threshold* = "
        "the curve ended at the model's stated threshold (YOLOX 0.3, NanoDet 0.35, "
        f"FastestDet 0.5); TUD-Campus: 71 frames against its gt.txt; PETS09-S2L1: {pets}",
        f"- int8: network.quantize; static calibrated on {CALIBRATION_IMAGES} evenly spaced "
        "TUD-Campus frames (activation ranges only, no labels)",
        f"- {elapsed:.0f} s in all",
        "",
        table(rows),
    ]
    return "\n".join(lines)


def _progress(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.runs < 1 or args.warmup < 0 or args.pets_step < 1:
        print(f"{PROG}: error: --runs and --pets-step must be >= 1, --warmup >= 0",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    logging.getLogger().setLevel(logging.ERROR)  # onnxruntime quantizer advice
    from bench.pipeline_fps import load_average

    args.load_before = load_average()
    started = time.monotonic()
    rows: list[Row] = []
    try:
        data = load_data(args.pets_step)
        with tempfile.TemporaryDirectory(prefix="objecttracker-bench-int8-") as work:
            WORK_DIR.append(work)
            for name in args.models:
                rows.extend(bench_model(MODELS[name], args, data, Path(work)))
            time_interleaved(rows, data["frame"], args.runs, args.warmup)
        rows.extend(bench_public(data))
    except BenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    finally:
        for row in rows:
            if row.detector is not None:
                row.detector.close()
                row.detector = None
    print(report(args, argv, rows, data, time.monotonic() - started), flush=True)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
