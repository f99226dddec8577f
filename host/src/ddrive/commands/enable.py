"""``ddrive enable``: IDLE -> ACTIVE, confirmed by a heartbeat."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ._args import Subparsers
from ._state import add_state_subparser

if TYPE_CHECKING:
    from ..robot import Robot
    from ..telemetry import Heartbeat


def add_subparser(subparsers: Subparsers) -> None:
    add_state_subparser(subparsers, "enable", _enable)


def _enable(robot: Robot, args: argparse.Namespace) -> Heartbeat:
    """enable the motors (IDLE -> ACTIVE)"""
    return robot.enable(args.timeout)
