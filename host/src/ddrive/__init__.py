"""ddrive host tool: the Python API and CLI of the ddrive differential-drive robot base.

    import can, ddrive
    with can.Bus(interface="socketcan", channel="vcan0") as bus, ddrive.Robot(bus) as robot:
        robot.enable()
        robot.drive(0.2, 0.0, duration=1.0)
        print(robot.pose)

``Robot`` and the protocol helpers import python-can and cantools; they load on first use,
so ``import ddrive`` (and ``ddrive --help``) stays fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .errors import (
    BusError,
    CalibrationError,
    DbcError,
    DdriveError,
    GoalAborted,
    GoalCancelled,
    GoalTimeout,
    NodeBusy,
    NoResponse,
    OutOfRange,
    ParamError,
    RobotClosed,
    StateError,
)
from .telemetry import (
    Calibration,
    CalibStatus,
    Goal,
    GoalProgress,
    GoalResult,
    GoalStatus,
    Heartbeat,
    ParamResponse,
    Pose,
    Power,
    Twist,
    Wheels,
)

if TYPE_CHECKING:
    from .aio import AsyncRobot
    from .clock import Clock, SimClock
    from .configure import RobotFileError
    from .dbc import ParamInfo, Protocol, find_dbc
    from .discovery import NodeInfo, scan
    from .goals import GoalHandle
    from .robot import Robot
    from .states import GoalState, RobotFault, RobotState, RobotWarning

__version__ = "0.1.0"

__all__ = [
    "AsyncRobot",
    "BusError",
    "CalibStatus",
    "Calibration",
    "CalibrationError",
    "Clock",
    "DbcError",
    "DdriveError",
    "Goal",
    "GoalAborted",
    "GoalCancelled",
    "GoalHandle",
    "GoalProgress",
    "GoalResult",
    "GoalState",
    "GoalStatus",
    "GoalTimeout",
    "Heartbeat",
    "NoResponse",
    "NodeBusy",
    "NodeInfo",
    "OutOfRange",
    "ParamError",
    "ParamInfo",
    "ParamResponse",
    "Pose",
    "Power",
    "Protocol",
    "Robot",
    "RobotClosed",
    "RobotFault",
    "RobotFileError",
    "RobotState",
    "RobotWarning",
    "SimClock",
    "StateError",
    "Twist",
    "Wheels",
    "__version__",
    "find_dbc",
    "scan",
]

_LAZY = {
    "Clock": ("clock", "Clock"),
    "SimClock": ("clock", "SimClock"),
    "Robot": ("robot", "Robot"),
    "Protocol": ("dbc", "Protocol"),
    "ParamInfo": ("dbc", "ParamInfo"),
    "find_dbc": ("dbc", "find_dbc"),
    "scan": ("discovery", "scan"),
    "AsyncRobot": ("aio", "AsyncRobot"),
    "GoalHandle": ("goals", "GoalHandle"),
    "NodeInfo": ("discovery", "NodeInfo"),
    "RobotFileError": ("configure", "RobotFileError"),
    "RobotState": ("states", "RobotState"),
    "RobotFault": ("states", "RobotFault"),
    "RobotWarning": ("states", "RobotWarning"),
    "GoalState": ("states", "GoalState"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
