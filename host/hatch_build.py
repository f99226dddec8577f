"""Hatch build hook: ship the repository's proto/ddrive.dbc inside the built package.

The DBC has one committed copy, ``proto/ddrive.dbc`` at the repository root. A wheel gets it
as ``ddrive/_data/ddrive.dbc``; an sdist carries it as ``proto/ddrive.dbc`` so that a wheel
built from the sdist finds it again. Editable installs get nothing: the package then finds
the DBC by walking up from its source directory (see ``ddrive.dbc.find_dbc``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hatchling.builders.hooks.plugin.interface import BuildHookInterface


class CustomBuildHook(BuildHookInterface):  # type: ignore[type-arg]
    """Force-include the protocol DBC."""

    def initialize(self, version: str, build_data: dict[str, Any]) -> None:
        if self.target_name == "wheel" and version == "editable":
            return
        root = Path(self.root)
        for candidate in (root.parent / "proto" / "ddrive.dbc", root / "proto" / "ddrive.dbc"):
            if candidate.is_file():
                break
        else:
            raise FileNotFoundError(
                f"proto/ddrive.dbc not found next to or above {root}: build from the repository"
            )
        target = "ddrive/_data/ddrive.dbc" if self.target_name == "wheel" else "proto/ddrive.dbc"
        build_data["force_include"][str(candidate)] = target
