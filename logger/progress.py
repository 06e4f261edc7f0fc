"""A progress bar for batch runs, shown only when stderr is a terminal (tqdm)."""

from __future__ import annotations

import sys
from typing import Any


class ProgressBar:
    """Counts output frames; silent when disabled or when stderr is not a TTY."""

    def __init__(self, total: int | None, enabled: bool = True, desc: str = "frames",
                 unit: str = "frame") -> None:
        self._bar: Any = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True)

    def update(self, result: Any = None, count: int = 1) -> None:
        """Count ``count`` more (one output frame, by default)."""
        if self._bar is not None:
            self._bar.update(count)
            if getattr(result, "source", None) == "dropped":
                self._bar.set_postfix_str("dropping", refresh=False)

    def note(self, text: str, postfix: str | None = None) -> None:
        """Print ``text`` as a line of its own on stderr (above the bar, when shown),
        and show ``postfix`` beside the bar."""
        if self._bar is None:
            print(text, file=sys.stderr)
            return
        self._bar.write(text, file=sys.stderr)
        if postfix is not None:
            self._bar.set_postfix_str(postfix)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
