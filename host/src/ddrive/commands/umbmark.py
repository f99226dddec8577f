"""``ddrive umbmark SIDE [--runs N] [--apply]``: UMBmark, the bidirectional square test."""

from __future__ import annotations

import argparse
import json

from . import connect, progress
from ._args import SIDE_M, Subparsers, add_command, add_json_option, count_of
from .square import add_speed_options


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(
        subparsers,
        "umbmark",
        _do_umbmark,
        help="UMBmark: measure the systematic odometry errors E_b and E_d",
        description="Borenstein and Feng's UMBmark (1996): drive RUNS clockwise and RUNS "
        "counter-clockwise squares of side SIDE metres on odometry, as the paper does "
        "(straight legs to the corners, a stop and a 90 degree turn in place at each), take "
        "each end-position error against SIM_TRUTH (start ddrive-sim with --truth), and "
        "report the centres of gravity of the errors, the track error E_b and the "
        "wheel-diameter ratio E_d (docs/imperfections.md section 10). The robot must be ACTIVE.",
    )
    parser.add_argument("side", type=SIDE_M, metavar="SIDE", help="side length, m")
    parser.add_argument(
        "--runs", type=count_of("runs"), default=5, help="runs per direction (default: %(default)s)"
    )
    add_speed_options(parser, turn_speed=1.0)
    parser.add_argument(
        "--apply",
        action="store_true",
        help="write the corrections to the robot (not saved): wheel_separation x E_b and "
        "wheel_diameter_ratio x E_d (the mean radius stays wheel_radius)",
    )
    parser.add_argument(
        "--first-order",
        action="store_const",
        dest="method",
        const="first-order",
        default="exact",
        help="E_b and E_d from the paper's first-order equations (10.2-10.4) instead of the "
        "exact square model (10.5-10.7), which also holds for large errors or long sides",
    )
    add_json_option(parser)


def _do_umbmark(args: argparse.Namespace) -> int:
    from ..umbmark import apply_corrections, run_umbmark, runs_text

    with connect(args) as robot:
        robot.require_active()
        radius = robot.param_get("wheel_radius")
        total = 16.0 * args.runs
        with progress(f"umbmark {args.side:g} m", total, unit="segments") as update:
            result = run_umbmark(
                robot,
                args.side,
                runs=args.runs,
                speed_m_s=args.speed,
                turn_rad_s=args.turn_speed,
                progress=update,
                method=args.method,
            )
        print(f"umbmark {args.side:g} m, {runs_text(args.runs)} each way")
        print("\n".join(result.lines(radius)))
        if args.apply:
            print("\n".join(apply_corrections(robot, result, radius)))
    if args.json is not None:
        args.json.write_text(json.dumps(result.as_dict(radius), indent=2) + "\n")
    return 0
