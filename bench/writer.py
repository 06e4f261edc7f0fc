"""What a frame record's YAML text costs: the direct writer against PyYAML.

    python -m bench.writer [--repeat 5]

Collects the frame records of two real TUD-Campus runs (the defaults, and
``every_frame``) and turns each into YAML text three ways: ``dump_yaml`` (the direct
writer of :mod:`objecttracker.logger.yamltext`, what the run writes), PyYAML with the
libyaml emitter (``CSafeDumper``) and PyYAML's pure-Python ``SafeDumper``; prints the
best of ``--repeat`` passes in ms per record. Writing the file is left out: it is the
same for all three.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Callable, Sequence

import yaml

from bench.common import (DEFAULT_MODEL, EXIT_BAD_INPUT, EXIT_OK, SHARED, BenchError,
                          positive_int)

PROG = "bench.writer"


def frame_records() -> list[dict[str, Any]]:
    """Every frame record of a default and an every_frame run on TUD-Campus."""
    from objecttracker.pipeline.config import load_config
    from objecttracker.pipeline.runner import Pipeline

    folder = SHARED / "data" / "mot15" / "TUD-Campus"
    for needed in (folder, DEFAULT_MODEL):
        if not needed.exists():
            raise BenchError(f"not found: {needed} (the shared data; scripts/setup.sh)")
    records: list[dict[str, Any]] = []
    for overrides in ({}, {"Tracker.Scheduler": "every_frame"}):
        results: list = []
        config = load_config(None).with_overrides(
            {"Source.Path": str(folder), "Network.Model": str(DEFAULT_MODEL),
             "Logger.Status": False, **overrides})
        Pipeline(config).run([results.append])
        records += [result.as_dict() for result in results]
    return records


def best_ms_per_record(write: Callable[[dict[str, Any]], str], records: list[dict[str, Any]],
                       repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        started = time.perf_counter()
        for record in records:
            write(record)
        best = min(best, time.perf_counter() - started)
    return 1000 * best / len(records)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=positive_int, default=5)
    args = parser.parse_args(argv)
    from objecttracker.logger.folder import dump_yaml

    try:
        records = frame_records()
    except BenchError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    writers: dict[str, Callable[[dict[str, Any]], str]] = {"dump_yaml (direct)": dump_yaml}
    if hasattr(yaml, "CSafeDumper"):
        writers["PyYAML, libyaml emitter"] = lambda r: yaml.dump(
            r, Dumper=yaml.CSafeDumper, sort_keys=False)
    writers["PyYAML, pure Python"] = lambda r: yaml.dump(
        r, Dumper=yaml.SafeDumper, sort_keys=False)
    print(f"{len(records)} frame records, best of {args.repeat} passes\n")
    print("| writer | ms/record |\n|---|---:|")
    for name, write in writers.items():
        print(f"| {name} | {best_ms_per_record(write, records, args.repeat):.3f} |")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
