"""Run a benchmark and keep what it prints as a generated docs file.

    python -m bench.report docs/results/NAME.md bench.MODULE [ARGS ...]

Runs ``python -m bench.MODULE ARGS`` from the clone (its progress on stderr passes
through), and writes its standard output to ``docs/results/NAME.md`` headed by this
command and the date (:func:`objecttracker.logger.writers.write_report`), so the docs
link measured figures instead of retyping them.  Exits with the benchmark's status;
a failed benchmark writes nothing.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Sequence

from bench.common import REPO_ROOT

PROG = "bench.report"


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) < 2 or not args[1].startswith("bench.") or not args[0].endswith(".md"):
        print(f"usage: python -m {PROG} docs/results/NAME.md bench.MODULE [ARGS ...]",
              file=sys.stderr)
        return 2
    path, module, rest = Path(args[0]), args[1], args[2:]
    done = subprocess.run([sys.executable, "-m", module, *rest], cwd=REPO_ROOT,
                          stdout=subprocess.PIPE, text=True)
    sys.stdout.write(done.stdout)
    if done.returncode != 0:
        print(f"{PROG}: {module} exited {done.returncode}; {path} not written",
              file=sys.stderr)
        return done.returncode
    from objecttracker.logger.writers import write_report

    write_report(path, module, PROG, args, done.stdout)
    print(f"{PROG}: written {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
