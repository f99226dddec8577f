"""The robot's states, faults, warnings and goal statuses as Python enums.

Built when this module is imported, from the value tables of ``proto/ddrive.dbc`` (one
fact, one place: no name or number is typed here):

- ``RobotState`` (``IntEnum``): ``HEARTBEAT.state`` (``BOOT``, ``IDLE``, ``ACTIVE``, ...);
- ``RobotFault`` and ``RobotWarning`` (``IntFlag``): the bits of ``HEARTBEAT.faults`` and
  ``HEARTBEAT.warnings``;
- ``GoalState`` (``IntEnum``): ``GOAL_STATUS.status`` (``NONE``, ``ACTIVE``, ``REACHED``,
  ``ABORTED``).

``Robot.state``, ``Robot.faults`` and ``Robot.warnings`` give the latest heartbeat's as
these. The members exist only at run time: a type checker sees ``Any``.
"""

from __future__ import annotations

import enum
from typing import Any

from .dbc import Protocol

__all__ = ["GoalState", "RobotFault", "RobotState", "RobotWarning", "flags_from_names"]


def _enum(kind: Any, name: str, message: str, signal: str, doc: str) -> Any:
    """Enum class ``name`` of ``kind`` with the members of a DBC value table."""
    table = {label: n for n, label in Protocol.load().choices(message, signal).items()}
    cls = kind(name, table, module=__name__)
    cls.__doc__ = doc
    return cls


RobotState = _enum(
    enum.IntEnum, "RobotState", "HEARTBEAT", "state",
    "The robot's state (DBC value table of HEARTBEAT.state).",
)
RobotFault = _enum(
    enum.IntFlag, "RobotFault", "HEARTBEAT", "faults",
    "Latched faults (DBC value table of HEARTBEAT.faults), bit flags.",
)
RobotWarning = _enum(
    enum.IntFlag, "RobotWarning", "HEARTBEAT", "warnings",
    "Live warnings (DBC value table of HEARTBEAT.warnings), bit flags.",
)
GoalState = _enum(
    enum.IntEnum, "GoalState", "GOAL_STATUS", "status",
    "A goal's status (DBC value table of GOAL_STATUS.status).",
)


def flags_from_names(kind: type[enum.IntFlag], names: tuple[str, ...]) -> enum.IntFlag:
    """The flags of ``kind`` named by ``names`` (a bit the DBC does not name, ``0x..``,
    is kept as its number)."""
    value = 0
    for name in names:
        value |= kind[name].value if name in kind.__members__ else int(name, 16)
    return kind(value)
