"""Errors that mean "the user's input is wrong", as opposed to a bug.

The command line prints a :class:`UserError` as one line (no traceback) and exits
with status 2; every module raises it for bad paths, bad models and bad settings.
"""

from __future__ import annotations


class UserError(Exception):
    """A problem with the user's input (file, model, setting); shown as one line, exit 2."""


class ConfigError(UserError):
    """An invalid configuration key or value; the message names the key and the file."""
