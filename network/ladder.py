"""``Network.InputSize: auto``: one model at several input sizes, one chosen per detection.

A larger input finds smaller and farther objects and places boxes better, at a cost
that grows with the square of the side.  :class:`SizeLadder` holds the same model built
at each side of the ladder (``Network.InputSizes``; by default 3/4, 1 and 3/2 of the
model's own side, in multiples of 32: 320 / 416 / 640 for YOLOX-nano), each with its
own runtime session, and runs the one the pipeline asks for.  Which one is not decided
here: the pipeline measures each side's cost and asks
:func:`objecttracker.pipeline.policies.choose_input_size` for the largest that fits the
frame budget.  Boxes always come back in the frame's pixels, so changing the side
between two detections does not disturb the tracks.
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np

from objecttracker.core.types import Detection
from objecttracker.network.base import Detector

#: ``Network.InputSize`` for the ladder.
AUTO_SIZE = "auto"
#: The default ladder, as fractions of the model's own input side.
LADDER_FRACTIONS = (0.75, 1.0, 1.5)


def default_ladder(own_side: int) -> tuple[int, ...]:
    """3/4, 1 and 3/2 of ``own_side``, each rounded to a multiple of 32 (at least 32)."""
    return tuple(sorted({max(32, round(own_side * f / 32) * 32) for f in LADDER_FRACTIONS}))


class SizeLadder(Detector):
    """The same model at each of ``rungs``' input sides (side -> detector)."""

    def __init__(self, rungs: Mapping[int, Detector], own_side: int) -> None:
        if not rungs:
            raise ValueError("a size ladder needs at least one rung")
        self._rungs = dict(sorted(rungs.items()))
        self._own_side = own_side if own_side in self._rungs else next(iter(self._rungs))

    @property
    def own_side(self) -> int:
        """The model's own side, or the ladder's smallest when that is not on it."""
        return self._own_side

    @classmethod
    def build(cls, sizes: tuple[int, ...] | None, own_side: int,
              build_at: Callable[[int], Detector]) -> SizeLadder:
        """Build every rung with ``build_at(side)``; ``sizes`` None: :func:`default_ladder`.
        A failure closes the rungs already built."""
        rungs: dict[int, Detector] = {}
        try:
            for side in sorted(set(sizes or default_ladder(own_side))):
                rungs[side] = build_at(side)
        except BaseException:
            for rung in rungs.values():
                rung.close()
            raise
        return cls(rungs, own_side)

    @property
    def input_sizes(self) -> tuple[int, ...]:
        return tuple(self._rungs)

    def detect(self, frame: np.ndarray, frame_index: int | None = None) -> list[Detection]:
        """At the model's own side (or the ladder's smallest when that is not on it)."""
        return self._rungs[self._own_side].detect(frame, frame_index)

    def detect_at(self, frame: np.ndarray, frame_index: int | None,
                  size: int | None) -> list[Detection]:
        rung = self._rungs.get(size if size is not None else self._own_side)
        if rung is None:
            raise ValueError(f"input side {size} is not on the ladder {self.input_sizes}")
        return rung.detect(frame, frame_index)

    def close(self) -> None:
        for rung in self._rungs.values():
            rung.close()
