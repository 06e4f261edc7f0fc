"""core.assets: the asset cache, offline copies, hash warnings, idempotence. No network here."""

from __future__ import annotations

import subprocess
import urllib.request
from pathlib import Path

import pytest

from objecttracker.core import assets
from tests.conftest import shared_path


@pytest.fixture(autouse=True)
def no_network(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail loudly if a test would download or start a process."""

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


def test_cache_location_follows_the_environment(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv(assets.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert assets.asset_dir() == tmp_path / "xdg" / "objecttracker"
    monkeypatch.setenv(assets.CACHE_ENV, str(tmp_path / "mine"))
    assert assets.asset_dir() == tmp_path / "mine"
    assert assets.resolve_asset("asset:yolox_nano.onnx") == str(tmp_path / "mine" / "yolox_nano.onnx")
    assert assets.resolve_asset("models/yolox_nano.onnx") == "models/yolox_nano.onnx"


def test_config_paths_name_the_cache_and_the_current_folder(tmp_path: Path, monkeypatch) -> None:
    """The shipped config's asset: paths land in the cache and its ``out`` in the current
    folder; a user's config's relative paths resolve against that config's folder."""
    from objecttracker.pipeline.config import DEFAULT_CONFIG, load_config

    monkeypatch.setenv(assets.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    shipped = load_config(DEFAULT_CONFIG)
    assert shipped["Network.Model"] == str(tmp_path / "cache" / assets.MODEL_NAME)
    assert shipped["Source.Path"] == str(tmp_path / "cache" / assets.VIDEO_NAME)
    assert shipped["Logger.Path"] == str(tmp_path / "out")
    mine = tmp_path / "configs" / "my.yml"
    mine.parent.mkdir()
    mine.write_text("Network:\n  Model: models/m.onnx\nLogger:\n  Path: runs\n")
    config = load_config(mine)
    assert config["Network.Model"] == str(tmp_path / "configs" / "models" / "m.onnx")
    assert config["Logger.Path"] == str(tmp_path / "configs" / "runs")
    assert config["Source.Path"] == str(tmp_path / "cache" / assets.VIDEO_NAME)


def test_a_missing_asset_names_the_command_that_fetches_it(tmp_path: Path, monkeypatch) -> None:
    from objecttracker.camera.sources import open_source
    from objecttracker.core.errors import UserError

    monkeypatch.setenv(assets.CACHE_ENV, str(tmp_path))
    with pytest.raises(UserError, match="fetch-assets"):
        open_source(str(tmp_path / assets.VIDEO_NAME))
    with pytest.raises(UserError, match="does not exist: [^(]*$"):
        open_source(str(tmp_path / "elsewhere" / assets.VIDEO_NAME))
