"""Optional dependencies: each belongs to an extra of the package (``pip install
'objecttracker[gui]'``), and a missing one is a one-line :class:`UserError` that says
which extra to install, never an ``ImportError`` traceback."""

from __future__ import annotations

import importlib
from types import ModuleType

from objecttracker.core.errors import UserError

__all__ = ["EXTRAS", "install_hint", "require"]

#: The importable module of each optional dependency, and the extra that installs it.
EXTRAS: dict[str, str] = {
    "PyQt5": "gui",
    "dlib": "dlib",
    "openvino": "openvino",
    "motmetrics": "eval",
    "matplotlib": "eval",
    "ray": "ray",
}


def install_hint(module: str) -> str:
    """How to install ``module`` (its extra, or trackeval's own ``--no-deps`` line)."""
    top = module.partition(".")[0]
    if top == "trackeval":  # its opencv-python requirement would replace contrib OpenCV
        return "pip install --no-deps trackeval"
    return f"pip install 'objecttracker[{EXTRAS[top]}]'"


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` (a top-level optional dependency), or raise a :class:`UserError`
    naming ``purpose`` and the install command."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise UserError(f"{purpose} needs {module.partition('.')[0]}: "
                        f"{install_hint(module)}") from None
