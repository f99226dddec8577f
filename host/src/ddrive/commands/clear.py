"""``ddrive clear``: CLEAR_FAULTS, confirmed by a heartbeat with no latched fault."""

from __future__ import annotations

import argparse

from ._state import add_state_subparser


def add_subparser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    add_state_subparser(
        subparsers,
        "clear",
        "clear latched faults and ESTOP (-> IDLE)",
        lambda robot, args: robot.clear_faults(args.timeout),
    )
