"""What ``enable``, ``disable``, ``estop`` and ``clear`` share: request, confirm, report."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING

from . import connect, positive_float

if TYPE_CHECKING:
    from ..robot import Robot
    from ..telemetry import Heartbeat


def add_state_subparser(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
    name: str,
    summary: str,
    request: Callable[[Robot, argparse.Namespace], Heartbeat],
) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        name,
        help=summary,
        description=f"{summary[0].upper()}{summary[1:]}; wait for a heartbeat to confirm it.",
    )
    parser.add_argument(
        "--timeout",
        type=positive_float,
        default=1.0,
        help="seconds to wait for the confirming heartbeat (default: %(default)s)",
    )

    def run(args: argparse.Namespace) -> int:
        with connect(args) as robot:
            hb = request(robot, args)
            warnings = f" (warnings: {', '.join(hb.warnings)})" if hb.warnings else ""
            print(f"node {robot.node_id}: {hb.state}{warnings}")
        return 0

    parser.set_defaults(func=run)
    return parser
