"""The command line's exit statuses and its one-line argument errors.

Errors themselves live in :mod:`objecttracker.core.errors`; this module is where the
commands map them to a status.
"""

from __future__ import annotations

import argparse
from typing import NoReturn

from objecttracker.core.errors import MAX_LINE_BYTES, one_line

#: The command's exit statuses: done; failed (internal error, a source that broke
#: mid-run, a stall, every detection failed); bad input; then 128 + the signal that
#: stopped the run cleanly: SIGHUP (the terminal closed), Ctrl-C, SIGTERM.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_SIGHUP, EXIT_SIGINT, EXIT_SIGTERM = 129, 130, 143


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad command line in one line, exit 2 (usage: ``--help``)."""

    def error(self, message: str) -> NoReturn:
        line = one_line(f"{self.prog}: error: {message}", MAX_LINE_BYTES - len(" (see --help)"))
        self.exit(EXIT_BAD_INPUT, f"{line} (see --help)\n")
