"""Typed settings: a validated configuration as frozen per-section dataclasses.

:class:`~objecttracker.pipeline.config.Config` keeps the dotted keys of the schema
(what a file, ``--set`` and ``summary.yml`` speak); :attr:`Config.settings` is the same
values, parsed once into :class:`Settings`, which is what the rest of the program
reads (``settings.tracker.adaptive.max_interval`` for ``Tracker.Adaptive.MaxInterval``).
A field's name is its key's last part in snake case; each section is one level of
the key.  ``tests/test_config.py`` checks that the fields and the schema's keys are the
same set, so neither can gain a setting the other lacks.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass, fields, is_dataclass
from typing import Any, Mapping, get_type_hints

Path_ = str | int  # Source.Path: a path or URL, or a camera device index


@dataclass(frozen=True)
class SourceSection:
    path: Path_
    fps: float | None
    max_frames: int | None
    reconnect: float
    buffer_size: int


@dataclass(frozen=True)
class NetworkSection:
    architecture: str
    model: str
    backend: str
    precision: str
    workers: int
    threads: int
    spin_wait: bool | str
    providers: tuple[str, ...]
    opencv_backend: str
    opencv_target: str
    dataset: str
    classes: tuple[str, ...]
    confidence: float | str
    nms: float
    input_size: int | str | None
    input_sizes: tuple[int, ...] | None


@dataclass(frozen=True)
class AdaptiveSection:
    max_interval: int
    border_threshold: float
    overlap_iou: float
    motion_limit: float
    uncertainty_limit: float
    confirm_interval: int
    border_fraction: float


@dataclass(frozen=True)
class RegimeSection:
    enabled: bool | str
    fps_buffer: int
    slow_fps: float | str  # a rate, or auto (pipeline.regime.regime_thresholds)
    fast_fps: float | str
    slow_count: int
    sample_period: float


@dataclass(frozen=True)
class TrackerSection:
    lib: str
    type: str
    psr_threshold: float
    scheduler: str
    interval: int
    adaptive: AdaptiveSection
    target_fps: float | None
    lookahead: bool
    recovery_frames: int
    appearance: float
    reid_similarity: float
    iou_threshold: float
    low_iou_threshold: float
    iou_buffer: float
    high_score: float | str
    min_hits: int
    max_age: int
    score_decay: float
    workers: int
    regime: RegimeSection


@dataclass(frozen=True)
class LiveSection:
    max_latency: float


@dataclass(frozen=True)
class LoggerSection:
    status: bool
    path: str
    frame_files: bool


@dataclass(frozen=True)
class GuiSection:
    enabled: bool


@dataclass(frozen=True)
class WatchdogSection:
    seconds: float


@dataclass(frozen=True)
class Settings:
    """Every setting of a run, by section."""

    source: SourceSection
    network: NetworkSection
    tracker: TrackerSection
    live: LiveSection
    logger: LoggerSection
    gui: GuiSection
    watchdog: WatchdogSection

    def value(self, dotted: str) -> Any:
        """The setting of a dotted key (``Tracker.Interval``), for code that holds key
        names as data (a scheduler's gap key, a GUI field)."""
        node: Any = self
        for part in dotted.split("."):
            node = getattr(node, field_name(part))
        return node


#: Section and key names whose snake case is not the plain one.
_SPELLED = {"GUI": "gui"}
_KEY_PART = {v: k for k, v in _SPELLED.items()}


def field_name(part: str) -> str:
    """A key part's field name: ``MaxInterval`` -> ``max_interval``, ``GUI`` -> ``gui``."""
    return _SPELLED.get(part) or re.sub(r"(?<!^)(?=[A-Z])", "_", part).lower()


@functools.lru_cache(maxsize=None)
def _parts(cls: type, prefix: str) -> tuple[tuple[str, str, Any], ...]:
    """``(field name, dotted key, type)`` of each field of section ``cls``; worked out
    once per section (resolving the annotations is most of building a Settings)."""
    hints = get_type_hints(cls)
    parts = []
    for f in fields(cls):
        part = _KEY_PART.get(f.name) or "".join(w.capitalize() for w in f.name.split("_"))
        parts.append((f.name, f"{prefix}{part}", hints[f.name]))
    return tuple(parts)


def key_names(cls: type = Settings, prefix: str = "") -> list[str]:
    """The dotted key of every leaf field of ``cls`` (what the schema must hold)."""
    names: list[str] = []
    for _, dotted, kind in _parts(cls, prefix):
        names += key_names(kind, dotted + ".") if is_dataclass(kind) else [dotted]
    return names


def from_values(values: Mapping[str, Any], cls: type = Settings, prefix: str = "") -> Any:
    """``cls`` built from dotted-key ``values`` (validated ones: lists become tuples)."""
    built: dict[str, Any] = {}
    for name, dotted, kind in _parts(cls, prefix):
        if is_dataclass(kind):
            built[name] = from_values(values, kind, dotted + ".")
        else:
            value = values[dotted]
            built[name] = tuple(value) if isinstance(value, list) else value
    return cls(**built)
