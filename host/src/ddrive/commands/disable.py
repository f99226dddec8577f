"""``ddrive disable``: ACTIVE -> IDLE, confirmed by a heartbeat."""

from __future__ import annotations

import argparse

from ._state import add_state_subparser


def add_subparser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    add_state_subparser(
        subparsers,
        "disable",
        "disable the motors (ACTIVE -> IDLE)",
        lambda robot, args: robot.disable(args.timeout),
    )
