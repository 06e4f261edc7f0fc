"""A run that goes on with other settings: the same source, tracks and output.

The GUI changes the tracker, the interval, the confidence, the classes or the model
while a run goes on.  :meth:`~objecttracker.pipeline.runner.Pipeline.hand_over` ends
the running pipeline on a frame boundary without closing its parts;
:func:`continue_run` builds the next pipeline on the same open source (numbered on
from the next frame), the same tracker (reconfigured: IDs, motion and looks kept) and
the same detectors, or new ones when a ``Network`` setting changed.  The results of
every segment reach the same writer, so each source frame is written once, and
:func:`merged_summary` makes the run's one summary, with ``settings_changes`` saying
from which frame each segment's settings apply.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable

from objecttracker.camera.sources import continued
from objecttracker.core.types import RunSummary
from objecttracker.network.base import Detector
from objecttracker.pipeline.config import (Config, check_run_settings, flat_keys,
                                           tracker_settings)
from objecttracker.pipeline.runner import Pipeline, RunParts, open_detectors, tracker_kind

#: Keys whose change starts a new run instead (another source or output).
RESTART_SECTIONS = ("Source.", "Logger.")


@dataclass(frozen=True)
class Segment:
    """One stretch of a run under one configuration: from source frame
    ``first_frame``, with ``changes`` (dotted keys) from the segment before."""

    first_frame: int
    changes: dict[str, Any]
    summary: RunSummary
    was: dict[str, Any] = field(default_factory=dict)  # the changed keys' values before


def changed_keys(before: Config, after: Config) -> dict[str, Any]:
    """The dotted keys whose value differs, with their new value."""
    old, new = flat_keys(before.as_dict()), flat_keys(after.as_dict())
    return {key: value for key, value in new.items() if old.get(key) != value}


def segment_after(previous: Pipeline, following: Pipeline, summary: RunSummary) -> Segment:
    """The segment ``following`` begins (``summary``: filled in once it has run)."""
    changes = changed_keys(previous.config, following.config)
    old = flat_keys(previous.config.as_dict())
    return Segment(following.source.info.first_index, changes, summary,
                   {key: old.get(key) for key in changes})


def segment_configs(summary: RunSummary) -> list[tuple[int, dict[str, Any]]]:
    """``(first frame, dotted settings)`` of each segment of a run, from its summary:
    the last segment's settings are the summary's ``config``; each earlier one's are
    those with a change's ``was`` values put back."""
    changes = summary.get("settings_changes") or []
    settings = flat_keys(summary["config"])
    configs = [settings]
    for change in reversed(changes):
        settings = {**settings, **(change.get("was") or {})}
        configs.insert(0, settings)
    starts = [int(summary.get("first_frame") or 1)] + [int(c["frame"]) for c in changes]
    return list(zip(starts, configs))


def needs_restart(before: Config, after: Config) -> bool:
    """Whether ``after`` cannot continue ``before``'s run (another source or output)."""
    return any(key.startswith(RESTART_SECTIONS) for key in changed_keys(before, after))


def continue_run(previous: Pipeline, config: Config, *,
                 detector_factory: Callable[[Config], Detector] | None = None,
                 wrap_detector: Callable[[Detector], Detector] | None = None) -> Pipeline:
    """The pipeline that goes on where ``previous`` (ended by ``hand_over``) stopped,
    with ``config``.  Bad settings or a model that cannot load raise ``UserError``
    with ``previous``'s parts untouched (the caller may go on with its config)."""
    check_run_settings(config)
    lib, kind = tracker_kind(config)
    parts = previous.parts
    source = continued(parts.source, previous.frames_read)
    detectors, costs = parts.detectors, previous.input_costs
    if config.settings.network != previous.settings.network:
        detectors = open_detectors(config, live=previous.live, size=source.info.size,
                                   detector_factory=detector_factory)
        if wrap_detector is not None:
            detectors = [wrap_detector(d) for d in detectors]
        for old in parts.detectors:
            old.close()
        costs = None
    tracker = previous.tracker
    if tracker is not None:
        tracker.reconfigure(replace(tracker_settings(config), lib=lib, kind=kind))
    pipeline = Pipeline(config, realtime=previous.realtime,
                        parts=RunParts(source, detectors, tracker, costs),
                        keep_images=previous.keep_images, visual_factory=previous.visual_factory)
    if previous.max_frames is not None:
        pipeline.max_frames = max(0, previous.max_frames - previous.frames_read)
    return pipeline


def merged_summary(segments: list[Segment]) -> RunSummary:
    """One summary for a run of several segments: the counts summed, the rates over
    the whole run, the last segment's settings, and ``settings_changes`` (a segment
    that goes on with the same settings, after a change was refused, is none)."""
    last = segments[-1].summary
    if len(segments) == 1:
        return last
    summaries = [segment.summary for segment in segments]
    total = {key: sum(s[key] for s in summaries)
             for key in ("frames_in", "frames_out", "frames_dropped", "detections_run",
                         "detection_errors")}
    wall = sum(s["wall_seconds"] for s in summaries)
    paused = sum(s.get("paused_seconds", 0.0) for s in summaries)
    warmup = sum(s.get("warmup_seconds", 0.0) for s in summaries)

    def overall_rate(count: Callable[[RunSummary], int], rate_key: str) -> float:
        busy = sum(count(s) / s[rate_key] for s in summaries if s[rate_key])
        frames = sum(count(s) for s in summaries if s[rate_key])
        return round(frames / busy, 2) if busy else 0.0

    errors = [s["first_detection_error"] for s in summaries if s["first_detection_error"]]
    return {**last, **total, "first_frame": summaries[0]["first_frame"],
            "first_detection_error": errors[0] if errors else None,
            "fps_network": overall_rate(lambda s: s["detections_run"], "fps_network"),
            "fps_tracker": overall_rate(lambda s: s["frames_out"] - s["frames_dropped"],
                                        "fps_tracker"),
            "fps_pipeline": round(total["frames_out"] / (wall - paused), 2)
            if wall > paused else 0.0,
            "wall_seconds": round(wall, 3), "paused_seconds": round(paused, 3),
            "warmup_seconds": round(warmup, 3),
            "settings_changes": [{"frame": s.first_frame, "set": s.changes, "was": s.was}
                                 for s in segments[1:] if s.changes]}
