"""``ddrive estop``: stop now, confirmed by a heartbeat in ESTOP."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ._args import Subparsers
from ._state import add_state_subparser

if TYPE_CHECKING:
    from ..robot import Robot
    from ..telemetry import Heartbeat


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_state_subparser(subparsers, "estop", _estop)
    parser.add_argument(
        "--broadcast",
        action="store_true",
        help="send to node 0 (id 0x000), which every node obeys",
    )


def _estop(robot: Robot, args: argparse.Namespace) -> Heartbeat:
    """emergency stop: motors off until `ddrive clear`"""
    return robot.estop(args.timeout, broadcast=args.broadcast)
