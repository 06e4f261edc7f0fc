"""Paths handed to native libraries (OpenCV, onnxruntime, OpenVINO), which take UTF-8
text only: a file name with a byte that is not UTF-8 (Python keeps it as a surrogate)
crashes ``cv2`` and is refused by onnxruntime's constructor."""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


@contextmanager
def native_path(path: str | Path) -> Iterator[str]:
    """``path`` as text a native library can open: itself when it is UTF-8, else
    ``/proc/self/fd/N`` of the file opened here, open while the block runs."""
    text = str(path)
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        fd = os.open(path, os.O_RDONLY)
        try:
            yield f"/proc/self/fd/{fd}"
        finally:
            os.close(fd)
        return
    yield text
