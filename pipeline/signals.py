"""Ctrl-C, SIGTERM and SIGHUP as one clean stop, wherever they arrive.

Python runs a signal handler in the main thread between two bytecodes, so an exception
raised from it can land anywhere: inside a model load (reported as a bad model), in the
middle of an import, inside ``threading.Condition.wait`` (whose lock is then never
taken back), or while the pipeline joins its threads (the process then exits with stage
threads still inside OpenCV, and C++ ``terminate`` aborts it).  So the handlers of
:class:`StopSignals` never raise: they only record the signal, and the program acts on
it where it can stop cleanly, at :meth:`StopSignals.check`:

- between the start-up steps (opening the source, loading the model, the folder);
- in the pipeline's consumer loop between two frames, polled every
  :data:`SIGNAL_POLL` seconds while it waits for the next result;
- in the batch driver, polled the same way while it waits for its jobs.

Every signal after the first makes the stop :attr:`StopSignals.hurried`: the stages get
a shorter grace before they are abandoned.  The first signal decides the exit status,
128 + its number: 130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP (the terminal was
closed: a stop like SIGTERM, not the default action that kills the run mid-frame and
leaves its folder ``incomplete``).
"""

from __future__ import annotations

import signal
import threading
from types import FrameType

from objecttracker.pipeline.exits import EXIT_SIGHUP, EXIT_SIGINT, EXIT_SIGTERM

SIGNAL_POLL = 0.1  # seconds between two checks while waiting

#: The signals that stop a run, with the ``end_reason`` and exit status of each
#: (SIGHUP where the platform has it).
STOP_SIGNALS = {signal.SIGINT: ("interrupted", EXIT_SIGINT),
                signal.SIGTERM: ("terminated", EXIT_SIGTERM)} | (
    {signal.SIGHUP: ("hangup", EXIT_SIGHUP)} if hasattr(signal, "SIGHUP") else {})


class Interrupted(BaseException):
    """A stop signal arrived (a ``BaseException``, like ``KeyboardInterrupt``, so that no
    ``except Exception`` in a library turns it into another error)."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.reason, self.exit_status = STOP_SIGNALS.get(signum, STOP_SIGNALS[signal.SIGINT])
        super().__init__(self.reason)


class StopSignals:
    """Handlers for :data:`STOP_SIGNALS` while a run is set up, runs and finishes.

    Use as a context manager around the whole command; the previous handlers come back
    on exit, unless ``restore`` is false: a process about to end keeps these handlers
    (which then only count), so that a late second signal cannot kill it during the
    interpreter's shutdown.  Outside the main thread (where Python cannot install
    handlers) it does nothing, and :meth:`check` only reports what was recorded.  A signal the parent set to be ignored (``nohup``, a background job)
    stays ignored, unless ``respect_ignored`` is false (a pool worker ignores SIGINT
    only while it is idle).
    """

    def __init__(self, restore: bool = True, respect_ignored: bool = True) -> None:
        self.first: int | None = None  # the first signal received
        self.count = 0
        self.restore = restore
        self.respect_ignored = respect_ignored
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in STOP_SIGNALS:
                if not (self.respect_ignored and signal.getsignal(signum) is signal.SIG_IGN):
                    self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def reinstall(self) -> None:
        """Take the handlers back from a library that replaced them (``ray.init`` puts
        in its own SIGTERM handler, which prints a stack and exits 1): the signals this
        object handles are again only recorded."""
        if threading.current_thread() is threading.main_thread():
            for signum in self._previous:
                signal.signal(signum, self._handle)

    def __exit__(self, *exc: object) -> None:
        if self.restore:
            for signum, previous in self._previous.items():
                signal.signal(signum, previous)  # type: ignore[arg-type]
            self._previous.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1  # only recorded: check() raises it where stopping is safe
        if self.first is None:
            self.first = signum

    @property
    def hurried(self) -> bool:
        """A second signal arrived: the user wants the stop to be quick."""
        return self.count >= 2

    def check(self) -> None:
        """Raise :class:`Interrupted` if a signal arrived (a checkpoint)."""
        if self.first is not None:
            raise Interrupted(self.first)
