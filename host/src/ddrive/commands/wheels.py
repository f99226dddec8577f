"""``ddrive wheels LEFT RIGHT --duration S``: stream CMD_WHEELS, stop, print the pose."""

from __future__ import annotations

import argparse

from ._args import Subparsers, add_command, finite_float
from .drive import add_stream_options, run_stream


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "wheels", _do_wheels)
    parser.add_argument("left", type=finite_float, metavar="LEFT", help="left wheel rad/s")
    parser.add_argument("right", type=finite_float, metavar="RIGHT", help="right wheel rad/s")
    add_stream_options(parser)


def _do_wheels(args: argparse.Namespace) -> int:
    """stream CMD_WHEELS for a while, then stop and print the final pose

    Stream CMD_WHEELS wheel speeds at --rate for --duration seconds, then send zero and
    print the final pose. The robot must be ACTIVE.
    """
    return run_stream(args, wheels=True)
