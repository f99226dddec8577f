"""``ddrive wheels LEFT RIGHT --duration S``: stream CMD_WHEELS, stop, print the pose."""

from __future__ import annotations

import argparse

from ._args import Number, Subparsers
from .drive import add_stream_command, run_stream


def add_subparser(subparsers: Subparsers) -> None:
    add_stream_command(
        subparsers,
        "wheels",
        _do_wheels,
        ("left", Number("rad/s", dbc=("signal", "CMD_WHEELS", "left"))),
        ("right", Number("rad/s", dbc=("signal", "CMD_WHEELS", "right"))),
    )


def _do_wheels(args: argparse.Namespace) -> int:
    """stream CMD_WHEELS for a while, then stop and print the final pose

    Stream CMD_WHEELS wheel speeds at --rate for --duration seconds, then send zero and
    print the final pose. The robot must be ACTIVE.
    """
    return run_stream(args, wheels=True)
