"""Run many independent jobs on a local process pool or a Ray cluster: one code path.

Used by ``objecttracker batch`` (:mod:`objecttracker.pipeline.batch`, one job per source) and by
``evaluation.sweep`` (one job per configuration and sequence).  A job's failure (it
raises, or its worker dies) becomes its result through ``on_error``; it never stops the
other jobs.  A job is a picklable
value; ``function(job)`` runs it in a worker and returns a picklable result.

* **Pool** (default): spawned worker processes (no forked threads), ``workers`` of them.
  Idle workers ignore the terminal's SIGINT and SIGHUP (the driver relays a stop); a
  job that wants a clean stop installs
  :class:`~objecttracker.pipeline.signals.StopSignals` itself (:func:`interruptible`).
  A worker dies with its driver, SIGKILL included (:func:`_die_with`): no orphan goes
  on writing into a folder that a rerun wants.
* **Ray** (``ray``: ``auto`` joins a running cluster, ``local`` starts a private one,
  else an address such as ``ray://head:10001``; an already initialised Ray is used as it
  is): one task per job with ``threads`` CPUs.  Workers import this repository: every
  node needs it, its virtual environment and the data at the same paths.

On Ctrl-C / SIGTERM / SIGHUP in the driver (:class:`~objecttracker.pipeline.signals.Interrupted` from the
driver's ``signals``, checked while it waits, or ``KeyboardInterrupt``) no new job starts, the running jobs are asked to
stop (SIGINT to the pool's workers, ``ray.cancel`` on Ray) and are waited for, their
results are kept, and the interrupt is re-raised with :attr:`Interrupt.results`.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import active_children, get_context
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TypeVar

from objecttracker.core.errors import UserError, shown
from objecttracker.core.extras import require
from objecttracker.pipeline.exits import EXIT_FAILED
from objecttracker.pipeline.signals import SIGNAL_POLL, Interrupted, StopSignals

REPO = Path(__file__).resolve().parents[1]
STOP_WAIT = 15.0  # seconds a cancelled Ray task gets to end before it is given up
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>: the signal a process gets when its parent dies
ORPHAN_POLL = 0.5  # seconds between two looks at the parent, where prctl is missing
#: The signals a terminal sends to its whole process group (Ctrl-C, closing it): the
#: driver handles them and stops the running jobs itself, so pool processes ignore
#: them while idle (a job takes them over: :func:`interruptible`).
TERMINAL_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGHUP")
                         if hasattr(signal, name))

J = TypeVar("J")
R = TypeVar("R")


class Interrupt(Exception):
    """The driver was interrupted; ``results`` are those of the jobs that ended, and
    ``cause`` the interrupt (re-raise it after saving the results)."""

    def __init__(self, results: list[Any], cause: BaseException) -> None:
        super().__init__(str(cause))
        self.results, self.cause = results, cause


class NotStarted(Exception):
    """A job that a pool worker took only after the driver was interrupted."""


_STOPPING: Any = None  # in a pool worker: the driver's "stop" event


def _init_worker(stopping: Any, driver: int) -> None:
    """Pool initializer: an idle worker must not die of the terminal's Ctrl-C or
    hang-up, a job taken after an interrupt must not start, and the worker must not
    outlive ``driver`` (the pid of the process that runs the pool)."""
    global _STOPPING
    _STOPPING = stopping
    for signum in TERMINAL_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # blocked since its start (see _run_pool)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, TERMINAL_SIGNALS)
    _die_with(driver)


@contextmanager
def _terminal_signals_blocked() -> Iterator[None]:
    """:data:`TERMINAL_SIGNALS` blocked in the calling thread (where POSIX), and so in
    the processes it starts meanwhile; the previous mask comes back after."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, TERMINAL_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _die_with(driver: int) -> None:
    """End this process at once when ``driver``, its parent, ends, however it ends.

    A driver killed with SIGKILL cannot stop its workers; left alone they would finish
    their jobs (and those already queued to them) while a rerun starts, holding the
    output folders it wants.  On Linux the kernel kills the worker (``prctl
    PR_SET_PDEATHSIG``; it fires when the thread that started the worker ends: the one
    iterating :func:`run_jobs`, which outlives every job); elsewhere a daemon thread
    watches the parent pid.  A worker killed so leaves its folder ``incomplete``, which
    the next run clears and redoes."""
    if not _kill_on_parent_death():
        threading.Thread(target=_watch_parent, args=(driver,), name="watch-driver",
                         daemon=True).start()
    if os.getppid() != driver:  # the driver ended before the line above took effect
        os._exit(EXIT_FAILED)


