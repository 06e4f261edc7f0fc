"""Errors that mean "the user's input is wrong", as opposed to a bug.

Every layer raises :class:`UserError` for bad paths, bad models and bad settings; the
message is one line that names the problem.  How a caller reports it is its own
business: the command line prints it without a traceback and maps it to an exit status
(:mod:`objecttracker.pipeline.exits`), a library user catches it.
"""

from __future__ import annotations

__all__ = ["UserError", "ConfigError"]


class UserError(Exception):
    """A problem with the user's input (file, model, setting), told in one line."""


class ConfigError(UserError):
    """An invalid configuration key or value; the message names the key and the file."""
