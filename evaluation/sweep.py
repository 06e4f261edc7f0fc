"""Parameter sweeps: a grid of configurations × sequences, run in parallel, ranked.

    python -m objecttracker.evaluation.sweep SWEEP.yml [--workers N] [--ray auto|local|ADDRESS]
        [--metric mota] [--threads T] [--output DIR]

A sweep file (paths in it are relative to the file; examples in ``evaluation/sweeps/``)::

    data: ../../../shared/data/mot15   # dataset folder, as evaluation.mot --data
    seqs: [TUD-Campus]                 # optional: only these sequences
    video_dir: "asset:"                # optional, as --video-dir (asset: = the asset cache)
    config: ../../objecttracker.yml    # optional base configuration
    metric: mota                       # optional ranking metric (default mota)
    set:                               # optional: fixed overrides for every run
      Tracker.Scheduler: interval
    grid:                              # every combination of these values
      Tracker.Type: [MEDIANFLOW, KCF, MOSSE, NONE]
      Tracker.Interval: [2, 4]
      Network:                         # a list of mappings: keys that change together
        - {name: yolox, Network.Architecture: yolox, Network.Model: "asset:yolox_nano.onnx"}
        - {name: nanodet, Network.Architecture: nanodet,
           Network.Model: ../../../shared/models/nanodet_m_320.onnx}

Every (configuration, sequence) pair is one job: the pipeline runs headless over the
sequence (:func:`objecttracker.evaluation.mot.run_sequence`) and is scored there; the jobs run on a
local process pool (``--workers``, default: the number of cores) or on a Ray cluster
(``--ray auto`` joins a running cluster, ``--ray local`` starts a private one, else an
address such as ``ray://head:10001``; Ray is an optional extra). Every job's detector
gets ``--threads`` inference threads (default: cores / workers on the pool, 1 on Ray)
unless the sweep sets ``Network.Threads`` itself.

The configurations are printed ranked by ``--metric`` (any flat name of
:mod:`objecttracker.evaluation.metrics`, or a speed such as ``fps_pipeline``), best first, with their
speed over all sequences; ties keep the grid's order. With the ``interval`` or
``every_frame`` scheduler a batch run is deterministic, so the ranking by an accuracy
metric is the same on the pool and on Ray; speeds vary with the machine's load.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import yaml

from objecttracker.core.errors import UserError
from objecttracker.evaluation.datasets import Sequence, find_sequences
from objecttracker.evaluation.metrics import (LOWER_IS_BETTER, METRIC_NAMES, SequenceScore, combine,
                                              combine_speed)
from objecttracker.evaluation.mot import (DEFAULT_CONFIG, evaluate_sequence, jsonable, markdown,
                                          run_sequence, write_csv)
from objecttracker.logger.progress import ProgressBar
from objecttracker.pipeline.config import KEYS, load_config, load_yaml, resolve_path
from objecttracker.pipeline.executor import run_jobs

SPEED_KEYS = ("fps_pipeline", "fps_network", "fps_tracker")
SHOWN = [("MOTA", "mota"), ("IDF1", "idf1"), ("HOTA", "hota"), ("AP", "ap"),
         ("IDs", "ids")]


@dataclass
class SweepSpec:
    """A parsed sweep file."""

    path: Path
    data: Path
    seqs: list[str] | None = None
    video_dir: Path | None = None
    sources: dict[str, Path] = field(default_factory=dict)
    benchmark: str | None = None
    config: Path | None = None
    fixed: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    metric: str = "mota"


@dataclass
class Configuration:
    """One point of the grid: its label (per grid key) and its overrides."""

    index: int
    labels: dict[str, str]
    overrides: dict[str, Any]


@dataclass
class Job:
    config_index: int
    overrides: dict[str, Any]
    base_config: str
    sequence: Sequence


@dataclass
class JobResult:
    config_index: int
    sequence: str
    score: SequenceScore
    speed: dict[str, float]
    latencies_ms: list[float]
    seconds: float
    host: str = ""


# --------------------------------------------------------------------------- the file

def _resolve(name: str, value: Any, base: Path) -> Any:
    key = KEYS.get(name)
    if key is not None and key.path and isinstance(value, str) and value:
        return resolve_path(value, base)
    return value


def _path(value: Any, base: Path, what: str) -> Path | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise UserError(f"{what} must be a path, got {value!r}")
    return Path(resolve_path(value, base))


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep file (keys, grid values, paths relative to the file)."""
    path = Path(path)
    try:  # read as a config is: depth, aliases and duplicate keys checked first
        tree = load_yaml(path.read_text(encoding="utf-8"), str(path))
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read sweep file {path}: "
                        f"{getattr(exc, 'strerror', None) or exc}") from None
    except yaml.YAMLError as exc:
        raise UserError(f"{path}: YAML syntax error: {exc}") from None
    if not isinstance(tree, dict):
        raise UserError(f"{path}: expected a mapping (data, grid, ...)")
    allowed = {"data", "seqs", "video_dir", "sources", "benchmark", "config", "set", "grid",
               "metric"}
    unknown = sorted(set(tree) - allowed)
    if unknown:
        raise UserError(f"{path}: unknown key(s) {', '.join(unknown)} "
                        f"(allowed: {', '.join(sorted(allowed))})")
    base = path.resolve().parent
    if "data" not in tree:
        raise UserError(f"{path}: 'data' (the dataset folder) is required")
    fixed = tree.get("set") or {}
    grid = tree.get("grid") or {}
    if not isinstance(fixed, dict) or not isinstance(grid, dict):
        raise UserError(f"{path}: 'set' and 'grid' must be mappings")
    for name, values in grid.items():
        if not isinstance(values, list) or not values:
            raise UserError(f"{path}: grid '{name}' must be a non-empty list")
    seqs = tree.get("seqs")
    if seqs is not None and (not isinstance(seqs, list) or not seqs):
        raise UserError(f"{path}: 'seqs' must be a non-empty list of sequence names")
    spec = SweepSpec(
        path=path, data=_path(tree["data"], base, "data"),
        seqs=[str(s) for s in seqs] if seqs else None,
        video_dir=_path(tree.get("video_dir"), base, "video_dir"),
        sources={str(k): _path(v, base, f"sources.{k}")
                 for k, v in (tree.get("sources") or {}).items()},
        benchmark=tree.get("benchmark"),
        config=_path(tree.get("config"), base, "config"),
        fixed={name: _resolve(name, value, base) for name, value in fixed.items()},
        grid={name: [_resolve_item(name, v, base) for v in values]
              for name, values in grid.items()},
        metric=str(tree.get("metric", "mota")))
    return spec


