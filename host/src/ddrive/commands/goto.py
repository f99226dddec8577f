"""``ddrive goto X Y [THETA] [--reverse-ok]``: drive to a pose on the robot's own control."""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import TYPE_CHECKING

from . import connect, format_pose, progress, settle
from ._args import HEADING_DEG, POSITION_M, Subparsers, add_command, add_timeout_option

if TYPE_CHECKING:
    from ..goals import GoalResult
    from ..robot import Robot


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "goto", _do_goto)
    parser.add_argument("x", type=POSITION_M, metavar="X", help="m")
    parser.add_argument("y", type=POSITION_M, metavar="Y", help="m")
    parser.add_argument(
        "theta", type=HEADING_DEG, nargs="?", metavar="THETA", help="heading, degrees"
    )
    add_goal_options(parser)


def add_goal_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--reverse-ok", action="store_true", help="the robot may back up to a goal")
    add_timeout_option(parser, 60.0, "give up after S seconds (default: %(default)s)", "S")


def at_rest(robot: Robot, result: GoalResult) -> GoalResult:
    """``result`` with the pose (and truth) of the robot at rest after it, which the error
    is then of: the robot may still move a little once its goal is REACHED."""
    still = settle(robot, timeout=5.0)
    last = robot.pose
    robot.wait_for(lambda r: r.pose is not last, robot.response_timeout, "ODOM_POSE")
    truth = robot.truth if result.truth is not None else None
    rested = dataclasses.replace(result, odom=robot.pose or result.odom, truth=truth)
    if not still:
        raise_still_moving(robot)
    return rested


def raise_still_moving(robot: Robot) -> None:
    from ..errors import StateError

    raise StateError(f"node {robot.node_id} reported the goal REACHED but did not come to rest")


def _do_goto(args: argparse.Namespace) -> int:
    """drive to a pose (CMD_GOTO) and print the final pose error

    Send CMD_GOTO for (X, Y) in metres and heading THETA in degrees (-180..180), in the
    odometry frame, and repeat it (feeding the watchdog) until GOAL_STATUS says REACHED;
    show the distance left, then wait for the robot to come to rest and print the pose
    error at rest against ODOM_POSE and SIM_TRUTH. Without THETA any heading is accepted.
    The robot must be ACTIVE.
    """
    theta = None if args.theta is None else math.radians(args.theta)
    with connect(args) as robot:
        robot.require_active()
        robot.wait_for(lambda r: r.pose is not None, robot.response_timeout, "ODOM_POSE")
        pose = robot.pose
        assert pose is not None
        start = math.hypot(args.x - pose.x, args.y - pose.y)
        with progress("goto", max(start, 1e-3), unit="m") as update:

            def show(_index: int, distance: float) -> None:
                update(start - distance, f"goto: {distance * 1000:.0f} mm left")

            result = robot.goto(
                args.x,
                args.y,
                theta,
                reverse_ok=args.reverse_ok,
                timeout=args.timeout,
                progress=show,
            )
        result = at_rest(robot, result)
        check_reached(robot, result)
        print(f"reached in {result.seconds:.2f} s: {format_pose(result.odom)}")
        print("\n".join(result.lines()))
    return 0


def check_reached(robot: Robot, result: GoalResult) -> None:
    """A REACHED goal whose pose at rest is not within the robot's own tolerance of it
    (``goal_pos_tol``, ``goal_heading_tol``; a little more for the stop) is not a success:
    ``GoalAborted`` saying so. What counts is where the robot is, not what it said."""
    from ..errors import GoalAborted

    dist, heading = result.odom_error
    pos_tol = robot.param_get("goal_pos_tol")
    if dist > 2.0 * pos_tol + 0.005:
        raise GoalAborted(
            f"node {robot.node_id} said REACHED, but its pose is {dist * 1000:.1f} mm from the "
            f"goal (goal_pos_tol {pos_tol * 1000:g} mm): it did not get there"
        )
    if heading is not None:
        head_tol = robot.param_get("goal_heading_tol")
        if abs(heading) > 2.0 * head_tol + math.radians(1.0):
            raise GoalAborted(
                f"node {robot.node_id} said REACHED, but its heading is "
                f"{math.degrees(abs(heading)):.1f} deg off the goal's: it did not get there"
            )
