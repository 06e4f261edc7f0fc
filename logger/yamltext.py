"""Block-style YAML text of a record, the text ``yaml.safe_dump(record, sort_keys=False)``
writes, without PyYAML's pure-Python representer.

A frame record goes out on every frame; PyYAML spends ~0.35 ms on one (its representer
and resolver walk every value in Python, even with the libyaml emitter), which on a
2-core machine is CPU the detector and trackers need. :func:`block_yaml` writes the
same text directly for the values frame records hold, and declines (``None``) for
anything where PyYAML's choices are subtle, so the caller falls back to PyYAML and the
text is PyYAML's either way:

* mappings with string or integer keys, in their order; lists of scalars, mappings or lists,
  indented as PyYAML does (a list under a key starts at the key's column, a list in a
  list starts on its dash's line); empty ones as ``{}`` / ``[]``;
* ``None``, ``bool``, ``int`` and ``float`` (PyYAML's spelling: ``repr``, ``.inf``,
  ``.nan``, ``1.0e-05``);
* strings that PyYAML writes plain: a letter, then letters, digits, ``_ . -`` and
  single inner spaces, not one of YAML 1.1's boolean or null words, short enough
  that no line reaches PyYAML's 80-column wrap.

Everything else (quoted strings, numpy scalars, tuples, subclasses of
``dict``, ``list`` or ``str``, other types) returns ``None``.
"""

from __future__ import annotations

import math
import re
from typing import Any, Mapping

_PLAIN = re.compile(r"[A-Za-z][A-Za-z0-9_.\-]*(?: [A-Za-z0-9_.\-]+)*\Z")
#: YAML 1.1 words PyYAML's resolver reads as booleans or null: quoted when strings.
_RESERVED = frozenset("yes Yes YES no No NO true True TRUE false False FALSE on On ON "
                      "off Off OFF null Null NULL".split())
#: Longest line written plain: PyYAML folds a plain scalar with spaces past column 80.
_MAX_LINE = 76


class _Declined(Exception):
    """A value :func:`block_yaml` leaves to PyYAML."""


def _scalar(value: Any, column: int) -> str:
    """``value`` as a plain YAML scalar that starts at ``column``."""
    if value is None:
        return "null"
    kind = type(value)
    if kind is bool:
        return "true" if value else "false"
    if kind is int:
        return str(value)
    if kind is float:
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value).lower()
        return text.replace("e", ".0e", 1) if "." not in text and "e" in text else text
    if kind is str and _PLAIN.match(value) and value not in _RESERVED \
            and column + len(value) <= _MAX_LINE:
        return value
    raise _Declined


def _mapping(record: Mapping[Any, Any], indent: int, lines: list[str],
             first_prefix: str | None = None) -> None:
    """Append ``record``'s lines at ``indent``; the first line may carry a ``- `` prefix
    (a mapping as a list item) instead of the indentation."""
    pad = " " * indent
    for number, (key, value) in enumerate(record.items()):
        if type(key) is not str and type(key) is not int:
            raise _Declined
        lead = first_prefix if number == 0 and first_prefix is not None else pad
        name = _scalar(key, indent)
        column = indent + len(name) + 2
        kind = type(value)
        if kind is dict:
            if not value:
                lines.append(f"{lead}{name}: {{}}")
            else:
                lines.append(f"{lead}{name}:")
                _mapping(value, indent + 2, lines)
        elif kind is list:
            if not value:
                lines.append(f"{lead}{name}: []")
            else:
                lines.append(f"{lead}{name}:")
                _sequence(value, indent, lines)
        else:
            lines.append(f"{lead}{name}: {_scalar(value, column)}")


def _sequence(items: list[Any], indent: int, lines: list[str],
              first_prefix: str | None = None) -> None:
    """Append a block sequence whose dashes stand at ``indent``; the first line may
    carry a ``- `` prefix (a list as a list item: ``- - 1``)."""
    pad = " " * indent
    for number, item in enumerate(items):
        lead = (first_prefix if number == 0 and first_prefix is not None else pad) + "- "
        kind = type(item)
        if kind is dict and item:
            _mapping(item, indent + 2, lines, first_prefix=lead)
        elif kind is list and item:
            _sequence(item, indent + 2, lines, first_prefix=lead)
        elif kind is dict or kind is list:
            lines.append(f"{lead}{'{}' if kind is dict else '[]'}")
        else:
            lines.append(f"{lead}{_scalar(item, indent + 2)}")


def block_yaml(record: Mapping[str, Any]) -> str | None:
    """``record`` (a ``dict``) as PyYAML's block-style text, or ``None`` where this
    writer leaves the choice to PyYAML (see the module docstring)."""
    if type(record) is not dict:
        return None
    if not record:
        return "{}\n"
    lines: list[str] = []
    try:
        _mapping(record, 0, lines)
    except _Declined:
        return None
    return "\n".join(lines) + "\n"