def _resolve_item(name: str, value: Any, base: Path) -> Any:
    if isinstance(value, dict):
        return {k: (v if k == "name" else _resolve(k, v, base)) for k, v in value.items()}
    return _resolve(name, value, base)


def _label(value: Any) -> str:
    if isinstance(value, dict):
        if "name" in value:
            return str(value["name"])
        return ",".join(f"{k.split('.')[-1]}={v}" for k, v in value.items())
    return str(value)


def configurations(spec: SweepSpec) -> list[Configuration]:
    """The grid's points in order (first key varies slowest), each validated."""
    names = list(spec.grid)
    base = load_config(spec.config or DEFAULT_CONFIG)
    out = []
    for index, combo in enumerate(itertools.product(*(spec.grid[n] for n in names))):
        overrides = dict(spec.fixed)
        labels = {}
        for name, value in zip(names, combo):
            labels[name] = _label(value)
            if isinstance(value, dict):
                overrides.update({k: v for k, v in value.items() if k != "name"})
            else:
                overrides[name] = value
        base.with_overrides(overrides, origin=f"{spec.path} configuration {index + 1}")
        out.append(Configuration(index, labels, overrides))
    return out


# --------------------------------------------------------------------------- running

def run_job(job: Job) -> JobResult:
    """One configuration over one sequence (runs in a pool or Ray worker)."""
    import socket

    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    started = time.monotonic()
    config = load_config(job.base_config).with_overrides(job.overrides)
    run = run_sequence(job.sequence, config, progress=False)
    score = evaluate_sequence(job.sequence, run.results,
                              run.frames if config.settings.source.max_frames else None)
    return JobResult(job.config_index, job.sequence.name, score, run.speed, run.latencies_ms,
                     time.monotonic() - started, socket.gethostname())


