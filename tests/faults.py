"""Fault injection for tests and stress runs: make a stage raise, stall or slow down.

Each wrapper takes the real component and a :class:`Fault`; normal runs never build
them, so the hot path carries no checks.  Inject through the :class:`Pipeline`
parameters (``detector=``, ``source=``, ``visual_factory=``) and by wrapping a sink.

Promised behaviour (docs/reliability.md):

* detector raises on a frame → that frame is tracked without a refresh, the error
  is in its frame file (``error``) and counted in ``summary.detection_errors``;
* visual tracker raises → that track falls back to its motion model;
* source raises mid-stream → the run ends normally, ``end_reason: source_error: …``;
* a sink (writer) raises → the run stops and the error propagates (the CLI turns
  ``OSError`` into one line, exit 2, and removes the partial results);
* a stage stalls → the watchdog (``Watchdog.Seconds``) stops the run, naming it.
"""

from __future__ import annotations

import random
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Collection

import numpy as np

from objecttracker.camera.sources import FrameSource
from objecttracker.network.base import Detector
from objecttracker.core.types import Detection
from objecttracker.tracker.single import VisualTracker, create_visual_tracker


class InjectedFault(RuntimeError):
    """The error a :class:`Fault` raises unless told otherwise."""


@dataclass
class Fault:
    """When and how a component misbehaves.

    ``action`` is ``raise``, ``stall`` (sleep ``seconds``, long) or ``slow`` (sleep
    ``seconds`` per call).  It happens on the calls numbered in ``calls`` (1-based),
    or at random with ``probability`` (seeded, so reproducible).
    """

    action: str = "raise"
    calls: Collection[int] = ()
    probability: float = 0.0
    seconds: float = 0.0
    error: Callable[[], BaseException] = lambda: InjectedFault("injected fault")
    seed: int = 0
    count: int = field(default=0, init=False)
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.action not in ("raise", "stall", "slow"):
            raise ValueError(f"unknown fault action {self.action!r}")
        self._rng = random.Random(self.seed)

    def strike(self) -> None:
        """Count one call and misbehave if this call is chosen."""
        self.count += 1
        chosen = self.count in self.calls or (
            self.probability > 0 and self._rng.random() < self.probability)
        if not chosen:
            return
        if self.action == "raise":
            raise self.error()
        time.sleep(self.seconds)


class FaultyDetector(Detector):
    """A real detector that misbehaves as ``fault`` says (calls = detections)."""

    def __init__(self, inner: Detector, fault: Fault) -> None:
        self.inner, self.fault = inner, fault

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        self.fault.strike()
        return self.inner.detect(frame, frame_index)

    def warm_up(self, frame: np.ndarray) -> None:
        self.inner.warm_up(frame)  # a live run's warm start is no detection of a frame

    def close(self) -> None:
        self.inner.close()


class FaultySource(FrameSource):
    """A real source whose ``read`` misbehaves as ``fault`` says (calls = frames)."""

    def __init__(self, inner: FrameSource, fault: Fault) -> None:
        self.inner, self.fault = inner, fault
        self.info = inner.info

    def read(self) -> np.ndarray | None:
        self.fault.strike()
        return self.inner.read()

    def close(self) -> None:
        self.inner.close()


class _FaultyVisual(VisualTracker):
    """A real visual tracker whose steps misbehave as the shared ``fault`` says."""

    def __init__(self, inner: VisualTracker, fault: Fault) -> None:
        super().__init__()
        self.inner, self.fault = inner, fault
        self.lib, self.kind = inner.lib, inner.kind

    def _start(self, frame: np.ndarray, box: tuple[float, float, float, float]) -> None:
        self.inner.init(frame, box)

    def _step(self, frame: np.ndarray) -> tuple[bool, Any, float]:
        self.fault.strike()
        update = self.inner.update(frame)
        return update.ok, update.box, update.confidence


def faulty_visual_factory(fault: Fault) -> Callable[..., VisualTracker]:
    """A ``visual_factory`` whose trackers share ``fault`` (calls = updates, all tracks)."""
    def factory(lib: str, kind: str, **kwargs: Any) -> VisualTracker:
        return _FaultyVisual(create_visual_tracker(lib, kind, **kwargs), fault)
    return factory


def faulty_sink(sink: Callable[[Any], None], fault: Fault) -> Callable[[Any], None]:
    """A sink that misbehaves as ``fault`` says (calls = frames written)."""
    def wrapped(result: Any) -> None:
        fault.strike()
        sink(result)
    return wrapped
