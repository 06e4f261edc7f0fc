"""YAML text from a person or a damaged file, checked before anything is built from it.

One walk over the parser's events, no recursion and no nodes, refuses what would make
building or formatting the value explode: nesting deeper than :data:`MAX_YAML_DEPTH`
and (where the file has no use for them) aliases, the "billion laughs".  The config
(:func:`objecttracker.pipeline.config.load_yaml`), the replay and every reader of a
file objecttracker wrote use it; objecttracker never writes an anchor.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from objecttracker.core.errors import ConfigError, UserError

MAX_YAML_DEPTH = 32  # nesting of a config file or --set value (the schema needs 4)


def check_yaml_depth(text: str, origin: str, limit: int = MAX_YAML_DEPTH, *,
                     refuse_aliases: bool = False, what: str = "a config") -> None:
    """Refuse YAML nested deeper than ``limit`` before it is composed (the composer
    recurses once per level, so ``[[[[...]]]]`` 10000 deep would be a RecursionError),
    and with ``refuse_aliases`` any YAML alias (``*a``): nine levels of aliases to lists
    of nine (the "billion laughs", 484 bytes) are 9^9 strings once expanded, gigabytes
    and minutes of any code that walks or formats the value, and neither a config nor
    a file objecttracker writes (``what`` names it) has a use for one.  The parser's events are read in a loop, without recursion, and never
    built into nodes."""
    depth = 0
    for event in yaml.parse(text):
        if refuse_aliases and isinstance(event, yaml.AliasEvent):
            raise ConfigError(f"{origin}: line {event.start_mark.line + 1}: YAML aliases "
                              f"are not allowed in {what} (*{event.anchor[:40]})")
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > limit:
                raise ConfigError(f"{origin}: line {event.start_mark.line + 1}: YAML nested "
                                  f"deeper than {limit} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def read_own_yaml(path: str | Path) -> Any:
    """The value of a YAML file objecttracker wrote (a summary, a frame file), checked
    as :func:`check_yaml_depth` with aliases refused; :class:`UserError` (one line
    naming the file) if it cannot be read, is not UTF-8 or is not YAML."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise UserError(f"cannot read {path}: {exc.strerror or exc}") from None
    try:
        check_yaml_depth(text, str(path), refuse_aliases=True, what="a run's file")
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}:" if mark is not None else ""
        raise UserError(f"{path}:{where} invalid YAML: "
                        f"{getattr(exc, 'problem', None) or exc}") from None
