"""pipeline.assets: offline copies, hash warnings, idempotence. No network here."""

from __future__ import annotations

import subprocess
import urllib.request
from pathlib import Path

import pytest

from objecttracker.pipeline import assets
from tests.conftest import shared_path


@pytest.fixture(autouse=True)
def no_network(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail loudly if a test would download or call apt-get."""

    def forbidden(*args, **kwargs):
        raise AssertionError(f"network/subprocess call in a test: {args!r}")

    monkeypatch.setattr(urllib.request, "urlopen", forbidden)
    monkeypatch.setattr(subprocess, "run", forbidden)


@pytest.fixture
def offline(tmp_path: Path) -> Path:
    folder = tmp_path / "offline"
    folder.mkdir()
    (folder / assets.MODEL_NAME).write_bytes(b"not really an onnx model")
    (folder / "vtest.avi").write_bytes(b"not really a video")
    return folder


def test_offline_copy_warns_on_hash_mismatch_and_is_idempotent(
    tmp_path: Path, offline: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dest = tmp_path / "assets"

    found = assets.fetch_assets(dest, offline)

    out, err = capsys.readouterr()
    assert found == {assets.MODEL_NAME: dest / assets.MODEL_NAME, assets.VIDEO_NAME: dest / assets.VIDEO_NAME}
    assert (dest / assets.MODEL_NAME).read_bytes() == b"not really an onnx model"
    assert (dest / assets.VIDEO_NAME).read_bytes() == b"not really a video"
    assert f"{assets.MODEL_NAME}: ok (copied from {offline / assets.MODEL_NAME})" in out
    assert f"{assets.VIDEO_NAME}: ok (copied from {offline / 'vtest.avi'})" in out
    assert "WARNING" in err and assets.MODEL_SHA256 in err and assets.VIDEO_SHA256 in err
    assert not [p for p in dest.iterdir() if p.name.endswith(".tmp")], "temporary files left behind"

    mtime = (dest / assets.MODEL_NAME).stat().st_mtime_ns
    again = assets.fetch_assets(dest, offline)

    out, _ = capsys.readouterr()
    assert again == found
    assert f"{assets.MODEL_NAME}: ok (cached)" in out
    assert f"{assets.VIDEO_NAME}: ok (cached)" in out
    assert "copied" not in out
    assert (dest / assets.MODEL_NAME).stat().st_mtime_ns == mtime


def test_cached_without_offline_folder_needs_no_network(tmp_path: Path, offline: Path, capsys) -> None:
    dest = tmp_path / "assets"
    assets.fetch_assets(dest, offline)
    capsys.readouterr()

    assert set(assets.fetch_assets(dest, None)) == {assets.MODEL_NAME, assets.VIDEO_NAME}
    assert capsys.readouterr().out.count("ok (cached)") == 2


def test_new_offline_copy_replaces_a_mismatching_cached_file(tmp_path: Path, offline: Path, capsys) -> None:
    dest = tmp_path / "assets"
    assets.fetch_assets(dest, offline)
    (offline / assets.MODEL_NAME).write_bytes(b"a newer model")

    assets.fetch_assets(dest, offline)

    assert (dest / assets.MODEL_NAME).read_bytes() == b"a newer model"
    assert "ok (copied from" in capsys.readouterr().out


def test_video_prefers_pets_name_over_vtest(tmp_path: Path, offline: Path) -> None:
    (offline / assets.VIDEO_NAME).write_bytes(b"the PETS copy")
    dest = tmp_path / "assets"

    assets.fetch_assets(dest, offline)

    assert (dest / assets.VIDEO_NAME).read_bytes() == b"the PETS copy"


def test_main_fails_clearly_without_model(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(assets, "_download", _fail_download)
    monkeypatch.setattr(assets, "_video_from_opencv_doc", lambda target: None)
    monkeypatch.delenv(assets.OFFLINE_ENV, raising=False)
    dest = tmp_path / "assets"

    assert assets.main(["--dest", str(dest)]) == 1

    out, err = capsys.readouterr()
    assert f"{assets.MODEL_NAME}: MISSING (download failed: GitHub unreachable)" in out
    assert f"ERROR: {assets.MODEL_NAME} is missing" in err
    assert not (dest / assets.MODEL_NAME).exists()


def test_main_reads_offline_folder_from_environment(tmp_path: Path, offline: Path, monkeypatch) -> None:
    monkeypatch.setenv(assets.OFFLINE_ENV, str(offline))
    dest = tmp_path / "assets"

    assert assets.main(["--dest", str(dest)]) == 0
    assert (dest / assets.MODEL_NAME).is_file()


def test_shared_model_matches_pinned_hash() -> None:
    model = shared_path("models", assets.MODEL_NAME)
    assert assets.sha256_file(model) == assets.MODEL_SHA256


def _fail_download(url: str, target: Path, timeout: float = 0) -> None:
    raise OSError("GitHub unreachable")
