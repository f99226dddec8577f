"""``ddrive goto X Y [THETA] [--reverse-ok]``: drive to a pose on the robot's own control."""

from __future__ import annotations

import argparse
import math

from . import connect, format_pose, progress
from ._args import Subparsers, add_command, add_timeout_option, finite_float


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "goto", _do_goto)
    parser.add_argument("x", type=finite_float, metavar="X", help="m")
    parser.add_argument("y", type=finite_float, metavar="Y", help="m")
    parser.add_argument("theta", type=finite_float, nargs="?", metavar="THETA", help="rad")
    add_goal_options(parser)


def add_goal_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--reverse-ok", action="store_true", help="the robot may back up to a goal")
    add_timeout_option(parser, 60.0, "give up after S seconds (default: %(default)s)", "S")


def _do_goto(args: argparse.Namespace) -> int:
    """drive to a pose (CMD_GOTO) and print the final pose error

    Send CMD_GOTO for (X, Y, THETA) in the odometry frame and repeat it (feeding the
    watchdog) until GOAL_STATUS says REACHED; show the distance left, then print the final
    pose error against ODOM_POSE and SIM_TRUTH. Without THETA any heading is accepted. The
    robot must be ACTIVE.
    """
    with connect(args) as robot:
        robot.require_active()
        robot.wait_for(lambda r: r.pose is not None, robot.response_timeout, "ODOM_POSE")
        pose = robot.pose
        assert pose is not None
        start = math.hypot(args.x - pose.x, args.y - pose.y)
        with progress("goto", max(start, 1e-3), unit="m") as update:

            def show(_index: int, distance: float) -> None:
                update(start - distance, f"goto: {distance * 1000:.0f} mm left")

            result = robot.goto(
                args.x,
                args.y,
                args.theta,
                reverse_ok=args.reverse_ok,
                timeout=args.timeout,
                progress=show,
            )
        print(f"reached in {result.seconds:.2f} s: {format_pose(result.odom)}")
        print("\n".join(result.lines()))
    return 0
