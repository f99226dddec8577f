"""``ddrive estop``: stop now, confirmed by a heartbeat in ESTOP."""

from __future__ import annotations

import argparse

from ._state import add_state_subparser


def add_subparser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = add_state_subparser(
        subparsers,
        "estop",
        "emergency stop: motors off until `ddrive clear`",
        lambda robot, args: robot.estop(args.timeout, broadcast=args.broadcast),
    )
    parser.add_argument(
        "--broadcast",
        action="store_true",
        help="send to node 0 (id 0x000), which every node obeys",
    )