def run_all(jobs: list[Job], *, workers: int, ray: str | None, threads: int,
            progress: bool = True) -> list[JobResult]:
    """Every job on the pool or on Ray (:func:`objecttracker.pipeline.executor.run_jobs`), with a bar."""
    bar = ProgressBar(len(jobs), enabled=progress, desc="sweep", unit="run")
    try:
        results = []
        for result in run_jobs(run_job, jobs, workers=workers, ray=ray, threads=threads):
            results.append(result)
            bar.update()
        return results
    finally:
        bar.close()


# --------------------------------------------------------------------------- ranking

def metric_value(row: dict[str, float], metric: str) -> float:
    value = row.get(metric, float("nan"))
    return float(value) if value is not None else float("nan")


def rank(configs: list[Configuration], results: Iterable[JobResult],
         metric: str) -> list[dict[str, Any]]:
    """One row per configuration (metrics over all its sequences, pooled speed), best first."""
    by_config: dict[int, list[JobResult]] = {c.index: [] for c in configs}
    for result in results:
        by_config[result.config_index].append(result)
    rows = []
    for config in configs:
        runs = sorted(by_config[config.index], key=lambda r: r.sequence)
        metrics = combine([r.score for r in runs])
        speeds = combine_speed([r.speed for r in runs], [x for r in runs for x in r.latencies_ms])
        rows.append({"config": config.index + 1, "labels": config.labels,
                     "overrides": config.overrides, "sequences": [r.sequence for r in runs],
                     "metrics": {**metrics, **speeds},
                     "per_sequence": {r.sequence: {**r.score.metrics, **r.speed} for r in runs}})
    sign = 1.0 if metric in LOWER_IS_BETTER else -1.0

    def key(row: dict[str, Any]) -> tuple[int, float, int]:
        value = metric_value(row["metrics"], metric)
        return (0, sign * value, row["config"]) if math.isfinite(value) \
            else (1, 0.0, row["config"])

    ranked = sorted(rows, key=key)
    for position, row in enumerate(ranked, start=1):
        row["rank"] = position
    return ranked


def ranking_table(ranked: list[dict[str, Any]], metric: str) -> tuple[list[str], list[list[str]]]:
    names = list(ranked[0]["labels"]) if ranked else []
    shown = [(t, k) for t, k in SHOWN if k != metric]
    header = ["rank", "#"] + [n.split(".")[-1] if n.count(".") else n for n in names] \
        + [f"**{metric}**"] + [t for t, _ in shown] + ["FPS pipeline", "FPS net", "FPS tracker"]
    body = []
    for row in ranked:
        m = row["metrics"]
        line = [str(row["rank"]), str(row["config"])] + [row["labels"][n] for n in names]
        line.append(_fmt(metric, metric_value(m, metric)))
        line += [_fmt(k, metric_value(m, k)) for _, k in shown]
        line += [_fmt(k, metric_value(m, k)) for k in SPEED_KEYS]
        body.append(line)
    return header, body


def _fmt(key: str, value: float) -> str:
    if not math.isfinite(value):
        return "—"
    if key.startswith("fps") or key.startswith("latency"):
        return f"{value:.1f}"
    if key in {"mt", "pt", "ml", "fp", "fn", "ids", "fm", "det_tp", "det_fp", "det_gt",
               "frames_dropped", "gt_ids", "gt_boxes"}:
        return f"{value:.0f}"
    return f"{100 * value:.1f}"


# --------------------------------------------------------------------------- driver

@dataclass
class SweepOutcome:
    spec: SweepSpec
    configs: list[Configuration]
    ranked: list[dict[str, Any]]
    seconds: float
    backend: str


