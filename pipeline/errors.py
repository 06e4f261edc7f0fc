"""Errors that mean "the user's input is wrong", as opposed to a bug.

The command line prints a :class:`UserError` as one line (no traceback) and exits
with status 2; every module raises it for bad paths, bad models and bad settings.
"""

from __future__ import annotations

import argparse
from typing import NoReturn

#: The command's exit statuses: done; failed (internal error, a source that broke
#: mid-run, a stall, every detection failed); bad input; Ctrl-C; SIGTERM.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143


class UserError(Exception):
    """A problem with the user's input (file, model, setting); shown as one line, exit 2."""


class ConfigError(UserError):
    """An invalid configuration key or value; the message names the key and the file."""


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad command line in one line, exit 2 (usage: ``--help``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")
