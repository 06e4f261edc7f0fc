"""Replay a recorded run's schedule: does the policy reproduce every decision?

    python -m objecttracker.pipeline.replay OUT_DIR [--set Tracker.Interval=2 ...]

Every frame file of a run holds, under ``schedule.decisions``, each observation the
scheduling policy was given and what it decided (:mod:`objecttracker.pipeline.policies`).  This
rebuilds the policy from the run's ``summary.yml`` (its configuration, whether it was
live, the source's frame rate; one policy per stretch of a GUI run whose settings
changed mid-run, ``settings_changes``), feeds it every recorded observation — no frames, no
threads, no clock — and reports the decisions that come out differently; with
``Network.InputSize: auto`` the recorded input-side decisions are among them.  Each
look-ahead release (``lookahead`` of a frame file) is checked too: ``due`` exactly when
its recorded age has reached ``Live.MaxLatency`` less one frame period.  With no
``--set`` that must be none (exit 0); with ``--set`` it shows how another policy or
setting would have decided on the same observations.  A damaged folder (a frame file
missing or beyond the run's ``frames_out``, a summary or frame file that is not the
mapping it should be) is exit 2 and one line naming the file.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

from objecttracker.core.errors import UserError, shown
from objecttracker.core.types import RunSummary
from objecttracker.core.yamlcheck import read_own_yaml
from objecttracker.logger.folder import FRAMES, INCOMPLETE, SUMMARY
from objecttracker.pipeline.config import flat_keys, load_config, parse_override
from objecttracker.pipeline.continuation import segment_configs
from objecttracker.pipeline.policies import (INPUT_SIZE, Decision, Observation, SchedulingPolicy,
                                             replay)
from objecttracker.pipeline.schedulers import make_policy
from objecttracker.pipeline.settings import Settings
from objecttracker.tracker.lookahead import DUE, FLUSHED, released_due

PROG = "objecttracker.pipeline.replay"
FRAME_NAME = re.compile(r"[0-9]{6,}\.yml")  # RunWriter's f"{index:06d}.yml"


@dataclass
class ReplayReport:
    """The outcome of replaying one run."""

    decisions: int
    mismatches: list[tuple[int, Decision, Decision]]  # (frame, recorded, replayed)
    sizes: int = 0  # of the decisions, input sides chosen (Network.InputSize: auto)
    releases: int = 0  # look-ahead releases checked against Live.MaxLatency
    release_mismatches: list[tuple[int, str, str]] = field(default_factory=list)


def run_settings(summary: RunSummary, overrides: Mapping[str, Any] | None = None, *,
                 origin: str = SUMMARY, settings: Mapping[str, Any] | None = None) -> Settings:
    """The settings a run used, from its summary (``overrides`` change settings first;
    ``origin``: the summary's path, for errors in its configuration; ``settings``: a
    segment's dotted settings instead of the summary's ``config``)."""
    if settings is None:
        settings = flat_keys(summary["config"])
    config = load_config(None).with_overrides(dict(settings), origin=origin)
    if overrides:
        config = config.with_overrides(overrides)
    return config.settings


def policy_for_run(summary: RunSummary, overrides: Mapping[str, Any] | None = None, *,
                   origin: str = SUMMARY, settings: Mapping[str, Any] | None = None
                   ) -> SchedulingPolicy:
    """The policy a run used, from its summary (arguments as :func:`run_settings`)."""
    return _policy(summary, run_settings(summary, overrides, origin=origin, settings=settings))


def _policy(summary: RunSummary, settings: Settings) -> SchedulingPolicy:
    """The policy of a run with ``settings``, live or not and at the source's rate as
    its summary says."""
    return make_policy(settings, live=bool(summary["live"]), source_fps=summary.get("source_fps"))


def replay_releases(frames: Sequence[Mapping[str, Any]], max_latency_ms: float | None,
                    source_fps: float | None) -> tuple[int, list[tuple[int, str, str]]]:
    """Check every recorded look-ahead release (``lookahead`` of a frame file) against
    the rule that makes one ``due`` (:func:`released_due`: its age at release, a live
    run's ``Live.MaxLatency`` — ``None`` for a batch run — and frame period).

    Returns how many releases were checked and ``(frame, recorded, replayed)`` for
    each where due-ness differs (``replayed``: ``due`` or ``not due``)."""
    period = 1.0 / source_fps if max_latency_ms is not None and source_fps else 0.0
    checked, mismatches = 0, []
    for frame in frames:
        record = frame.get("lookahead") or {}
        if record.get("left") in (None, FLUSHED):
            continue
        checked += 1
        due = released_due(record.get("age_ms"), max_latency_ms, period)
        if due != (record["left"] == DUE):
            mismatches.append((frame["frame"], record["left"], DUE if due else "not due"))
    return checked, mismatches


def read_record(path: Path) -> dict[str, Any]:
    """The mapping a run's YAML file (``summary.yml``, a frame file) holds.

    Whatever is wrong with it (missing, unreadable, not UTF-8, invalid, too deeply
    nested or aliased YAML, not a mapping) is one :class:`UserError` line naming the
    file: a replay reads files a person may have edited or damaged.
    """
    record = read_own_yaml(path)
    if not isinstance(record, dict):
        raise UserError(f"{path}: expected a mapping, got {type(record).__name__}")
    return record


def _check_summary(path: Path, summary: Mapping[str, Any]) -> int:
    """``summary``'s ``frames_out`` after checking what a replay takes from it."""
    if summary.get("end_reason") == INCOMPLETE:
        raise UserError(f"{path.parent}: its run did not finish (summary.yml says "
                        "incomplete); run it again")
    if not isinstance(summary.get("config"), dict):
        raise UserError(f"{path}: no 'config' mapping (the run's configuration)")
    if not isinstance(summary.get("live"), bool):
        raise UserError(f"{path}: 'live' must be true or false, got {shown(summary.get('live'))}")
    fps = summary.get("source_fps")
    if fps is not None and (isinstance(fps, bool) or not isinstance(fps, (int, float))
                            or not math.isfinite(fps)):
        raise UserError(f"{path}: 'source_fps' must be a number, got {shown(fps)}")
    frames_out = summary.get("frames_out")
    if isinstance(frames_out, bool) or not isinstance(frames_out, int) or frames_out < 0:
        raise UserError(f"{path}: 'frames_out' must be a frame count, got {shown(frames_out)}")
    return frames_out


def _check_frame(path: Path, record: Mapping[str, Any]) -> None:
    """Refuse a frame file whose frame number or schedule a replay cannot use."""
    if isinstance(record.get("frame"), bool) or record.get("frame") != int(path.stem):
        raise UserError(f"{path}: 'frame' must be {int(path.stem)}, got "
                        f"{shown(record.get('frame'))}")
    schedule = record.get("schedule") or {}
    decisions = schedule.get("decisions", []) if isinstance(schedule, dict) else None
    if not isinstance(decisions, list):
        raise UserError(f"{path}: 'schedule' must be a mapping with a 'decisions' list")
    for number, decision in enumerate(decisions, start=1):
        try:
            Decision.from_record(decision)
            Observation.from_record(decision)
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{path}: schedule decision {number} is malformed "
                            f"({type(exc).__name__}: {exc})") from None