def run_sweep(spec: SweepSpec, *, workers: int | None = None, ray: str | None = None,
              metric: str | None = None, threads: int | None = None,
              progress: bool = True,
              runner: Callable[[list[Job]], list[JobResult]] | None = None) -> SweepOutcome:
    """Run every job of ``spec`` and rank the configurations.

    ``ray`` is ``None`` for the process pool, else ``auto``/``local``/an address; an
    already initialised Ray (``ray.init(...)`` by the caller) is used as it is.
    """
    metric = metric or spec.metric
    if metric not in METRIC_NAMES:
        raise UserError(f"unknown metric {metric!r} (one of {', '.join(sorted(METRIC_NAMES))})")
    sequences = find_sequences(spec.data, spec.seqs, video_dir=spec.video_dir,
                               sources=spec.sources, benchmark=spec.benchmark)
    for seq in sequences:
        seq.require_source()
        seq.require_gt()
    configs = configurations(spec)
    cores = os.cpu_count() or 1
    use_ray = ray is not None
    if runner is None and not use_ray:
        try:
            import ray as ray_module  # noqa: F401 - only to see a caller's initialised Ray
            use_ray = ray_module.is_initialized()
        except ImportError:
            pass
    workers = max(1, workers or cores)
    if threads is None:
        threads = 1 if use_ray else max(1, cores // workers)
    jobs = []
    for config in configs:
        overrides = dict(config.overrides)
        overrides.setdefault("Network.Threads", threads)
        for seq in sequences:
            jobs.append(Job(config.index, overrides, str(spec.config or DEFAULT_CONFIG), seq))
    started = time.monotonic()
    if runner is not None:
        results, backend = runner(jobs), "custom"
    else:
        results = run_all(jobs, workers=workers, ray=ray if use_ray else None,
                          threads=threads, progress=progress)
        used = min(workers, len(jobs))
        backend = f"ray ({ray or 'initialised'})" if use_ray else \
            f"process pool ({used} worker{'s' if used > 1 else ''})"
    ranked = rank(configs, results, metric)
    return SweepOutcome(spec, configs, ranked, time.monotonic() - started, backend)


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    parser = argparse.ArgumentParser(prog="python -m objecttracker.evaluation.sweep",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", help="sweep file (YAML; see evaluation/sweeps/)")
    parser.add_argument("--workers", type=int, help="pool processes (default: cores)")
    parser.add_argument("--ray", metavar="auto|local|ADDRESS",
                        help="run on Ray instead of the pool")
    parser.add_argument("--metric", help="ranking metric (default: the file's, else mota)")
    parser.add_argument("--threads", type=int, help="Network.Threads of every job")
    parser.add_argument("--output", metavar="DIR", help="also write sweep.csv and sweep.json")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--report", metavar="PATH",
                        help="also write the ranking as Markdown, headed by the command and "
                             "date")
    args = parser.parse_args(argv)
    try:
        if args.workers is not None and args.workers < 1:
            raise UserError("--workers must be >= 1")
        if args.threads is not None and args.threads < 1:
            raise UserError("--threads must be >= 1")
        spec = load_spec(args.sweep)
        outcome = run_sweep(spec, workers=args.workers, ray=args.ray, metric=args.metric,
                            threads=args.threads, progress=not args.no_progress)
    except UserError as exc:
        print(f"objecttracker.evaluation.sweep: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    metric = args.metric or spec.metric
    header, body = ranking_table(outcome.ranked, metric)
    seqs = ", ".join(outcome.ranked[0]["sequences"]) if outcome.ranked else ""
    text = (f"{len(outcome.configs)} configurations x {seqs} on {outcome.backend}, "
            f"{outcome.seconds:.0f} s; ranked by {metric}\n\n{markdown(header, body)}")
    print(text)
    if args.report:
        from objecttracker.logger.writers import write_report

        write_report(args.report, f"Sweep {spec.path.name}", "objecttracker.evaluation.sweep",
                     sys.argv[1:] if argv is None else argv, text)
    if args.output:
        out = Path(args.output)
        write_csv(out / "sweep.csv", header, body)
        (out / "sweep.json").write_text(json.dumps(jsonable(
            {"sweep": str(spec.path), "metric": metric, "backend": outcome.backend,
             "seconds": outcome.seconds, "ranking": outcome.ranked}), indent=1) + "\n",
            encoding="utf-8")
        print(f"\nwritten: {out}/sweep.csv, sweep.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
