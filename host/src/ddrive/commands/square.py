"""``ddrive square SIDE [--speed V]``: a square on odometry feedback, and its closing error."""

from __future__ import annotations

import argparse
import json

from . import connect, progress
from ._args import (
    SIDE_M,
    SPEED,
    TURN_SPEED,
    Subparsers,
    add_command,
    add_json_option,
    count_of,
)


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "square", _do_square)
    parser.add_argument("side", type=SIDE_M, metavar="SIDE", help="side length, m")
    add_speed_options(parser, turn_speed=1.5)
    parser.add_argument(
        "--laps", type=count_of("laps"), default=1, help="squares to drive (default: %(default)s)"
    )
    add_json_option(parser)


def add_speed_options(parser: argparse.ArgumentParser, turn_speed: float) -> None:
    """``--speed V`` and ``--turn-speed W``: the top speeds on a square (also ``umbmark``)."""
    parser.add_argument(
        "--speed",
        type=SPEED,
        default=0.3,
        metavar="V",
        help="top speed on the legs, m/s (default: %(default)s)",
    )
    parser.add_argument(
        "--turn-speed",
        type=TURN_SPEED,
        default=turn_speed,
        metavar="W",
        help="top turn rate, rad/s (default: %(default)s)",
    )


def _do_square(args: argparse.Namespace) -> int:
    """drive a square on odometry and report the closing error

    Drive a counter-clockwise square of side SIDE metres as a path of CMD_GOTO goals
    (corners passed without stopping) and report the closing error in mm and degrees, also
    against SIM_TRUTH when the simulator sends it. The robot must be ACTIVE.
    """
    from ..square import run_square

    # the bar first: its import is start-up, not part of a --lockstep run's speed line
    with (
        progress(f"square {args.side:g} m", 4.0 * args.laps, unit="corners") as update,
        connect(args) as robot,
    ):
        robot.require_active()
        result = run_square(
            robot,
            args.side,
            speed_m_s=args.speed,
            turn_rad_s=args.turn_speed,
            laps=args.laps,
            progress=update,
        )
    laps = f"{args.laps} laps" if args.laps > 1 else "1 lap"
    print(f"square {args.side:g} m, {laps} at {args.speed:g} m/s in {result.seconds:.1f} s")
    print("\n".join(result.lines()))
    if args.json is not None:
        args.json.write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return 0
