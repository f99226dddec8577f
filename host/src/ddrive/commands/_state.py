"""What ``enable``, ``disable``, ``estop`` and ``clear`` share: request, confirm, report."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING

from . import connect
from ._args import Subparsers, add_command, add_timeout_option, capitalized, help_texts

if TYPE_CHECKING:
    from ..robot import Robot
    from ..telemetry import Heartbeat


def add_state_subparser(
    subparsers: Subparsers,
    name: str,
    request: Callable[[Robot, argparse.Namespace], Heartbeat],
) -> argparse.ArgumentParser:
    """Add command ``name``: ``request(robot, args)``, whose docstring's one line is the
    command's line in ``ddrive --help``, then report the heartbeat that confirms it."""

    def run(args: argparse.Namespace) -> int:
        with connect(args) as robot:
            hb = request(robot, args)
            warnings = f" (warnings: {', '.join(hb.warnings)})" if hb.warnings else ""
            print(f"node {robot.node_id}: {hb.state}{warnings}")
        return 0

    summary, _ = help_texts(request)
    parser = add_command(
        subparsers,
        name,
        run,
        help=summary,
        description=f"{capitalized(summary)}; wait for a heartbeat to confirm it.",
    )
    add_timeout_option(
        parser, 1.0, "seconds to wait for the confirming heartbeat (default: %(default)s)"
    )
    return parser
