"""The slow / normal / fast regime controller (thesis Algorithm 1), as a pure state machine.

The tracker thread reports each frame's busy time (time spent on the frame, including
waiting for its detections, but not time spent waiting for the camera).  Every
``sample_period`` seconds of wall time the controller turns that into an FPS sample
— the rate the pipeline *could* sustain — and keeps the last ``fps_buffer`` samples.
As in Algorithm 1:

* once the sample buffer is full and its average is below ``slow_fps`` for
  ``slow_count`` consecutive samples → **slow** (the tracker drops frames);
* average between the thresholds → **normal**;
* average above ``fast_fps`` → **fast** (spare capacity: live runs detect more).

``auto`` thresholds are relative (:func:`regime_thresholds`): slow means the pipeline
cannot hold the source's frame rate, fast that it could run :data:`FAST_MARGIN` times
faster, so a 30 FPS camera on a 20 FPS pipeline is slow and a 7 FPS one on it fast.
They are not the default: capacity counts a key frame's wait for its detection, so a
pipeline that holds the rate on average can read below it, and drop frames.

Measuring capacity rather than output rate keeps a 7 FPS camera from looking "slow"
to a pipeline that could run at 80 FPS.  The class holds no lock: only the tracker
thread owns it.
"""

from __future__ import annotations

from collections import deque
from enum import Enum

#: ``auto`` thresholds: fast above this multiple of the reference rate (slow below 1x).
FAST_MARGIN = 1.25
#: ``auto`` without a reference rate (a batch run without ``Tracker.TargetFps``): the
#: thesis's absolute thresholds.
THESIS_FPS = (10.0, 25.0)


class Regime(str, Enum):
    SLOW = "slow"
    NORMAL = "normal"
    FAST = "fast"


def regime_thresholds(slow_fps: float | str, fast_fps: float | str,
                      reference_fps: float | None) -> tuple[float, float]:
    """``(slow, fast)`` FPS thresholds of ``Tracker.Regime.SlowFps`` / ``FastFps``.

    A number is an absolute rate; ``auto`` is relative to ``reference_fps`` (a live
    source's frame rate, else ``Tracker.TargetFps``): slow below 1x it (the pipeline
    cannot hold it), fast above :data:`FAST_MARGIN` x it, or the thesis's 10 and 25
    without one.  Raises ``ValueError`` when the two do not leave a normal band.
    """
    relative = (reference_fps, FAST_MARGIN * reference_fps) if reference_fps else THESIS_FPS
    slow = relative[0] if slow_fps == "auto" else float(slow_fps)
    fast = relative[1] if fast_fps == "auto" else float(fast_fps)
    if slow >= fast:
        raise ValueError("'Tracker.Regime.SlowFps' must be below 'Tracker.Regime.FastFps' "
                         f"({slow:g} >= {fast:g} FPS)")
    return round(slow, 3), round(fast, 3)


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
