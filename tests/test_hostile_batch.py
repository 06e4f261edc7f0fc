"""``objecttracker batch`` and a run's stop signals under hostile conditions, run as a
user would: two batches into one folder, a driver killed with SIGKILL, a source that
changed between two batches, SIGTERM / SIGINT to a Ray batch, and SIGHUP (a signal, or a
terminal really closed) to a single run and to a batch.

Each test drives the command line and checks the exit status, stderr and what is left
on disk: no ``.part`` / ``.tmp``, no lock, every folder complete or untouched (or
``incomplete`` where a run was killed, until the rerun redoes it).
"""

from __future__ import annotations

import fcntl
import os
import select
import shutil
import signal
import subprocess
import sys
import termios
import time
from pathlib import Path
from typing import Callable

import pytest

from tests.conftest import REPO_ROOT
from tests.test_bad_inputs import folder_state, no_partial_files, stderr_lines, write_avi
from tests.test_batch import FAST, batch_rows
from tests.test_cli import (SCRIPT, cli_env, frame_files, hangup_as_in_a_terminal, model_args,
                            read_yaml, run_cli, signal_after_frames)

LOCK = ".objecttracker.lock"
SOURCES = ("seqA", "seqB", "seqC")  # three names for TUD-Campus (symlinks)
WAIT = 120.0  # seconds before a wait for an event gives up (a failure, not a bound)


# -- helpers ---------------------------------------------------------------------------------

def tud_copies(tmp: Path, tud: Path) -> list[str]:
    """:data:`SOURCES` as symlinks to TUD-Campus (each a MOT sequence of 71 frames)."""
    paths = []
    for name in SOURCES:
        os.symlink(tud, tmp / name)
        paths.append(str(tmp / name))
    return paths


def start_in_session(*args: str, stderr: int | object = subprocess.PIPE) -> subprocess.Popen:
    """``objecttracker.py ARGS`` in a session (and process group) of its own, as a
    shell starts a job: the group can then be signalled as a terminal signals it."""
    return subprocess.Popen([sys.executable, SCRIPT, *args], cwd=REPO_ROOT, env=cli_env(),
                            stdout=subprocess.DEVNULL, stderr=stderr, text=True,
                            start_new_session=True, preexec_fn=hangup_as_in_a_terminal)


class Terminal:
    """A pseudo-terminal that a command runs on as its controlling terminal: closing
    it is what closing a terminal window does (SIGHUP, then ``EIO`` on every write)."""

    def __init__(self, *args: str) -> None:
        if not hasattr(termios, "TIOCSCTTY"):
            pytest.skip("no TIOCSCTTY here: cannot give a command a terminal")
        self.master, slave = os.openpty()
        self.seen = bytearray()
        self.proc = subprocess.Popen(
            [sys.executable, SCRIPT, *args], cwd=REPO_ROOT, env=cli_env(), stdin=slave,
            stdout=slave, stderr=slave, start_new_session=True,
            preexec_fn=self._take_the_terminal)
        os.close(slave)

    @staticmethod
    def _take_the_terminal() -> None:
        hangup_as_in_a_terminal()
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)

    def drain(self) -> None:
        """Read what the command wrote so far (a full terminal would block it)."""
        while self.master >= 0 and select.select([self.master], [], [], 0)[0]:
            try:
                data = os.read(self.master, 65536)
            except OSError:
                return
            if not data:
                return
            self.seen += data

    def close(self) -> None:
        """Hang the terminal up (the kernel sends SIGHUP to its session leader)."""
        self.drain()
        os.close(self.master)
        self.master = -1


def wait_until(condition: Callable[[], bool], proc: subprocess.Popen, what: str,
               terminal: Terminal | None = None) -> None:
    """Wait for ``condition`` while ``proc`` runs; fail if it ends first."""
    deadline = time.monotonic() + WAIT
    while not condition():
        if terminal is not None:
            terminal.drain()
        assert proc.poll() is None, f"ended before {what}: {proc.returncode}"
        assert time.monotonic() < deadline, f"no {what} within {WAIT:.0f} s"
        time.sleep(0.02)


