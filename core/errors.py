"""Errors that mean "the user's input is wrong", as opposed to a bug.

Every layer raises :class:`UserError` for bad paths, bad models and bad settings; the
message is one line that names the problem.  How a caller reports it is its own
business: the command line prints it without a traceback and maps it to an exit status
(:mod:`objecttracker.pipeline.exits`), a library user catches it.
"""

from __future__ import annotations

import re
import reprlib
from typing import Any

from objecttracker.core.paths import is_utf8

__all__ = ["UserError", "ConfigError", "shown", "printable", "one_line", "MAX_LINE_BYTES"]

#: The longest error line objecttracker prints (bytes of UTF-8), whatever the input.
MAX_LINE_BYTES = 300
_VALUE_CHARS = 60  # the most of one value an error message shows
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")

class _Bounded(reprlib.Repr):
    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 200:  # past 60 digits, perhaps past Python's 4300-digit str limit
            return f"<int of {x.bit_length()} bits>"
        return super().repr_int(x, level)


_REPR = _Bounded()
_REPR.maxstring = _REPR.maxother = _VALUE_CHARS
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 6
_REPR.maxlevel = 3


def shown(value: Any) -> str:
    """``repr(value)`` cut to a few dozen characters *while it is built*: a value from
    the user (a 100 KB string, a list an alias bomb expanded to 2 GB) is never formatted
    whole.  What every error message uses to show a value."""
    return _REPR.repr(value)


def printable(text: str) -> str:
    """``text`` with what UTF-8 cannot hold written as backslash escapes: a path that is
    not UTF-8 (Python keeps its byte ``0xff`` as the surrogate ``\\udcff``) shows as
    ``\\xff``.  Text that is UTF-8 already comes back as it is (the common case, one
    check)."""
    if is_utf8(text):
        return text
    try:
        return text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # a lone surrogate that is no escaped byte
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


def one_line(text: str, limit: int = MAX_LINE_BYTES) -> str:
    """``text`` as one line of at most ``limit`` UTF-8 bytes: control characters (a
    newline in a path) and bytes that are not UTF-8 escaped, the end cut with ``…``."""
    text = _CONTROL.sub(lambda m: repr(m.group())[1:-1], printable(text))
    if len(text.encode("utf-8")) <= limit:
        return text
    return text.encode("utf-8")[:limit - 3].decode("utf-8", "ignore") + "…"


class UserError(Exception):
    """A problem with the user's input (file, model, setting), told in one line: the
    message is made one line here, whoever raises, short enough that a program's
    "prog: error: " prefix keeps the printed line within :data:`MAX_LINE_BYTES`."""

    def __init__(self, message: object = "") -> None:
        super().__init__(one_line(str(message), MAX_LINE_BYTES - 44))


class ConfigError(UserError):
    """An invalid configuration key or value; the message names the key and the file."""
