"""Small pieces every benchmark command shares."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from objecttracker.core.assets import MODEL_NAME, VIDEO_NAME, asset_dir

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"
DEFAULT_SOURCE = asset_dir() / VIDEO_NAME  # objecttracker fetch-assets (scripts/setup.sh)
DEFAULT_MODEL = asset_dir() / MODEL_NAME
EXIT_OK, EXIT_BAD_INPUT = 0, 2


class BenchError(Exception):
    """Bad input to a benchmark: printed as one line, exit status 2."""


def positive_int(text: str) -> int:
    """``argparse`` type for options that take an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def offscreen_without_display() -> None:
    """Qt's ``offscreen`` platform unless ``DISPLAY`` names an X server (or the caller
    chose a platform): the GUI benchmarks then need no screen."""
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
