"""A progress bar for batch runs, shown only when stderr is a terminal (tqdm)."""

from __future__ import annotations

import sys
from typing import Any


class ProgressBar:
    """Counts output frames; silent when disabled or when stderr is not a TTY."""

    def __init__(self, total: int | None, enabled: bool = True, desc: str = "frames") -> None:
        self._bar: Any = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit="frame", dynamic_ncols=True)

    def update(self, result: Any = None) -> None:
        if self._bar is not None:
            self._bar.update(1)
            if getattr(result, "source", None) == "dropped":
                self._bar.set_postfix_str("dropping", refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
