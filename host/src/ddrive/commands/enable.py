"""``ddrive enable``: IDLE -> ACTIVE, confirmed by a heartbeat."""

from __future__ import annotations

import argparse

from ._state import add_state_subparser


def add_subparser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    add_state_subparser(
        subparsers,
        "enable",
        "enable the motors (IDLE -> ACTIVE)",
        lambda robot, args: robot.enable(args.timeout),
    )
