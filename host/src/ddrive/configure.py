"""A robot file's factory configuration of the firmware, and writing it (docs/robots.md).

The derivation from the physics lives once, in the simulator (``sim/robot.c``):
``ddrive-sim --print-factory --robot FILE`` prints it as JSON, and this module
reads that. The simulator is ``$DDRIVE_SIM``, else the checkout's
``build/rel/ddrive-sim``.
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from .errors import DdriveError

_CHECKOUT_SIM = Path(__file__).resolve().parents[3] / "build" / "rel" / "ddrive-sim"


class RobotFileError(DdriveError):
    """A robot file that cannot be read or configures nothing the firmware can take."""


def _sim() -> Path:
    env = os.environ.get("DDRIVE_SIM")
    path = Path(env) if env else _CHECKOUT_SIM
    if not path.exists():
        raise DdriveError(
            f"{path} not found: the robot file's configuration is computed by ddrive-sim "
            "(build it with `make`, or point $DDRIVE_SIM at it)"
        )
    return path


def factory_config(robot_file: Path) -> dict[str, float]:
    """``{parameter: physical value}``: what ``robot_file`` configures (its factory config)."""
    r = subprocess.run(
        [str(_sim()), "--print-factory", "--robot", str(robot_file)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    if r.returncode != 0:
        # ddrive-sim names file, line and key
        why = r.stderr.strip().removeprefix("ddrive-sim: ")
        raise RobotFileError(why or f"ddrive-sim exit {r.returncode}")
    return {str(k): float(v) for k, v in json.loads(r.stdout)["params"].items()}


@dataclass(frozen=True)
class Change:
    """One parameter the configuration changes: its value now and the file's."""

    name: str
    now: float
    new: float


def differences(
    current: Mapping[str, float], wanted: Mapping[str, float], scales: Mapping[str, float]
) -> list[Change]:
    """The parameters whose raw value (value / scale, rounded) differs, in ``wanted``'s order."""
    return [
        Change(name, current[name], value)
        for name, value in wanted.items()
        if round(current[name] / scales[name]) != round(value / scales[name])
    ]
