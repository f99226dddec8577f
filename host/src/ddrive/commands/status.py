"""``ddrive status``: one snapshot of the robot; fails if no heartbeat comes within 1 s."""

from __future__ import annotations

import argparse
import contextlib

from . import connect, format_pose
from ._args import Subparsers, add_command, add_timeout_option


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "status", _do_status)
    add_timeout_option(
        parser,
        1.0,
        "seconds to wait for a heartbeat, and then for telemetry (default: %(default)s)",
    )


def _do_status(args: argparse.Namespace) -> int:
    """one snapshot: state, faults, warnings, pose, twist, battery

    Print one snapshot of the robot. Exits 1 if no heartbeat comes in time.
    """
    from ..errors import NoResponse
    from ..robot import Robot

    with connect(args) as robot:
        hb = robot.wait_heartbeat(args.timeout)

        # The simulator sends SIM_TRUTH in every odometry period, after that period's
        # ODOM_POSE: once a second ODOM_POSE has come, a SIM_TRUTH has too if there is one.
        poses = 0

        def count(name: str, _value: object) -> None:
            nonlocal poses
            poses += name == "ODOM_POSE"

        def complete(r: Robot) -> bool:
            odometry = None not in (r.pose, r.twist, r.wheels, r.power)
            return odometry and (r.truth is not None or poses >= 2)

        robot.add_listener(count)
        with contextlib.suppress(NoResponse):  # telemetry may be off (a long odom_period)
            robot.wait_for(complete, args.timeout, "telemetry")
        robot.remove_listener(count)
        twist, wheels, power, truth = robot.twist, robot.wheels, robot.power, robot.truth
        lines = [
            f"node {robot.node_id} on {args.interface} {args.channel}: {hb.state}",
            f"  faults    {', '.join(hb.faults) or 'none'}",
            f"  warnings  {', '.join(hb.warnings) or 'none'}",
            f"  rx_errors {hb.rx_errors}   counter {hb.counter}",
            f"  pose      {format_pose(robot.pose)}",
            "  twist     "
            + ("-" if twist is None else f"{twist.linear:.3f} m/s  {twist.angular:.3f} rad/s"),
            "  wheels    "
            + (
                "-"
                if wheels is None
                else f"left {wheels.left_speed:.2f} rad/s {wheels.left_voltage:.2f} V   "
                f"right {wheels.right_speed:.2f} rad/s {wheels.right_voltage:.2f} V"
            ),
            "  battery   "
            + (
                "-"
                if power is None
                else f"{power.battery_voltage:.2f} V   current left {power.left_current:.3f} A  "
                f"right {power.right_current:.3f} A"
            ),
        ]
        if truth is not None:
            lines.append(f"  truth     {format_pose(truth)}")
        print("\n".join(lines))
    return 0
