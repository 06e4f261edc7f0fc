"""Small pieces every benchmark command shares."""

from __future__ import annotations

import argparse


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
