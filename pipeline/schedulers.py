"""The scheduler registry: every ``Tracker.Scheduler`` and all the pipeline needs to
know about it, in one place.

A scheduler is a :class:`~objecttracker.pipeline.policies.SchedulingPolicy` class and
one :class:`SchedulerSpec` registered here: its name (the config value), a line of
help (the config's documentation and the GUI's tooltip), the factory that builds the
policy from the settings, and what bounds its run of frames without a detection.  The
config's check, the GUI's choices, the run's sizing (look-ahead horizon, network
threads) and the replay all read this registry, so a new scheduler is one class and
one :func:`register` call (``tests/test_schedulers.py`` adds one that way).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from objecttracker.core.errors import ConfigError
from objecttracker.pipeline.policies import (AdaptivePolicy, IntervalPolicy, LatencyFirstPolicy,
                                             NetworkFreePolicy, PlanLimits, SchedulingPolicy)
from objecttracker.pipeline.settings import Settings


@dataclass(frozen=True)
class SchedulerSpec:
    """One scheduler: see the module docstring.

    The longest gap (most frames in a row without a detection) is the value of
    ``gap_key`` when it has one, else ``fixed_gap``, else ``Source.BufferSize`` (a
    scheduler bounded by nothing but the buffer, as ``buffer`` is).
    """

    name: str
    help: str
    build: Callable[[Settings], SchedulingPolicy]
    gap_key: str | None = None
    fixed_gap: int | None = None
    keys: tuple[str, ...] = ()  # its own settings, beyond gap_key

    def longest_gap(self, settings: Settings) -> int:
        if self.gap_key is not None:
            return int(settings.value(self.gap_key))
        if self.fixed_gap is not None:
            return self.fixed_gap
        return settings.source.buffer_size

    @property
    def every_frame(self) -> bool:
        """Detects on every frame: the detector is the bottleneck (network threads, spin)."""
        return self.fixed_gap == 1


_REGISTRY: dict[str, SchedulerSpec] = {}


def register(spec: SchedulerSpec) -> SchedulerSpec:
    """Add ``spec`` (a name may be registered once)."""
    if spec.name in _REGISTRY:
        raise ValueError(f"scheduler {spec.name!r} is registered already")
    _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove a scheduler (a plug-in's or a test's)."""
    del _REGISTRY[name]


def scheduler_names() -> tuple[str, ...]:
    """Every registered scheduler's name, in registration order."""
    return tuple(_REGISTRY)


def scheduler_spec(name_or_settings: str | Settings) -> SchedulerSpec:
    """The spec of a scheduler, by name or as ``Tracker.Scheduler`` of the settings."""
    name = (name_or_settings if isinstance(name_or_settings, str)
            else name_or_settings.tracker.scheduler)
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigError(f"unknown scheduler {name!r}: one of "
                          f"{', '.join(_REGISTRY)}") from None


def scheduler_help() -> str:
    """The schedulers as one line of help, ``name (help); ...``."""
    return "; ".join(f"{spec.name} ({spec.help})" for spec in _REGISTRY.values())


def lookahead_frames(settings: Settings) -> int:
    """Most results the look-ahead holds: the scheduler's longest gap and
    ``Tracker.RecoveryFrames``, capped at ``Source.BufferSize`` so that the frames it
    holds stay within the documented memory bound."""
    return min(scheduler_spec(settings).longest_gap(settings)
               + settings.tracker.recovery_frames, settings.source.buffer_size)


def make_policy(settings: Settings, *, live: bool,
                source_fps: float | None) -> SchedulingPolicy:
    """The policy ``Tracker.Scheduler`` names; wrapped in :class:`LatencyFirstPolicy`
    for a live run (``Live.MaxLatency``, ``source_fps`` gives the frame period, the
    look-ahead's frames what it would hold)."""
    policy = scheduler_spec(settings).build(settings)
    if not live:
        return policy
    period = 1000.0 / source_fps if source_fps else None
    held = lookahead_frames(settings) if settings.tracker.lookahead else 0
    return LatencyFirstPolicy(policy, settings.live.max_latency, period, held)


def _adaptive(settings: Settings) -> SchedulingPolicy:
    adaptive = settings.tracker.adaptive
    return AdaptivePolicy(adaptive.max_interval, settings.tracker.target_fps, PlanLimits(
        border_threshold=adaptive.border_threshold, border_fraction=adaptive.border_fraction,
        overlap_iou=adaptive.overlap_iou, motion_limit=adaptive.motion_limit,
        confirm_interval=adaptive.confirm_interval,
        uncertainty_limit=adaptive.uncertainty_limit))


register(SchedulerSpec(
    "buffer", "whenever the network is free, as in the thesis",
    lambda settings: NetworkFreePolicy()))
register(SchedulerSpec(
    "interval", "every Tracker.Interval-th frame, deterministic",
    lambda settings: IntervalPolicy(settings.tracker.interval),
    gap_key="Tracker.Interval"))
register(SchedulerSpec(
    "every_frame", "every frame", lambda settings: IntervalPolicy(1, "every_frame"),
    fixed_gap=1))
register(SchedulerSpec(
    "adaptive", "plans the next detection from where the tracks are heading; "
                "also on change at the border, a lost track, or at MaxInterval",
    _adaptive, gap_key="Tracker.Adaptive.MaxInterval",
    keys=("Tracker.Adaptive.BorderThreshold", "Tracker.Adaptive.BorderFraction",
          "Tracker.Adaptive.OverlapIou", "Tracker.Adaptive.MotionLimit",
          "Tracker.Adaptive.ConfirmInterval", "Tracker.Adaptive.UncertaintyLimit",
          "Tracker.TargetFps")))
