"""``ddrive clear``: CLEAR_FAULTS, confirmed by a heartbeat with no latched fault."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ._args import Subparsers
from ._state import add_state_subparser

if TYPE_CHECKING:
    from ..robot import Robot
    from ..telemetry import Heartbeat


def add_subparser(subparsers: Subparsers) -> None:
    add_state_subparser(subparsers, "clear", _clear)


def _clear(robot: Robot, args: argparse.Namespace) -> Heartbeat:
    """clear latched faults and ESTOP (-> IDLE)"""
    return robot.clear_faults(args.timeout)