def _kill_on_parent_death() -> bool:
    """Ask the Linux kernel for SIGKILL when the parent ends; whether it took."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # no libc symbols, no prctl
        return False


def _watch_parent(driver: int) -> None:
    """End the process as soon as its parent is no longer ``driver`` (it was re-parented)."""
    while os.getppid() == driver:
        time.sleep(ORPHAN_POLL)
    os._exit(EXIT_FAILED)


def interruptible(function: Callable[[J, StopSignals], R]) -> Callable[[J], R]:
    """``function(job, signals)`` with stop signals handled as the command line does
    (used by jobs that run a pipeline: a Ctrl-C stops it cleanly)."""
    return _Interruptible(function)


class _Interruptible:
    """Picklable wrapper of :func:`interruptible` (a module-level function inside)."""

    def __init__(self, function: Callable[[Any, StopSignals], Any]) -> None:
        self.function = function

    def __call__(self, job: Any) -> Any:
        with StopSignals(respect_ignored=False) as signals:
            # The handlers first, then the check: the driver sets the event before it
            # sends SIGINT, so a job either sees the event or catches the signal.
            if _STOPPING is not None and _STOPPING.is_set():
                raise NotStarted()
            return self.function(job, signals)


ErrorResult = Callable[[Any, BaseException], Any]  # (job, what went wrong) -> its result


def _reraise(job: Any, exc: BaseException) -> Any:
    raise exc


def run_jobs(function: Callable[[J], R], jobs: Sequence[J], *, workers: int = 1,
             ray: str | None = None, threads: int = 1,
             signals: StopSignals | None = None,
             on_error: Callable[[J, BaseException], R] = _reraise) -> Iterator[R]:
    """The results of ``function`` over ``jobs``, in the order they finish.

    ``ray`` is ``None`` for the local pool (``workers`` processes), else as in the module
    docstring; ``threads`` is the CPUs each Ray task asks for.  ``signals``: the
    driver's :class:`StopSignals`, checked while it waits.  ``on_error(job, exc)`` turns
    a job that raised, or whose worker died (``BrokenProcessPool``: then every job still
    on that pool), into its result; by default the error propagates.
    """
    if not jobs:
        return iter(())
    if ray is None and not ray_initialised():
        return _run_pool(function, jobs, workers, signals, on_error)
    return _run_ray(function, jobs, ray, threads, signals, on_error)


def _check(signals: StopSignals | None) -> None:
    if signals is not None:
        signals.check()


def _outcome(future: Future, job: Any, on_error: ErrorResult) -> Any:
    """A finished future's result, or ``on_error``'s for its failure."""
    try:
        return future.result()
    except Exception as exc:  # noqa: BLE001 - the job's own failure, or its worker's
        return on_error(job, exc)


def _run_pool(function: Callable[[J], R], jobs: Sequence[J], workers: int,
              signals: StopSignals | None, on_error: ErrorResult) -> Iterator[R]:
    context = get_context("spawn")
    # The processes started here (the workers, in submit; multiprocessing's resource
    # tracker, for the pool's locks) inherit a blocked mask: a Ctrl-C or hang-up sent
    # to the process group meanwhile waits, instead of killing a worker before its
    # initializer ignores it, or the tracker, which ignores only SIGINT and SIGTERM
    # (the standard library then warns on stderr that it "died unexpectedly").  The
    # driver gets its signals when it unblocks them.
    with _terminal_signals_blocked():
        stopping = context.Event()  # its lock starts the tracker
        pool = ProcessPoolExecutor(max_workers=max(1, min(workers, len(jobs))),
                                   mp_context=context, initializer=_init_worker,
                                   initargs=(stopping, os.getpid()))
        job_of: dict[Future, J] = {pool.submit(function, job): job for job in jobs}
    pending: set[Future] = set(job_of)
    done_results: list[R] = []
    try:
        while pending:
            _check(signals)
            done, pending = wait(pending, timeout=SIGNAL_POLL, return_when=FIRST_COMPLETED)
            for future in done:
                result = _outcome(future, job_of[future], on_error)
                done_results.append(result)
                yield result
    except BaseException as exc:
        if not _is_interrupt(exc):
            pool.shutdown(wait=True, cancel_futures=True)
            raise
        stopping.set()  # before the signal (see _Interruptible)
        for future in pending:
            future.cancel()  # those not handed to a worker yet
        for child in active_children():  # the running jobs stop cleanly
            if child.pid:
                try:
                    os.kill(child.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        for future in pending:
            if future.cancelled():
                continue
            try:
                done_results.append(future.result())
            except NotStarted:
                pass
            except Exception as failed:  # noqa: BLE001 - a job that failed as it stopped
                done_results.append(on_error(job_of[future], failed))
        pool.shutdown(wait=True)
        # Nothing may keep the pool's queues alive (the interrupt's traceback would):
        # their semaphores are released when they are collected, before the command's
        # os._exit, or the resource tracker warns about them on stderr.
        del pool, stopping, job_of
        raise Interrupt(done_results, exc.with_traceback(None)) from None
    pool.shutdown(wait=True)


def _is_interrupt(exc: BaseException) -> bool:
    return isinstance(exc, (KeyboardInterrupt, Interrupted))


def ray_initialised() -> bool:
    """Whether the caller has started Ray in this process (``ray.init``): then jobs go
    to it."""
    ray = sys.modules.get("ray")
    return bool(ray is not None and ray.is_initialized())


def _apply(function: Callable[[J], R], job: J) -> R:
    """A Ray task: ``function(job)`` (Ray wants a plain function, and ``function`` may be
    a callable object such as :func:`interruptible`'s)."""
    return function(job)


def _run_ray(function: Callable[[J], R], jobs: Sequence[J], address: str | None,
             threads: int, signals: StopSignals | None,
             on_error: ErrorResult) -> Iterator[R]:
    ray = require("ray", "--ray")
    started_here = False
    if not ray.is_initialized():
        try:
            ray.init(address=None if address in (None, "local") else address,
                     include_dashboard=False, log_to_driver=False,
                     logging_level=logging.WARNING)  # not Ray's "Connecting to ..." lines
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise UserError(f"cannot join the Ray cluster {shown(address)}: "
                            f"{' '.join(str(exc).split())[:200]}") from None
        started_here = True
    if signals is not None:
        signals.reinstall()  # ray.init replaced the SIGTERM handler with its own
    largest = max((node.get("Resources", {}).get("CPU", 0.0) for node in ray.nodes()
                   if node.get("Alive")), default=0.0)
    if threads > largest:
        if started_here:
            ray.shutdown()
        raise UserError(f"each task asks for {threads} CPUs (--threads) but the largest "
                        f"Ray node has {largest:g}: the tasks could never start")
    # The tasks' workers import this repository (also when the caller started Ray).
    env = {"env_vars": {"PYTHONPATH": os.pathsep.join(
        [str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)}}
    results: list[R] = []
    try:
        remote = ray.remote(num_cpus=threads, max_retries=0, runtime_env=env)(_apply)
        job_of = {remote.remote(function, job): job for job in jobs}
        pending = list(job_of)
        try:
            while pending:
                _check(signals)
                done, pending = ray.wait(pending, num_returns=1, timeout=SIGNAL_POLL)
                for ref in done:
                    try:
                        result = ray.get(ref)
                    except Exception as failed:  # noqa: BLE001 - the task or its worker
                        result = on_error(job_of[ref], failed)
                    results.append(result)
                    yield result
        except BaseException as exc:
            if not _is_interrupt(exc):
                for ref in pending:
                    ray.cancel(ref)
                raise
            for ref in pending:
                ray.cancel(ref)  # a KeyboardInterrupt in the running task: a clean stop
            for ref in pending:
                try:
                    results.append(ray.get(ref, timeout=STOP_WAIT))
                except Exception:  # noqa: BLE001 - cancelled before or while running
                    pass
            raise Interrupt(results, exc.with_traceback(None)) from None
    finally:
        if started_here:
            ray.shutdown()
