"""``ddrive path FILE.csv``: drive through the poses of a file, rows ``x,y[,theta]``."""

from __future__ import annotations

import argparse
import itertools
import math
import re

from . import connect, format_pose, progress
from ._args import HEADING_DEG, POSITION_M, Subparsers, add_command, input_file
from .goto import add_goal_options, at_rest, check_reached

#: A header row: names only (``x,y,theta``), never numbers or other separators.
_HEADER = re.compile(r"[A-Za-z_][A-Za-z0-9_ ()]*")
#: Goals in a path file at most (the host refills the robot's queue of 16).
MOST_ROWS = 10000

Row = tuple[float, float, float | None]


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "path", _do_path)
    parser.add_argument(
        "file", type=path_file, metavar="FILE.csv", help="rows x,y[,theta]: m, m, degrees"
    )
    add_goal_options(parser)
    parser.set_defaults(timeout=300.0)


def read_path(text: str) -> list[Row]:
    """Rows ``x,y[,theta]``: metres, metres, degrees (-180..180), in the odometry frame.

    Blank lines and ``#`` comments are skipped; a first row of names only (``x,y,theta``)
    is a header. Anything else that is not two or three numbers in range is an error
    naming the line (``ValueError``)."""
    out: list[Row] = []
    header_seen = False
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        if not out and not header_seen and all(_HEADER.fullmatch(c) for c in cells):
            header_seen = True
            continue
        if len(cells) not in (2, 3):
            raise ValueError(f"line {n}: {line!r} is not x,y[,theta] (comma-separated)")
        try:
            x, y = POSITION_M(cells[0]), POSITION_M(cells[1])
            theta = math.radians(HEADING_DEG(cells[2])) if len(cells) == 3 else None
        except argparse.ArgumentTypeError as exc:
            raise ValueError(f"line {n}: {exc} (row x,y[,theta]: m, m, degrees)") from None
        out.append((x, y, theta))
        if len(out) > MOST_ROWS:
            raise ValueError(f"line {n}: more than {MOST_ROWS} rows")
    if not out:
        raise ValueError("no x,y[,theta] rows")
    return out


def path_file(text: str) -> list[Row]:
    """argparse type: the goals of a path file (``read_path``), read before anything is
    sent: a bad file is an argument error."""
    path = input_file(text)
    try:
        data = path.read_bytes()
        if b"\0" in data:
            raise ValueError("a binary file, not rows x,y[,theta]")
        goals = read_path(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise argparse.ArgumentTypeError(f"{text}: not a text file of rows x,y[,theta]") from None
    except (OSError, ValueError) as exc:
        why = getattr(exc, "strerror", None) or str(exc)
        raise argparse.ArgumentTypeError(f"{text}: {why}") from None
    return goals


def _do_path(args: argparse.Namespace) -> int:
    """drive through the poses of a CSV file and print the final pose error

    Queue the rows x,y[,theta] (metres, metres, degrees -180..180; odometry frame) of FILE
    as CMD_GOTO goals: the robot passes the intermediate ones without stopping and stops
    at the last. Shows the goal index and distance left, then waits for the robot to come
    to rest and prints the pose error there. The robot must be ACTIVE.
    """
    from ..square import Odometer

    goals: list[Row] = args.file
    with progress("path", float(len(goals)), unit="goals") as update, connect(args) as robot:
        robot.require_active()
        robot.wait_for(lambda r: r.pose is not None, robot.response_timeout, "ODOM_POSE")
        start = robot.pose
        assert start is not None
        corners = [(start.x, start.y), *((x, y) for x, y, _ in goals)]
        planned = sum(math.dist(a, b) for a, b in itertools.pairwise(corners))

        def show(index: int, distance: float) -> None:
            update(index, f"goal {index + 1}/{len(goals)}: {distance * 1000:.0f} mm left")

        with Odometer(robot) as odometer:
            result = robot.follow(
                goals, reverse_ok=args.reverse_ok, timeout=args.timeout, progress=show
            )
        odometer.require(planned, f"path {len(goals)} goals")
        result = at_rest(robot, result)
        check_reached(robot, result)
        update(len(goals), f"goal {len(goals)}/{len(goals)} reached")
    print(f"{len(goals)} goals in {result.seconds:.2f} s: {format_pose(result.odom)}")
    print("\n".join(result.lines()))
    return 0
