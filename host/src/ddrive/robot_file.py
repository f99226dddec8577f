"""Robot files (``robots/*.ini``, docs/robots.md): what one configures on the firmware.

``load(path)`` returns the file's factory configuration, ``{parameter: physical value}``,
as ``ddrive-sim --print-factory --robot FILE`` derives it (the derivation lives once, in
the simulator: ``$DDRIVE_SIM``, else the checkout's ``build/rel/ddrive-sim``).
``Robot.configure_from_file(path)`` writes it, as ``ddrive configure FILE`` does.
"""

from __future__ import annotations

import os
from pathlib import Path

from .configure import RobotFileError, factory_config

__all__ = ["RobotFileError", "load"]


def load(path: str | os.PathLike[str]) -> dict[str, float]:
    """``{parameter: physical value}`` that the robot file at ``path`` configures.

    Raises ``RobotFileError`` naming the file (and, for a bad value, its line and key)."""
    file = Path(path)
    if not file.is_file():
        why = "is a directory" if file.is_dir() else "does not exist"
        raise RobotFileError(f"robot file {file} {why}: give a robots/*.ini file")
    return factory_config(file)