def frame_paths(folder: Path) -> dict[int, Path]:
    """The frame files in ``folder/frames`` (``000001.yml``, 7 digits past 999999) by
    frame number."""
    return {int(path.stem): path for path in (folder / FRAMES).glob("*.yml")
            if FRAME_NAME.fullmatch(path.name)}


def _check_complete(folder: Path, numbers: Sequence[int], frames_out: int) -> None:
    """Refuse a run whose frame files are not the ``frames_out`` consecutive frames it
    wrote (``summary.yml``): a file removed, or one from elsewhere."""
    present = sorted(numbers)
    if len(present) == frames_out and present[-1] - present[0] + 1 == frames_out:
        return  # whole: frames 1..frames_out, or the block from where a GUI seek began
    expected = range(1, frames_out + 1)
    missing = sorted(set(expected) - set(present))
    if missing:
        raise UserError(f"{folder}: {len(missing)} of the run's {frames_out} frame files "
                        f"missing (first: {FRAMES}/{missing[0]:06d}.yml)")
    extra = sorted(set(present) - set(expected))
    raise UserError(f"{folder}: {len(extra)} frame file(s) beyond the run's {frames_out} "
                    f"frames (first: {FRAMES}/{extra[0]:06d}.yml)")


def load_frames(folder: Path) -> list[dict[str, Any]]:
    """The frame files of a run's output folder, in frame order (each checked: see
    :func:`read_record`)."""
    records = []
    for _, path in sorted(frame_paths(Path(folder)).items()):
        record = read_record(path)
        _check_frame(path, record)
        records.append(record)
    return records


def replay_run(folder: str | Path, overrides: Mapping[str, Any] | None = None) -> ReplayReport:
    """Replay the run written into ``folder`` (``summary.yml`` and ``frames/``).

    The run must be whole: its summary readable and finished, and a frame file for
    each of its ``frames_out`` frames (else :class:`UserError`): a replay of part of
    a run would report on decisions it never saw as if they agreed.
    """
    folder = Path(folder)
    summary_path = folder / SUMMARY
    if not summary_path.is_file():
        raise UserError(f"{folder}: not a run's output folder (no {SUMMARY})")
    summary = read_record(summary_path)
    frames_out = _check_summary(summary_path, summary)
    numbers = list(frame_paths(folder))
    if not numbers:
        raise UserError(f"{folder}: no frame files (run with Logger.FrameFiles: true)")
    _check_complete(folder, numbers, frames_out)
    frames = load_frames(folder)
    mismatches, releases, release_mismatches = [], 0, []
    segments = segment_configs(summary)  # a GUI run's settings changed mid-run
    for number, (first, settings) in enumerate(segments):
        last = segments[number + 1][0] if number + 1 < len(segments) else math.inf
        run = run_settings(summary, overrides, origin=str(summary_path), settings=settings)
        part = [f for f in frames if first <= f["frame"] < last]
        mismatches += replay(_policy(summary, run), part)
        checked, differ = replay_releases(
            part, run.live.max_latency if summary["live"] else None, summary.get("source_fps"))
        releases += checked
        release_mismatches += differ
    records = [d for f in frames for d in (f.get("schedule") or {}).get("decisions", ())]
    sizes = sum(1 for d in records if d.get("event") == INPUT_SIZE)
    return ReplayReport(len(records), mismatches, sizes, releases, release_mismatches)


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
    for frame, left, replayed in report.release_mismatches[:20]:
        print(f"frame {frame}: the look-ahead released it {left}, replayed {replayed}")
    of_sizes = f" ({report.sizes} of them input sides)" if report.sizes else ""
    print(f"{report.decisions} decisions replayed{of_sizes}, {len(report.mismatches)} differ; "
          f"{report.releases} look-ahead releases, {len(report.release_mismatches)} differ")
    differ = report.mismatches or report.release_mismatches
    return 0 if not differ or args.set else 1


def _said(decision: Decision) -> str:
    if decision.input_side is not None:
        return f"input side {decision.input_side} ({decision.reason})"
    return f"{decision.detect} ({decision.reason})"


if __name__ == "__main__":
    sys.exit(main())
