"""The package as a user installs it: a wheel built from the tree, installed (not
editable) into a fresh virtual environment, used from another folder.

The fresh environment gets objecttracker from the wheel only; its third-party
dependencies come from this test run's environment through a ``.pth`` line, so the test
needs no package index (what the wheel *declares* is checked from its metadata)."""

from __future__ import annotations

import email
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest
import yaml

from objecttracker.core.assets import VIDEO_NAME, asset_dir
from tests.conftest import REPO_ROOT, shared_path
from tests.test_api import library_example


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel of a clean export of the tree (``git archive``: what a clone holds)."""
    pytest.importorskip("hatchling", reason="the build backend (requirements-dev.txt)")
    work = tmp_path_factory.mktemp("build")
    source = work / "source"
    source.mkdir()
    archive = subprocess.run(["git", "-C", str(REPO_ROOT), "ls-files", "-co",
                              "--exclude-standard", "-z"], capture_output=True, check=True)
    for name in archive.stdout.decode().split("\0"):
        path = REPO_ROOT / name
        if name and path.is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, source / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(work / "dist"), str(source)],
                   check=True, capture_output=True, timeout=300)
    (built,) = (work / "dist").glob("objecttracker-*.whl")
    return built


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A fresh venv with the wheel installed, a folder outside the repository to work
    in, and an empty asset cache."""
    root = tmp_path_factory.mktemp("user")
    env_dir = root / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps",
                    "--disable-pip-version-check", str(wheel)],
                   check=True, capture_output=True, timeout=300)
    purelib = subprocess.run([str(python), "-c", "import sysconfig; "
                              "print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    dependencies = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(purelib, "zz_test_dependencies.pth").write_text("\n".join(sorted(dependencies)) + "\n")
    work = root / "elsewhere"
    work.mkdir()
    return {"python": python, "bin": env_dir / "bin", "work": work, "cache": root / "cache"}


def run_installed(installed: dict[str, Path], *argv: str,
                  timeout: float = 300) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(OBJECTTRACKER_CACHE=str(installed["cache"]),
               PATH=f"{installed['bin']}{os.pathsep}{env.get('PATH', '')}")
    return subprocess.run(list(argv), cwd=installed["work"], env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_the_wheel_installs_one_package_with_its_data(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    top = {name.split("/")[0] for name in names}
    assert top == {"objecttracker", wheel.name.split("-py3")[0] + ".dist-info"}, top
    for needed in ("objecttracker/__init__.py", "objecttracker/objecttracker.yml",
                   "objecttracker/core/errors.py", "objecttracker/pipeline/runner.py",
                   "objecttracker/network/labels/coco.txt", "objecttracker/gui/app.py"):
        assert needed in names, needed
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")
                or n.startswith(("objecttracker/tests/", "objecttracker/bench/"))]


def test_the_wheel_declares_the_core_and_the_extras(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as archive:
        meta_name = next(n for n in archive.namelist() if n.endswith(".dist-info/METADATA"))
        meta = email.message_from_bytes(archive.read(meta_name))
    required = [r for r in meta.get_all("Requires-Dist") if "extra ==" not in r]
    names = {re.split(r"[<>=;\[ ]", r)[0].lower() for r in required}
    assert names == {"numpy", "opencv-contrib-python-headless", "onnxruntime", "pyyaml",
                     "scipy", "tqdm"}, names  # headless tracking needs nothing more
    assert {"gui", "dlib", "openvino", "eval", "ray", "all"} <= set(meta.get_all("Provides-Extra"))
    assert meta["Name"] == "objecttracker" and meta["Requires-Python"] == ">=3.11"


def test_every_declared_dependency_is_pinned_for_the_tests() -> None:
    """pyproject.toml says what is needed, requirements*.txt pin what is tested."""
    project = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())["project"]
    declared = list(project["dependencies"])
    for extra, items in project["optional-dependencies"].items():
        declared += [i for i in items if not i.startswith("objecttracker[")]
    pinned = set()
    for path in REPO_ROOT.glob("requirements*.txt"):
        for line in path.read_text().splitlines():
            if "==" in line and not line.lstrip().startswith("#"):
                pinned.add(line.split("==")[0].strip().lower())
    missing = [d for d in declared if re.split(r"[<>=\[ ]", d)[0].lower() not in pinned]
    assert not missing, f"declared in pyproject.toml but pinned in no requirements file: {missing}"


def test_installed_command_runs_from_another_folder(installed: dict[str, Path]) -> None:
    """``objecttracker fetch-assets`` fills the per-user cache, then the shipped config's
    default model is found there from a folder that is not the repository."""
    fetched = run_installed(installed, "objecttracker", "fetch-assets", "--from",
                            str(shared_path("models")))
    assert fetched.returncode == 0, fetched.stderr
    assert (installed["cache"] / "yolox_nano.onnx").is_file()
    where = run_installed(installed, "python", "-c", "import objecttracker; "
                          "print(objecttracker.__file__)")
    assert where.stdout.strip().startswith(str(installed["python"].parents[1])), where.stdout

    proc = run_installed(installed, "objecttracker", "--no-gui", "--source",
                         str(shared_path("data", "mot15", "TUD-Campus")), "--output", "out",
                         "--set", "Source.MaxFrames=10")
    assert proc.returncode == 0, proc.stderr
    out = installed["work"] / "out"  # the shipped config's relative paths: this folder
    summary = yaml.safe_load((out / "summary.yml").read_text())
    assert summary["frames_out"] == 10 and summary["end_reason"] == "end_of_stream"
    assert summary["config"]["Network"]["Model"] == str(installed["cache"] / "yolox_nano.onnx")
    assert (out / "results.txt").read_text().count("\n") > 10  # several people per frame


def test_installed_public_api_and_library_example(installed: dict[str, Path]) -> None:
    proc = run_installed(installed, "python", "-c",
                         "from objecttracker import Tracker, Detection; print(Tracker, Detection)")
    assert proc.returncode == 0 and "MultiObjectTracker" in proc.stdout, proc.stderr
    video = asset_dir() / VIDEO_NAME  # the developer's cache, filled by scripts/setup.sh
    if not video.is_file():
        pytest.skip(f"demo video missing: {video} (run scripts/setup.sh)")
    fetched = run_installed(installed, "objecttracker", "fetch-assets", "--from",
                            str(shared_path("models")))
    assert fetched.returncode == 0, fetched.stderr
    shutil.copy(video, installed["cache"] / VIDEO_NAME)
    proc = run_installed(installed, "python", "-c", library_example())
    assert proc.returncode == 0, proc.stderr
    assert re.match(r"\d+ identities; last frame: \[\(\d+, 'person'", proc.stdout), proc.stdout


def test_a_missing_model_says_how_to_fetch_it(installed: dict[str, Path], tmp_path: Path) -> None:
    proc = run_installed(installed, "objecttracker", "--no-gui", "--source",
                         str(shared_path("data", "mot15", "TUD-Campus")), "--output",
                         str(tmp_path / "out"), "--set", "Network.Model=asset:absent.onnx")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "fetch-assets" in proc.stderr, proc.stderr


def test_a_missing_extra_is_one_line_naming_it(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """Without dlib the dlib tracker says which extra to install; without PyQt5 the GUI
    run goes on headless and says why (``None`` in sys.modules hides an installed one)."""
    from objecttracker import main
    from objecttracker.core.errors import UserError
    from objecttracker.tracker.single import create_visual_tracker

    monkeypatch.setitem(sys.modules, "dlib", None)
    with pytest.raises(UserError) as caught:
        create_visual_tracker("dlib", "CORRELATION")
    assert str(caught.value) == ("the dlib tracker (Tracker.Lib: dlib) needs dlib: "
                                 "pip install 'objecttracker[dlib]'")
    monkeypatch.setitem(sys.modules, "PyQt5", None)
    monkeypatch.setenv("DISPLAY", ":0")
    status = main(["--source", str(shared_path("data", "mot15", "TUD-Campus")),
                   "--output", str(tmp_path / "out"), "--set", "Source.MaxFrames=2",
                   "--set", f"Network.Model={shared_path('models', 'yolox_nano.onnx')}"])
    err = capsys.readouterr().err
    assert "the GUI needs PyQt5 (pip install 'objecttracker[gui]'); running headless" in err
    assert status == 0 and (tmp_path / "out" / "summary.yml").is_file(), err
