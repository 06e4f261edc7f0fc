"""Replay a recorded run's schedule: does the policy reproduce every decision?

    python -m objecttracker.pipeline.replay OUT_DIR [--set Tracker.Interval=2 ...]

Every frame file of a run holds, under ``schedule.decisions``, each observation the
scheduling policy was given and what it decided (:mod:`objecttracker.pipeline.policies`).  This
rebuilds the policy from the run's ``summary.yml`` (its configuration, whether it was
live, the source's frame rate), feeds it every recorded observation — no frames, no
threads, no clock — and reports the decisions that come out differently; with
``Network.InputSize: auto`` the recorded input-side decisions are among them.  With no
``--set`` that must be none (exit 0); with ``--set`` it shows how another policy or
setting would have decided on the same observations.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from objecttracker.core.errors import UserError
from objecttracker.core.types import RunSummary
from objecttracker.logger.folder import INCOMPLETE
from objecttracker.pipeline.config import flat_keys, load_config, parse_override
from objecttracker.pipeline.policies import INPUT_SIZE, Decision, SchedulingPolicy, replay
from objecttracker.pipeline.schedulers import make_policy

PROG = "objecttracker.pipeline.replay"


@dataclass
class ReplayReport:
    """The outcome of replaying one run."""

    decisions: int
    mismatches: list[tuple[int, Decision, Decision]]  # (frame, recorded, replayed)
    sizes: int = 0  # of the decisions, input sides chosen (Network.InputSize: auto)


def policy_for_run(summary: RunSummary,
                   overrides: Mapping[str, Any] | None = None) -> SchedulingPolicy:
    """The policy a run used, from its summary (``overrides`` change settings first)."""
    config = load_config(None).with_overrides(flat_keys(summary["config"]),
                                               origin="summary.yml")
    if overrides:
        config = config.with_overrides(overrides)
    return make_policy(config.settings, live=bool(summary["live"]),
                       source_fps=summary.get("source_fps"))


def load_frames(folder: Path) -> list[dict[str, Any]]:
    """The frame files of a run's output folder, in frame order."""
    return [yaml.safe_load(path.read_text(encoding="utf-8"))
            for path in sorted((folder / "frames").glob("[0-9]" * 6 + ".yml"))]


def replay_run(folder: str | Path, overrides: Mapping[str, Any] | None = None) -> ReplayReport:
    """Replay the run written into ``folder`` (``summary.yml`` and ``frames/``)."""
    folder = Path(folder)
    try:
        summary = yaml.safe_load((folder / "summary.yml").read_text(encoding="utf-8"))
    except OSError as exc:
        raise UserError(f"{folder}: not a run's output folder ({exc.strerror or exc})") from None
    if summary.get("end_reason") == INCOMPLETE:
        raise UserError(f"{folder}: its run did not finish (summary.yml says incomplete); "
                        "run it again")
    frames = load_frames(folder)
    if not frames:
        raise UserError(f"{folder}: no frame files (run with Logger.FrameFiles: true)")
    policy = policy_for_run(summary, overrides)
    records = [d for f in frames for d in (f.get("schedule") or {}).get("decisions", ())]
    sizes = sum(1 for d in records if d.get("event") == INPUT_SIZE)
    return ReplayReport(len(records), replay(policy, frames), sizes)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=f"python -m {PROG}",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", help="a run's output folder (Logger.Path)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="change a setting before replaying (counterfactual)")
    args = parser.parse_args(argv)
    try:
        overrides = dict(parse_override(item) for item in args.set)
        report = replay_run(args.folder, overrides)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    for frame, recorded, replayed in report.mismatches[:20]:
        print(f"frame {frame}: recorded {_said(recorded)}, replayed {_said(replayed)}")
    of_sizes = f" ({report.sizes} of them input sides)" if report.sizes else ""
    print(f"{report.decisions} decisions replayed{of_sizes}, {len(report.mismatches)} differ")
    return 0 if not report.mismatches or args.set else 1


def _said(decision: Decision) -> str:
    if decision.input_side is not None:
        return f"input side {decision.input_side} ({decision.reason})"
    return f"{decision.detect} ({decision.reason})"


if __name__ == "__main__":
    sys.exit(main())
