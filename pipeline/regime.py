"""The slow / normal / fast regime controller (thesis Algorithm 1), as a pure state machine.

The tracker thread reports each frame's busy time (time spent on the frame, including
waiting for its detections, but not time spent waiting for the camera).  Every
``sample_period`` seconds of wall time the controller turns that into an FPS sample
— the rate the pipeline *could* sustain — and keeps the last ``fps_buffer`` samples.
As in Algorithm 1:

* once the sample buffer is full and its average is below ``slow_fps`` for
  ``slow_count`` consecutive samples → **slow** (the tracker drops frames);
* average between the thresholds → **normal**;
* average above ``fast_fps`` → **fast** (the output is paced to the input rate).

Measuring capacity rather than output rate keeps a 7 FPS camera from looking "slow"
to a pipeline that could run at 80 FPS.  The class holds no lock: only the tracker
thread owns it.
"""

from __future__ import annotations

from collections import deque
from enum import Enum


class Regime(str, Enum):
    SLOW = "slow"
    NORMAL = "normal"
    FAST = "fast"


class RegimeController:
    """Classifies the pipeline's recent throughput as slow, normal or fast."""

    def __init__(self, fps_buffer: int = 3, slow_fps: float = 10.0, fast_fps: float = 25.0,
                 slow_count: int = 3, sample_period: float = 0.5) -> None:
        if slow_fps >= fast_fps:
            raise ValueError("slow_fps must be below fast_fps")
        self.slow_fps = slow_fps
        self.fast_fps = fast_fps
        self.slow_count = slow_count
        self.sample_period = sample_period
        self.samples: deque[float] = deque(maxlen=fps_buffer)
        self.regime = Regime.NORMAL
        self._slow_streak = 0
        self._window_start: float | None = None
        self._window_frames = 0
        self._window_busy = 0.0

    @property
    def average_fps(self) -> float | None:
        return sum(self.samples) / len(self.samples) if self.samples else None

    def record(self, now: float, busy_seconds: float) -> Regime:
        """Account for one processed frame at time ``now``; return the current regime."""
        if self._window_start is None:
            self._window_start = now
        self._window_frames += 1
        self._window_busy += busy_seconds
        if now - self._window_start >= self.sample_period:
            fps = self._window_frames / max(self._window_busy, 1e-6)
            self._window_start, self._window_frames, self._window_busy = now, 0, 0.0
            self._add_sample(fps)
        return self.regime

    def _add_sample(self, fps: float) -> None:
        self.samples.append(fps)
        if len(self.samples) < (self.samples.maxlen or 1):
            return  # Algorithm 1 decides only on a full buffer ("not 0 in lastFPSBuffer")
        average = sum(self.samples) / len(self.samples)
        if average < self.slow_fps:
            self._slow_streak += 1
            if self._slow_streak >= self.slow_count:
                self.regime = Regime.SLOW
        else:
            self._slow_streak = 0
            self.regime = Regime.FAST if average > self.fast_fps else Regime.NORMAL
