"""``ddrive square SIDE [--speed V]``: a square on odometry feedback, and its closing error."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from . import connect, positive_float, progress


def _laps(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError("give at least 1 lap")
    return value


def add_subparser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "square",
        help="drive a square on odometry and report the closing error",
        description="Drive a counter-clockwise square of side SIDE metres as a path of "
        "CMD_GOTO goals (corners passed without stopping) and report the closing "
        "error in mm and degrees, also against SIM_TRUTH when the simulator sends it. "
        "The robot must be ACTIVE.",
    )
    parser.add_argument("side", type=positive_float, metavar="SIDE", help="side length, m")
    parser.add_argument(
        "--speed",
        type=positive_float,
        default=0.3,
        metavar="V",
        help="top speed on the legs, m/s (default: %(default)s)",
    )
    parser.add_argument(
        "--turn-speed",
        type=positive_float,
        default=1.5,
        metavar="W",
        help="top turn rate, rad/s (default: %(default)s)",
    )
    parser.add_argument(
        "--laps", type=_laps, default=1, help="squares to drive (default: %(default)s)"
    )
    parser.add_argument(
        "--json", type=Path, metavar="FILE", help="also write the result as JSON to FILE"
    )
    parser.set_defaults(func=_do_square)


def _do_square(args: argparse.Namespace) -> int:
    from ..square import run_square

    with connect(args) as robot:
        robot.require_active()
        with progress(f"square {args.side:g} m", 4.0 * args.laps, unit="corners") as update:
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
