"""Build hook: ship objecttracker.py as the package's ``__init__.py`` in a wheel.

A regular wheel maps the repository root to ``objecttracker/`` (pyproject.toml), so this
file becomes ``objecttracker/__init__.py`` there.  An editable install only puts the
root on ``sys.path``, where objecttracker.py already is the package: nothing is copied,
or a stale copy in site-packages would shadow the clone.
"""

from __future__ import annotations

from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface


class PackageInitHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if version == "standard":
            # the target is under the wheel's sources prefix, objecttracker/
            build_data["force_include"]["objecttracker.py"] = "__init__.py"
