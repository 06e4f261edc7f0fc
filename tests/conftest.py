"""Shared test helpers: where the real assets live, and skipping cleanly without them."""

from __future__ import annotations

from pathlib import Path

import pytest

from objecttracker.core.assets import VIDEO_NAME, asset_dir

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared"


def sparse_schedulers() -> list[str]:
    """The registered schedulers that do not detect on every frame."""
    from objecttracker.pipeline.schedulers import scheduler_names, scheduler_spec

    return [name for name in scheduler_names() if not scheduler_spec(name).every_frame]


def shared_path(*parts: str) -> Path:
    """Return ``../shared/<parts>``, skipping the test with a clear reason when it is absent."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared asset missing: {path} (CI provides ../shared)")
    return path


def demo_video() -> Path:
    """The PETS09-S2L1 video that scripts/setup.sh fetched into the asset cache, or skip."""
    path = asset_dir() / VIDEO_NAME
    if not path.exists():
        pytest.skip(f"demo video missing: {path} (run scripts/setup.sh)")
    return path


@pytest.fixture
def yolox_model() -> Path:
    return shared_path("models", "yolox_nano.onnx")


@pytest.fixture
def tud_campus() -> Path:
    return shared_path("data", "mot15", "TUD-Campus")
