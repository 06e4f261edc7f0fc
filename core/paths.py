"""Paths handed to native libraries (OpenCV, onnxruntime, OpenVINO), which take UTF-8
text only: a file name with a byte that is not UTF-8 (Python keeps it as a surrogate)
crashes ``cv2`` and is refused by onnxruntime's constructor."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


def is_utf8(text: str) -> bool:
    """Whether ``text`` is UTF-8 text, so a native library can take it as a path or URL
    (a name's undecodable byte, kept by Python as a surrogate escape, is not)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def fd_path(fd: int) -> str:
    """The name an open file descriptor can be opened by again (Linux)."""
    return f"/proc/self/fd/{fd}"


@contextmanager
def native_path(path: str | Path) -> Iterator[str]:
    """``path`` as text a native library can open: itself when it is UTF-8, else
    :func:`fd_path` of the file opened here, open while the block runs."""
    text = str(path)
    if is_utf8(text):
        yield text
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        yield fd_path(fd)
    finally:
        os.close(fd)