def running_sources(out: Path, count: int) -> Callable[[], bool]:
    """True once ``count`` sources of :data:`SOURCES` have written 2 frame files."""
    return lambda: sum(frame_files(out / name) >= 2 for name in SOURCES) >= count


def end(proc: subprocess.Popen) -> str:
    """Stop ``proc`` and its process group if a failed assertion left them running;
    return its stderr."""
    try:
        _, stderr = proc.communicate(timeout=WAIT)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return stderr or ""


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file below ``root``: size and modification time."""
    return {p.relative_to(root).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


def children_of(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def alive(pid: int) -> bool:
    """Whether ``pid`` still runs (a zombie waiting for its reaper does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def no_locks_or_parts(out: Path) -> None:
    """Nothing of a run in progress is left below ``out``: no lock, no partial file."""
    assert not list(out.rglob(LOCK)), list(out.rglob(LOCK))
    no_partial_files(out)


def assert_stopped_batch(out: Path, status: int, reasons: tuple[str, ...]) -> dict:
    """A batch stopped by a signal: ``batch.yml`` says ``status``; every source's folder
    is complete (its run stopped cleanly, ``end_reason`` one of ``reasons``, or it
    finished) or untouched; nothing partial, no lock.  Returns the rows."""
    rows = batch_rows(out)
    assert read_yaml(out / "batch.yml")["exit_status"] == status
    stopped = 0
    for name in SOURCES:
        state = folder_state(out / name)
        assert state in ("complete", "untouched"), (name, state)
        if state == "complete":
            reason = read_yaml(out / name / "summary.yml")["end_reason"]
            assert reason in (*reasons, "end_of_stream"), (name, reason)
            stopped += reason != "end_of_stream"
    assert stopped >= 1, rows  # the signal stopped a running source
    no_locks_or_parts(out)
    return rows


def assert_report_lines(stderr: str) -> None:
    """stderr of a stopped batch: one line per source that ended, then the batch's
    line; no traceback, nothing from a library (Ray's stack, the resource tracker)."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert lines and "Traceback" not in stderr, stderr
    assert all(line.startswith("objecttracker: ") for line in lines), stderr
    assert "interrupted; report in" in lines[-1], lines[-1]


# -- 1. two batches into one output folder ---------------------------------------------------

def test_second_batch_into_a_folder_in_use_is_refused(tmp_path: Path,
                                                      tud_campus: Path) -> None:
    """While a batch runs into DIR (its process group held stopped, so that it cannot
    finish first on any machine), a second batch into DIR is refused at once: exit 2,
    one line naming DIR and that it is in use, nothing in DIR touched.  The first then
    completes with every source once."""
    out = tmp_path / "out"
    args = ["batch", *tud_copies(tmp_path, tud_campus), "--output", str(out),
            "--workers", "2", "--no-progress", *model_args(), *FAST,
            "--set", "Source.MaxFrames=20"]
    first = start_in_session(*args)
    try:
        wait_until(lambda: any(out.glob("*/frames")), first, "the first batch's runs")
        os.killpg(first.pid, signal.SIGSTOP)
        try:
            before = snapshot(out)
            second = run_cli(*args, timeout=WAIT)
            after = snapshot(out)
        finally:
            os.killpg(first.pid, signal.SIGCONT)
    finally:
        stderr = end(first)
    lines = stderr_lines(second)
    assert second.returncode == 2 and len(lines) == 1, second.stderr
    assert lines[0] == (f"objecttracker: error: output folder {out} is in use by another "
                        "objecttracker run; wait for it or choose another --output"), lines
    assert after == before  # refused before it looked at a source
    assert first.returncode == 0, stderr
    assert "3 succeeded" in stderr.splitlines()[-1], stderr
    for name, row in batch_rows(out).items():
        assert row["status"] == 0 and row["frames_out"] == 20, row
        assert folder_state(out / name) == "complete"
    no_locks_or_parts(out)


# -- 2. SIGKILL of the batch driver -------------------------------------------------------------

def test_workers_die_with_a_killed_driver_and_the_rerun_completes(tmp_path: Path,
                                                                  tud_campus: Path) -> None:
    """SIGKILL of the driver while both workers run: every process it started (the
    workers, multiprocessing's resource tracker) ends with it, its running sources'
    folders say ``incomplete``, and the immediate rerun redoes them: exit 0, each
    source complete once."""
    if not Path("/proc/self/stat").exists():
        pytest.skip("no /proc here: cannot see the driver's processes")
    out = tmp_path / "out"
    args = ["batch", *tud_copies(tmp_path, tud_campus), "--output", str(out),
            "--workers", "2", "--no-progress", *model_args(),
            "--set", "Tracker.Type=CSRT", "--set", "Source.MaxFrames=20"]
    with open(tmp_path / "driver.err", "w") as err:  # orphans would keep a pipe open
        driver = start_in_session(*args, stderr=err)
    started: list[int] = []
    try:
        wait_until(running_sources(out, 2), driver, "two running sources")
        started += children_of(driver.pid)
        assert len(started) >= 3, started  # two workers and the resource tracker
        driver.kill()
        driver.wait()
        deadline = time.monotonic() + WAIT
        while any(alive(pid) for pid in started) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not [pid for pid in started if alive(pid)], "outlived their driver"
    finally:
        if driver.poll() is None:
            driver.kill()
        for pid in started:  # what a failed assertion above left running
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    states = {name: folder_state(out / name) for name in SOURCES}
    assert list(states.values()).count("incomplete") >= 1, states

    rerun = run_cli(*args, timeout=WAIT)
    assert rerun.returncode == 0, rerun.stderr
    assert "Traceback" not in rerun.stderr and "in use" not in rerun.stderr, rerun.stderr
    rows = batch_rows(out)
    for name in SOURCES:
        assert rows[name]["status"] == (0 if states[name] != "complete" else "skipped")
        assert folder_state(out / name) == "complete"
        summary = read_yaml(out / name / "summary.yml")
        assert summary["end_reason"] == "end_of_stream" and summary["frames_out"] == 20
    no_locks_or_parts(out)


# -- 3. resume after a source changed -----------------------------------------------------------

def test_resume_runs_a_changed_source_again(tmp_path: Path, tud_campus: Path) -> None:
    """A rerun skips what is unchanged, and runs again an image folder that shrank from
    19 to 9 frames and a video rewritten with other frames, though their paths are the
    same."""
    images = tmp_path / "frames19"
    images.mkdir()
    for frame in sorted((tud_campus / "img1").glob("*.jpg"))[:19]:
        shutil.copy(frame, images / frame.name)
    write_avi(tmp_path / "clip.avi", tud_campus, frames=12)
    out = tmp_path / "out"
    args = ["batch", str(images), str(tmp_path / "clip.avi"), "--output", str(out),
            "--no-progress", *model_args(), *FAST]
    assert run_cli(*args, timeout=WAIT).returncode == 0
    again = run_cli(*args, timeout=WAIT)
    assert again.returncode == 0 and "2 skipped" in stderr_lines(again)[-1], again.stderr

    for frame in sorted(images.iterdir())[9:]:
        frame.unlink()
    write_avi(tmp_path / "clip.avi", tud_campus, frames=6)
    changed = run_cli(*args, timeout=WAIT)
    assert changed.returncode == 0, changed.stderr
    assert "2 succeeded" in stderr_lines(changed)[-1], changed.stderr
    rows = batch_rows(out)
    for name, frames in (("frames19", 9), ("clip", 6)):
        assert rows[name]["status"] == 0 and rows[name]["frames_out"] == frames, rows[name]
        assert folder_state(out / name) == "complete"
    no_locks_or_parts(out)


# -- 4. stop signals to a Ray batch -----------------------------------------------------------------

@pytest.mark.parametrize("signum, status", [
    pytest.param(signal.SIGTERM, 143, id="sigterm-ray-batch"),
    pytest.param(signal.SIGINT, 130, id="sigint-ray-batch")])
def test_stop_signal_to_a_ray_batch(signum: int, status: int, tmp_path: Path,
                                    tud_campus: Path) -> None:
    """SIGTERM (and SIGINT) to ``objecttracker batch --ray local``: Ray's own SIGTERM
    handler (a stack on stderr, exit 1) does not take over; exit 128 + signal, one
    report line, ``batch.yml`` written, the running sources stopped cleanly."""
    pytest.importorskip("ray", reason="ray is not installed in .venv: no --ray batch to "
                                      "test (the fix in pipeline/executor.py still holds)")
    out = tmp_path / "out"
    proc = start_in_session("batch", *tud_copies(tmp_path, tud_campus), "--output",
                            str(out), "--ray", "local", "--no-progress", *model_args(),
                            "--set", "Tracker.Type=CSRT")
    try:
        wait_until(running_sources(out, 1), proc, "a running source")
        proc.send_signal(signum)
    finally:
        stderr = end(proc)
    assert proc.returncode == status, stderr
    assert "SIGTERM received" not in stderr, stderr
    assert_report_lines(stderr)
    assert_stopped_batch(out, status, ("interrupted", "terminated"))


# -- 5. SIGHUP: a signal, or the terminal closed ------------------------------------------------

@pytest.mark.parametrize("how", ["sighup-mid-run", "terminal-closed-mid-run"])
def test_hangup_stops_a_run_cleanly(how: str, tmp_path: Path, tud_campus: Path) -> None:
    """SIGHUP to ``objecttracker --no-gui`` (``kill -HUP``, or its terminal closed):
    a stop like SIGTERM: exit 129, ``end_reason: hangup``, every frame file counted, no
    ``.part``, no lock.  With the terminal gone the report line has nowhere to go, and
    the status stays 129."""
    out = tmp_path / "out"
    args = ["--source", str(tud_campus), "--realtime", "--set", "Source.Fps=2",
            "--set", "Tracker.Scheduler=every_frame"]  # 35 s at least: cannot end first
    if how == "sighup-mid-run":
        returncode, stderr = signal_after_frames(args, out, signal.SIGHUP)
        lines = [line for line in stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and "Traceback" not in stderr, stderr
        assert lines[0].startswith("objecttracker: ") and "end: hangup" in lines[0], lines
    else:
        terminal = Terminal("--no-gui", "--output", str(out), *model_args(), *args)
        proc = terminal.proc
        try:
            wait_until(lambda: frame_files(out) >= 3, proc, "3 frame files", terminal)
            terminal.close()
        finally:
            end(proc)
        returncode = proc.returncode
        assert b"Traceback" not in terminal.seen, terminal.seen
    assert returncode == 129
    summary = read_yaml(out / "summary.yml")
    assert summary["end_reason"] == "hangup"
    assert summary["frames_out"] == frame_files(out) < 71
    assert folder_state(out) == "complete"
    no_locks_or_parts(out)


@pytest.mark.parametrize("how, status", [
    pytest.param("group", 129, id="sighup-batch"),
    pytest.param("terminal", 129, id="terminal-closed-batch"),
    pytest.param("driver", 143, id="sigterm-pool-batch")])
def test_hangup_stops_a_batch_cleanly(how: str, status: int, tmp_path: Path,
                                      tud_campus: Path) -> None:
    """SIGHUP to a batch on the pool: to its whole process group (what a shell does
    when its terminal closes), or its terminal really closed; and SIGTERM to its driver
    alone, which must keep working.  Exit 129 (143), ``batch.yml`` written, the running
    sources stopped cleanly (``hangup`` where the workers got the SIGHUP themselves),
    no ``.part``, no lock, no process left."""
    out = tmp_path / "out"
    args = ["batch", *tud_copies(tmp_path, tud_campus), "--output", str(out),
            "--workers", "2", *model_args(), "--set", "Tracker.Type=CSRT"]
    terminal = Terminal(*args) if how == "terminal" else None
    proc = terminal.proc if terminal else start_in_session(*args, "--no-progress")
    try:
        wait_until(running_sources(out, 2), proc, "two running sources", terminal)
        if terminal:
            terminal.close()
        elif how == "group":
            os.killpg(proc.pid, signal.SIGHUP)
        else:
            proc.send_signal(signal.SIGTERM)
    finally:
        stderr = end(proc)
    assert proc.returncode == status, stderr
    if terminal:
        assert b"Traceback" not in terminal.seen, terminal.seen
    else:
        assert_report_lines(stderr)
    reasons = ("hangup",) if how == "group" else ("interrupted",)
    rows = assert_stopped_batch(out, status, reasons)
    assert sum(row["status"] in (129, 130) for row in rows.values()) == 2, rows
