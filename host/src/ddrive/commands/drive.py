"""``ddrive drive LINEAR ANGULAR --duration S``: stream CMD_VELOCITY, stop, print the pose."""

from __future__ import annotations

import argparse

from . import connect, format_pose, progress, settle
from ._args import DURATION, RATE_HZ, Handler, Number, Subparsers, add_command


def add_subparser(subparsers: Subparsers) -> None:
    add_stream_command(
        subparsers,
        "drive",
        _do_drive,
        ("linear", Number("m/s", dbc=("signal", "CMD_VELOCITY", "linear"))),
        ("angular", Number("rad/s", dbc=("signal", "CMD_VELOCITY", "angular"))),
    )


def add_stream_command(
    subparsers: Subparsers, name: str, handler: Handler, *setpoints: tuple[str, Number]
) -> None:
    """Add command ``name`` (``drive``, ``wheels``): the ``setpoints`` (name, type) it
    streams for ``--duration`` at ``--rate``."""
    parser = add_command(subparsers, name, handler)
    for setpoint, kind in setpoints:
        parser.add_argument(setpoint, type=kind, metavar=setpoint.upper(), help=kind.unit)
    parser.add_argument(
        "-d",
        "--duration",
        type=DURATION,
        required=True,
        metavar="S",
        help="seconds; the robot is commanded for no longer",
    )
    parser.add_argument(
        "--rate",
        type=RATE_HZ,
        default=50.0,
        metavar="HZ",
        help="command rate (default: %(default)s Hz)",
    )


def run_stream(args: argparse.Namespace, wheels: bool) -> int:
    """Shared by ``drive`` and ``wheels``."""
    with connect(args) as robot:
        robot.require_active()
        if wheels:
            label = f"wheels {args.left:g} {args.right:g} rad/s"
        else:
            label = f"drive {args.linear:g} m/s {args.angular:g} rad/s"
        with progress(label, max(args.duration, 1e-9)) as update:
            if wheels:
                robot.drive_wheels(args.left, args.right, args.duration, args.rate, update)
            else:
                robot.drive(args.linear, args.angular, args.duration, args.rate, update)
            update(args.duration)
        at_rest = settle(robot)
        print(f"final pose: {format_pose(robot.pose)}" + ("" if at_rest else " (still moving)"))
    return 0


def _do_drive(args: argparse.Namespace) -> int:
    """stream CMD_VELOCITY for a while, then stop and print the final pose

    Stream CMD_VELOCITY at --rate for --duration seconds (feeding the watchdog), then send
    zero and print the final pose. The robot must be ACTIVE.
    """
    return run_stream(args, wheels=False)
