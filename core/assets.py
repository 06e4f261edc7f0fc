"""The default assets (the YOLOX-nano model and the PETS09-S2L1 demo video) and where
they live: a per-user cache.

    objecttracker fetch-assets [--from DIR] [--dest DIR]

The cache is ``$OBJECTTRACKER_CACHE`` when set, else ``$XDG_CACHE_HOME/objecttracker``,
else ``~/.cache/objecttracker``.  A config path written ``asset:NAME`` names the file
``NAME`` there (the shipped ``objecttracker.yml`` uses ``asset:yolox_nano.onnx`` and
``asset:PETS09-S2L1.avi``), so an installed package finds its demo from any folder.

Fetching copies each file from an offline folder (``--from DIR`` or
``$OBJECTTRACKER_ASSETS``; the video may be named ``vtest.avi``, as in Debian's
``opencv-doc`` package) or, for the model only, downloads it from the YOLOX release: only
when this command is run, never during a run.  Each file is checked against a known
sha256 (a mismatch is a warning: a release may be serialised differently), written
atomically, and kept when already there.  Exit status 0 when the model is present at the
end; the demo video is optional.
"""

from __future__ import annotations

import argparse
import hashlib
import http.client
import os
import shutil
import sys
import tempfile
import urllib.request
from pathlib import Path
from typing import IO, Callable, Sequence

__all__ = ["ASSET_PREFIX", "asset_dir", "resolve_asset", "missing_asset_hint", "fetch_assets",
           "main"]

CACHE_ENV = "OBJECTTRACKER_CACHE"
OFFLINE_ENV = "OBJECTTRACKER_ASSETS"
#: A config path starting with this names a file in :func:`asset_dir`.
ASSET_PREFIX = "asset:"

MODEL_NAME = "yolox_nano.onnx"
MODEL_URL = ("https://github.com/Megvii-BaseDetection/YOLOX/releases/download/0.1.1rc0/"
             "yolox_nano.onnx")
MODEL_SHA256 = "695e750a5d5754bb5a8d5325643b59282191a7e7a564e435a415fd3c578eab14"
DOWNLOAD_TIMEOUT_S = 30

VIDEO_NAME = "PETS09-S2L1.avi"
VIDEO_SHA256 = "45cddc9490be69345cbdab64ca583be65987e864ca408038e648db99e10516cf"
VIDEO_OFFLINE_NAMES = (VIDEO_NAME, "vtest.avi")

EXPECTED_SHA256 = {MODEL_NAME: MODEL_SHA256, VIDEO_NAME: VIDEO_SHA256}
FETCH_HINT = "objecttracker fetch-assets --from DIR (a folder with yolox_nano.onnx)"
_VIDEO_HOWTO = (f"put {VIDEO_NAME} (or vtest.avi from Debian's opencv-doc package, "
                "examples/data/) into the --from folder")
_MODEL_HOWTO = f"download {MODEL_URL} into a folder and run {FETCH_HINT}"


def asset_dir() -> Path:
    """The per-user asset cache (not created here)."""
    override = os.environ.get(CACHE_ENV, "").strip()
    if override:
        return Path(override).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(xdg) if xdg else Path.home() / ".cache") / "objecttracker"


def resolve_asset(value: str) -> str:
    """``asset:NAME`` as a path in :func:`asset_dir`; any other value unchanged."""
    if not value.startswith(ASSET_PREFIX):
        return value
    return str(asset_dir() / value[len(ASSET_PREFIX):])


def missing_asset_hint(path: Path) -> str:
    """For a missing file in the asset cache, how to fill it; ``""`` elsewhere."""
    if Path(path).parent != asset_dir():
        return ""
    return f" (the asset cache: fill it with {FETCH_HINT})"


