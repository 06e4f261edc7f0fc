"""Fetch the default assets once into ``assets/``: the YOLOX-nano model and the demo video.

Usage::

    python -m objecttracker.pipeline.assets [--assets DIR] [--dest DIR]

* ``yolox_nano.onnx`` is copied from an offline folder (``--assets DIR`` or the
  ``OBJECTTRACKER_ASSETS`` environment variable) when it holds one, otherwise downloaded
  from the official YOLOX GitHub release.
* ``PETS09-S2L1.avi`` (the MOT15 PETS09-S2L1 sequence as a video) is copied from the
  offline folder (``PETS09-S2L1.avi`` or ``vtest.avi``), otherwise taken from Debian's
  ``opencv-doc`` package (``examples/data/vtest.avi``) via ``apt-get download``.

Every file is checked against a known sha256; a mismatch is a warning, not an error (the
release file may be serialised differently). Files already present are kept ("ok
(cached)"), files are written atomically (temporary file + ``os.replace``). The exit
status is 0 when the model is present at the end, 1 otherwise; a missing video is only a
warning.
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import http.client
import os
import shutil
import subprocess
import sys
import tempfile
import urllib.request
from pathlib import Path
from typing import IO, Callable, Sequence

REPO_ROOT = Path(__file__).resolve().parents[1]
ASSET_DIR = REPO_ROOT / "assets"
OFFLINE_ENV = "OBJECTTRACKER_ASSETS"

MODEL_NAME = "yolox_nano.onnx"
MODEL_URL = "https://github.com/Megvii-BaseDetection/YOLOX/releases/download/0.1.1rc0/yolox_nano.onnx"
MODEL_SHA256 = "695e750a5d5754bb5a8d5325643b59282191a7e7a564e435a415fd3c578eab14"
DOWNLOAD_TIMEOUT_S = 30

VIDEO_NAME = "PETS09-S2L1.avi"
VIDEO_SHA256 = "45cddc9490be69345cbdab64ca583be65987e864ca408038e648db99e10516cf"
VIDEO_OFFLINE_NAMES = (VIDEO_NAME, "vtest.avi")
VIDEO_DEB_PACKAGE = "opencv-doc"
VIDEO_DEB_MEMBER = "usr/share/doc/opencv-doc/examples/data/vtest.avi"

EXPECTED_SHA256 = {MODEL_NAME: MODEL_SHA256, VIDEO_NAME: VIDEO_SHA256}

_VIDEO_HOWTO = (
    f"put {VIDEO_NAME} (or vtest.avi) into the --assets folder, or on Debian/Ubuntu run: "
    f"apt-get download {VIDEO_DEB_PACKAGE} && dpkg-deb -x {VIDEO_DEB_PACKAGE}_*.deb x && "
    f"cp x/{VIDEO_DEB_MEMBER} assets/{VIDEO_NAME}"
)
_MODEL_HOWTO = (
    f"download {MODEL_URL} into the --assets folder (or set {OFFLINE_ENV}=DIR), "
    f"or save it as assets/{MODEL_NAME}"
)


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
        _warn(
            f"{name}: sha256 of {where} is {actual}, expected {expected}; "
            "keeping it anyway (the file may be serialised differently)"
        )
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


def _atomic_copy(src: Path, target: Path, *, gunzip: bool = False) -> None:
    opener = gzip.open if gunzip else open

    def fill(out: IO[bytes]) -> None:
        with opener(src, "rb") as fh:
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
    _warn(
        f"{name}: cached {target} has sha256 {actual}, expected {EXPECTED_SHA256[name]}; "
        "keeping it (delete it to fetch again)"
    )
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


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)


def _tail(proc: subprocess.CompletedProcess[str]) -> str:
    text = (proc.stderr or proc.stdout or "").strip().splitlines()
    return text[-1] if text else f"exit status {proc.returncode}"


def _video_from_opencv_doc(target: Path) -> str | None:
    """Extract vtest.avi from Debian's opencv-doc package into ``target``.

    Returns a description of the source on success; warns and returns None on failure.
    """
    missing = [tool for tool in ("apt-get", "dpkg-deb") if shutil.which(tool) is None]
    if missing:
        _warn(f"{VIDEO_NAME}: {' and '.join(missing)} not available; {_VIDEO_HOWTO}")
        return None
    with tempfile.TemporaryDirectory(prefix="objecttracker-opencv-doc-") as tmp_name:
        tmp = Path(tmp_name)
        download = ["apt-get", "download", "-q", VIDEO_DEB_PACKAGE]
        proc = _run(download, tmp)
        if proc.returncode != 0 and hasattr(os, "geteuid") and os.geteuid() == 0:
            # Stale or absent package lists are the usual cause: refresh once and retry.
            _run(["apt-get", "update", "-qq"], tmp)
            proc = _run(download, tmp)
        debs = sorted(tmp.glob(f"{VIDEO_DEB_PACKAGE}_*.deb"))
        if proc.returncode != 0 or not debs:
            _warn(f"{VIDEO_NAME}: 'apt-get download {VIDEO_DEB_PACKAGE}' failed ({_tail(proc)}); {_VIDEO_HOWTO}")
            return None
        deb = debs[-1]
        size_mb = deb.stat().st_size / 1e6
        root = tmp / "x"
        proc = _run(["dpkg-deb", "-x", str(deb), str(root)], tmp)
        if proc.returncode != 0:
            _warn(f"{VIDEO_NAME}: 'dpkg-deb -x {deb.name}' failed ({_tail(proc)}); {_VIDEO_HOWTO}")
            return None
        member = root / VIDEO_DEB_MEMBER
        gz_member = root / (VIDEO_DEB_MEMBER + ".gz")
        if member.is_file():
            _atomic_copy(member, target)
        elif gz_member.is_file():
            _atomic_copy(gz_member, target, gunzip=True)
        else:
            _warn(f"{VIDEO_NAME}: {deb.name} has no {VIDEO_DEB_MEMBER}; {_VIDEO_HOWTO}")
            return None
        return f"{deb.name}, {size_mb:.1f} MB"


def _fetch_video(dest: Path, offline: Path | None) -> Path | None:
    target = dest / VIDEO_NAME
    if _from_cache_or_offline(VIDEO_NAME, target, offline, VIDEO_OFFLINE_NAMES):
        return target
    source = _video_from_opencv_doc(target)
    if source is None:
        _say(VIDEO_NAME, "MISSING (see the WARNING); the demo video is optional")
        return None
    _check_hash(VIDEO_NAME, target, where=f"{VIDEO_DEB_MEMBER} from {source}")
    _say(VIDEO_NAME, f"ok (extracted from {source}) {target}")
    return target


def fetch_assets(dest: Path = ASSET_DIR, offline: Path | None = None) -> dict[str, Path]:
    """Make sure the default assets are in ``dest``; return ``{name: path}`` of those present.

    ``offline`` is a folder searched first (no network); ``None`` means none (the
    ``$OBJECTTRACKER_ASSETS`` variable is read by the command line, see
    :func:`default_offline`). Never raises for a missing asset: it prints a warning.
    """
    dest = Path(dest)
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m objecttracker.pipeline.assets",
        description="Fetch the default model and demo video once into assets/.",
    )
    parser.add_argument(
        "--assets",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"offline folder holding {MODEL_NAME} and/or {VIDEO_NAME} or vtest.avi "
        f"(default: ${OFFLINE_ENV})",
    )
    parser.add_argument(
        "--dest", type=Path, default=ASSET_DIR, metavar="DIR", help=f"where to put them (default: {ASSET_DIR})"
    )
    args = parser.parse_args(argv)
    offline = args.assets if args.assets is not None else default_offline()
    found = fetch_assets(args.dest, offline)
    if MODEL_NAME not in found:
        print(f"ERROR: {MODEL_NAME} is missing from {args.dest}: {_MODEL_HOWTO}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
