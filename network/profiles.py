"""Score thresholds that fit each detector: what ``auto`` means for ``Network.Confidence``
and ``Tracker.HighScore``.

Detectors score differently: NanoDet's scores sit lower than YOLOX's and FastestDet's
false positives score high, so one pair of thresholds starves one model's tracks and
floods another's.  ``network/profiles.yml`` stores, per known model file (by sha256,
so a renamed copy still matches) and per architecture, the pair that
``python -m objecttracker.evaluation.calibrate`` found best for every-frame tracking on
the shared MOTChallenge sequences.  A number in the config always wins; ``auto`` takes
the model's entry, else its architecture's, else :data:`GENERIC`.
"""

from __future__ import annotations

import functools
import hashlib
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import yaml

PROFILES_FILE = Path(__file__).resolve().parent / "profiles.yml"
AUTO = "auto"


@dataclass(frozen=True)
class ScoreProfile:
    """The thresholds of one detector, and where they come from (for messages)."""

    confidence: float  # Network.Confidence: detections kept
    high_score: float  # Tracker.HighScore: detections that match first and start tracks
    origin: str  # "model yolox_nano.onnx", "architecture nanodet" or "generic"


GENERIC = ScoreProfile(0.3, 0.65, "generic")


@functools.lru_cache(maxsize=1)
def _table() -> dict[str, Any]:
    return yaml.safe_load(PROFILES_FILE.read_text(encoding="utf-8")) or {}


@functools.lru_cache(maxsize=32)
def _sha256(path: str, size: int, mtime: float) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_sha256(path: str | Path) -> str | None:
    """The file's sha256 (cached while its size and time stay); ``None`` if missing,
    unreadable or not a regular file.  The type is checked before the file is opened:
    opening a FIFO waits for a writer and ``/dev/zero`` never ends, and either would hold
    start-up where no stop signal is acted on."""
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            return None
        return _sha256(str(path), info.st_size, info.st_mtime)
    except (OSError, ValueError):  # ValueError: a NUL byte in the name
        return None


def _profile(entry: Mapping[str, Any], origin: str) -> ScoreProfile:
    return ScoreProfile(float(entry["confidence"]), float(entry["high_score"]), origin)


def profile_for(model: str | Path, architecture: str) -> ScoreProfile:
    """The thresholds for this model file and ``Network.Architecture`` value."""
    table = _table()
    digest = file_sha256(model)
    for entry in table.get("models", []):
        if digest is not None and entry["sha256"] == digest:
            return _profile(entry, f"model {entry['name']}")
    entry = table.get("architectures", {}).get(str(architecture).lower())
    if entry is not None:
        return _profile(entry, f"architecture {architecture}")
    return GENERIC


def resolved_thresholds(confidence: float | str, high_score: float | str, model: str | Path,
                        architecture: str) -> tuple[float, float]:
    """``(Network.Confidence, Tracker.HighScore)`` with ``auto`` resolved from the
    profile of ``model`` (``Network.Architecture`` ``architecture``); an explicit number
    is kept as it is."""
    if AUTO not in (confidence, high_score):
        return float(confidence), float(high_score)
    profile = profile_for(model, architecture)
    return (profile.confidence if confidence == AUTO else float(confidence),
            profile.high_score if high_score == AUTO else float(high_score))
