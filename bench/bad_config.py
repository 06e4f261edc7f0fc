"""How fast and how briefly the command line refuses hostile input.

    python -m bench.bad_config [--timeout 30]

Runs ``objecttracker.py --no-gui`` on each hostile input below (made in a temporary
folder: a YAML alias bomb, a 100 KB value, a FIFO or a device as the model or the
source, a 10,000-level nesting, a 2 MiB config, a 1 GB printf field, ...) and prints,
per case, the exit status, the wall time to exit, the process's peak RSS and the bytes
of its stderr line.  The contract: exit 2, one line of at most 300 bytes, at once (the
issue's goal: no start-up over 2 s on any bad config).  A case still running after
``--timeout`` seconds is killed and shown as such.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

from bench.common import EXIT_OK, REPO_ROOT, positive_int

PROG = "bench.bad_config"
#: "Billion laughs" as one flow sequence: 9 anchors, each 9 aliases of the one before
#: (9^9 scalars once expanded, from under 500 bytes).
ALIAS_BOMB = "[&a [" + ", ".join(["x"] * 9) + "], " + ", ".join(
    f"&{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9) + "]" for i in range(8)) + "]"


def _file(tmp: Path, name: str, text: str) -> str:
    (tmp / name).write_text(text, encoding="utf-8")
    return str(tmp / name)


def _fifo(tmp: Path, name: str) -> str:
    os.mkfifo(tmp / name)
    return str(tmp / name)


#: case -> the command-line arguments it adds, given the temporary folder.
CASES: dict[str, Callable[[Path], list[str]]] = {
    "wrong type (baseline)": lambda tmp: ["--set", "Tracker.Interval=abc"],
    "alias bomb as Tracker.Interval (file)": lambda tmp: [_file(
        tmp, "bomb.yml", f"Tracker:\n  Interval: {ALIAS_BOMB}\n")],
    "alias bomb as Network.Classes (--set)": lambda tmp: [
        "--set", f"Network.Classes={ALIAS_BOMB}"],
    "100 KB Tracker.Type": lambda tmp: ["--set", "Tracker.Type=" + "K" * 100_000],
    "10,000-level nesting (file)": lambda tmp: [_file(
        tmp, "deep.yml", "Network:\n  Classes: " + "[" * 10_000 + "]" * 10_000 + "\n")],
    "2 MiB config": lambda tmp: [_file(tmp, "huge.yml", "# x\n" * (512 * 1024))],
    "config is a FIFO": lambda tmp: [_fifo(tmp, "config.yml")],
    "model is a FIFO": lambda tmp: ["--set", f"Network.Model={_fifo(tmp, 'model.onnx')}"],
    "model is /dev/zero": lambda tmp: ["--set", "Network.Model=/dev/zero"],
    "source is a FIFO named .avi": lambda tmp: ["--source", _fifo(tmp, "clip.avi")],
    "source is /dev/zero": lambda tmp: ["--source", "/dev/zero"],
    "pattern with a 999999999-digit field": lambda tmp: [
        "--source", str(tmp / "img" / "%0999999999d.jpg")],
    "unknown class": lambda tmp: ["--set", "Network.Classes=[unicorn]"],
    "10^40 as Source.MaxFrames": lambda tmp: ["--set", "Source.MaxFrames=" + "1" + "0" * 40],
}


def run_case(args: list[str], out: Path, timeout: float) -> tuple[str, float, float, int]:
    """``(exit status or 'killed', seconds, peak RSS MiB, longest stderr line bytes)``."""
    with tempfile.TemporaryFile() as err:
        started = time.monotonic()
        proc = subprocess.Popen([sys.executable, "objecttracker.py", "--no-gui", "--output",
                                 str(out), *args], cwd=REPO_ROOT,
                                stdout=subprocess.DEVNULL, stderr=err)
        while True:  # os.wait4, not Popen.wait: it gives this child's own peak RSS
            pid, code, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                status = str(os.waitstatus_to_exitcode(code))
                break
            if time.monotonic() - started > timeout:
                proc.kill()
                _, _, usage = os.wait4(proc.pid, 0)
                status = "killed"
                break
            time.sleep(0.01)
        seconds = time.monotonic() - started
        proc.returncode = 0  # reaped above
        err.seek(0)
        lines = [line for line in err.read().splitlines() if line.strip()]
    return status, seconds, usage.ru_maxrss / 1024, max(map(len, lines), default=0)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--timeout", type=positive_int, default=30,
                        help="seconds before a case is killed (default 30)")
    args = parser.parse_args(argv)
    print("| input | exit | seconds | peak RSS MiB | longest stderr line, bytes |")
    print("|---|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as scratch:
        for number, (name, build) in enumerate(CASES.items()):
            tmp = Path(scratch) / str(number)
            tmp.mkdir()
            status, seconds, peak, width = run_case(build(tmp), tmp / "out", args.timeout)
            print(f"| {name} | {status} | {seconds:.2f} | {peak:.0f} | {width} |", flush=True)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