def sha256_file(path: Path) -> str:
    """The hex sha256 of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def default_offline() -> Path | None:
    """The offline asset folder named by ``$OBJECTTRACKER_ASSETS``, if set."""
    value = os.environ.get(OFFLINE_ENV, "").strip()
    return Path(value) if value else None


def _say(name: str, status: str) -> None:
    print(f"{name}: {status}", flush=True)


def _warn(message: str) -> None:
    print(f"WARNING: {message}", file=sys.stderr, flush=True)


def _check_hash(name: str, path: Path, *, where: str) -> str:
    """Hash ``path``; warn (don't fail) when it differs from the expected value."""
    actual = sha256_file(path)
    expected = EXPECTED_SHA256[name]
    if actual != expected:
        _warn(f"{name}: sha256 of {where} is {actual}, expected {expected}; "
              "keeping it anyway (the file may be serialised differently)")
    return actual


def _atomic_write(target: Path, fill: Callable[[IO[bytes]], None]) -> None:
    """Write ``target`` via a temporary file in the same folder and ``os.replace``."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as out:
            fill(out)
            out.flush()
            os.fsync(out.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _atomic_copy(src: Path, target: Path) -> None:
    def fill(out: IO[bytes]) -> None:
        with open(src, "rb") as fh:
            shutil.copyfileobj(fh, out, 1 << 20)

    _atomic_write(target, fill)


def _download(url: str, target: Path, timeout: float = DOWNLOAD_TIMEOUT_S) -> None:
    """Download ``url`` to ``target`` atomically; raises ``OSError`` (incl. URLError)."""

    def fill(out: IO[bytes]) -> None:
        with urllib.request.urlopen(url, timeout=timeout) as response:  # noqa: S310 (fixed https URL)
            shutil.copyfileobj(response, out, 1 << 20)

    _atomic_write(target, fill)
    if target.stat().st_size == 0:
        target.unlink()
        raise OSError(f"empty download from {url}")


def _offline_candidate(offline: Path | None, names: Sequence[str]) -> Path | None:
    if offline is None:
        return None
    for name in names:
        candidate = offline / name
        if candidate.is_file():
            return candidate
    return None


def _cached(name: str, target: Path, candidate: Path | None) -> bool:
    """True (and prints "ok (cached)") when ``target`` can be kept as it is.

    Kept: a file with the expected hash; a file identical to the offline copy; a file
    with another hash when there is no offline copy to replace it with (it was accepted
    with a warning when it was fetched; delete it to fetch again).
    """
    if not target.is_file():
        return False
    actual = sha256_file(target)
    if actual == EXPECTED_SHA256[name]:
        _say(name, f"ok (cached) {target}")
        return True
    if candidate is not None and sha256_file(candidate) != actual:
        return False  # a different offline copy is available: take that instead
    _warn(f"{name}: cached {target} has sha256 {actual}, expected {EXPECTED_SHA256[name]}; "
          "keeping it (delete it to fetch again)")
    _say(name, f"ok (cached) {target}")
    return True


def _from_cache_or_offline(name: str, target: Path, offline: Path | None,
                           offline_names: Sequence[str]) -> bool:
    """Keep a cached ``target`` or copy it from the offline folder; ``True`` when done."""
    candidate = _offline_candidate(offline, offline_names)
    if _cached(name, target, candidate):
        return True
    if candidate is None:
        return False
    _atomic_copy(candidate, target)
    _check_hash(name, target, where=str(candidate))
    _say(name, f"ok (copied from {candidate}) {target}")
    return True


def _fetch_model(dest: Path, offline: Path | None) -> Path | None:
    target = dest / MODEL_NAME
    if _from_cache_or_offline(MODEL_NAME, target, offline, [MODEL_NAME]):
        return target
    try:
        _download(MODEL_URL, target)
    except (OSError, http.client.HTTPException, ValueError) as exc:  # URLError, timeouts: OSError
        reason = getattr(exc, "reason", exc)
        _say(MODEL_NAME, f"MISSING (download failed: {reason}); {_MODEL_HOWTO}")
        return None
    _check_hash(MODEL_NAME, target, where=MODEL_URL)
    _say(MODEL_NAME, f"ok (downloaded from {MODEL_URL}) {target}")
    return target


def _fetch_video(dest: Path, offline: Path | None) -> Path | None:
    target = dest / VIDEO_NAME
    if _from_cache_or_offline(VIDEO_NAME, target, offline, VIDEO_OFFLINE_NAMES):
        return target
    _say(VIDEO_NAME, f"MISSING (optional: the demo video); {_VIDEO_HOWTO}")
    return None


def fetch_assets(dest: Path | None = None, offline: Path | None = None) -> dict[str, Path]:
    """Make sure the default assets are in ``dest`` (default :func:`asset_dir`); return
    ``{name: path}`` of those present.

    ``offline`` is a folder searched first (no network); ``None`` means none (the
    ``$OBJECTTRACKER_ASSETS`` variable is read by the command line, see
    :func:`default_offline`). Never raises for a missing asset: it prints why.
    """
    dest = Path(dest) if dest is not None else asset_dir()
    dest.mkdir(parents=True, exist_ok=True)
    if offline is not None:
        offline = Path(offline)
        if not offline.is_dir():
            _warn(f"offline asset folder {offline} does not exist; ignoring it")
            offline = None
    found: dict[str, Path] = {}
    for name, fetch in ((MODEL_NAME, _fetch_model), (VIDEO_NAME, _fetch_video)):
        path = fetch(dest, offline)
        if path is not None:
            found[name] = path
    return found


def main(argv: Sequence[str] | None = None, prog: str = "objecttracker fetch-assets") -> int:
    """The ``fetch-assets`` command; returns its exit status."""
    parser = argparse.ArgumentParser(
        prog=prog, description="Put the default model and demo video into the asset cache.")
    parser.add_argument("--from", dest="offline", type=Path, default=None, metavar="DIR",
                        help=f"offline folder holding {MODEL_NAME} and/or {VIDEO_NAME} or "
                             f"vtest.avi (default: ${OFFLINE_ENV})")
    parser.add_argument("--dest", type=Path, default=None, metavar="DIR",
                        help=f"where to put them (default: {asset_dir()}, or ${CACHE_ENV})")
    args = parser.parse_args(argv)
    offline = args.offline if args.offline is not None else default_offline()
    dest = args.dest if args.dest is not None else asset_dir()
    try:
        found = fetch_assets(dest, offline)
    except OSError as exc:
        print(f"{prog}: error: cannot write {dest}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    if MODEL_NAME not in found:
        print(f"ERROR: {MODEL_NAME} is missing from {dest}: {_MODEL_HOWTO}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(prog="python -m objecttracker.core.assets"))
