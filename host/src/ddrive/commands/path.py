"""``ddrive path FILE.csv``: drive through the poses of a file, rows ``x,y[,theta]``."""

from __future__ import annotations

import argparse
from pathlib import Path

from . import connect, format_pose, progress
from ._args import Subparsers, add_command
from .goto import add_goal_options


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "path", _do_path)
    parser.add_argument("file", type=Path, metavar="FILE.csv")
    add_goal_options(parser)
    parser.set_defaults(timeout=300.0)


def _do_path(args: argparse.Namespace) -> int:
    """drive through the poses of a CSV file and print the final pose error

    Queue the rows x,y[,theta] (m, m, rad; odometry frame) of FILE as CMD_GOTO goals: the
    robot passes the intermediate ones without stopping and stops at the last. Shows the
    goal index and distance left, then prints the final pose error. The robot must be
    ACTIVE.
    """
    from ..errors import DdriveError
    from ..goals import read_path

    try:
        goals = read_path(args.file.read_text())
    except (OSError, ValueError) as exc:
        raise DdriveError(f"{args.file}: {exc}") from exc
    with progress("path", float(len(goals)), unit="goals") as update, connect(args) as robot:

        def show(index: int, distance: float) -> None:
            update(index, f"goal {index + 1}/{len(goals)}: {distance * 1000:.0f} mm left")

        result = robot.follow(
            goals, reverse_ok=args.reverse_ok, timeout=args.timeout, progress=show
        )
        update(len(goals), f"goal {len(goals)}/{len(goals)} reached")
    print(f"{len(goals)} goals in {result.seconds:.2f} s: {format_pose(result.odom)}")
    print("\n".join(result.lines()))
    return 0
