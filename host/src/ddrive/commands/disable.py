"""``ddrive disable``: ACTIVE -> IDLE, confirmed by a heartbeat."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ._args import Subparsers
from ._state import add_state_subparser

if TYPE_CHECKING:
    from ..robot import Robot
    from ..telemetry import Heartbeat


def add_subparser(subparsers: Subparsers) -> None:
    add_state_subparser(subparsers, "disable", _disable)


def _disable(robot: Robot, args: argparse.Namespace) -> Heartbeat:
    """disable the motors (ACTIVE -> IDLE)"""
    return robot.disable(args.timeout)
