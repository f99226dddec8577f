"""Drive a square with the ddrive API, on the host: CMD_VELOCITY at 50 Hz, each leg at a
constant speed holding its heading until the odometry has covered the side, then a turn in
place to the next heading; it prints the closing error on odometry.

    python examples/square.py -i socketcan -c vcan0 --side 0.5 --speed 0.2

(`ddrive square` drives its square differently: a path of CMD_GOTO goals that the
firmware's posture regulation follows, docs/goto.md, compared with SIM_TRUTH.)
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence

import can

import ddrive


def wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def pose(robot: ddrive.Robot) -> ddrive.Pose:
    p = robot.pose
    assert p is not None
    return p


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Drive a square with the ddrive API.")
    parser.add_argument("-i", "--interface", default="socketcan")
    parser.add_argument("-c", "--channel", default="vcan0")
    parser.add_argument("-n", "--node", type=int, default=1)
    parser.add_argument("--side", type=float, default=0.5, help="m")
    parser.add_argument("--speed", type=float, default=0.2, help="m/s")
    parser.add_argument("--turn-rate", type=float, default=1.0, help="rad/s")
    args = parser.parse_args(argv)

    with (
        can.Bus(interface=args.interface, channel=args.channel) as bus,
        ddrive.Robot(bus, node_id=args.node) as robot,
    ):
        robot.enable()
        robot.wait_for(lambda r: r.pose is not None, 1.0, "ODOM_POSE")
        start = pose(robot)
        for leg in range(4):
            heading = start.theta + leg * math.pi / 2
            a = pose(robot)
            while math.hypot(pose(robot).x - a.x, pose(robot).y - a.y) < args.side:
                robot.set_velocity(args.speed, 3.0 * wrap(heading - pose(robot).theta))
                time.sleep(0.02)  # 50 Hz: well inside the watchdog's cmd_timeout
            heading += math.pi / 2
            while abs(error := wrap(heading - pose(robot).theta)) > 0.005:
                w = max(-args.turn_rate, min(args.turn_rate, 6.0 * error))
                robot.set_velocity(0.0, w)
                time.sleep(0.02)
        robot.drive(0.0, 0.0, duration=0.5)  # hold still while it settles
        end = pose(robot)
        print(
            f"closing error {1000 * math.hypot(end.x - start.x, end.y - start.y):.1f} mm, "
            f"{math.degrees(abs(wrap(end.theta - start.theta))):.2f} deg"
        )


if __name__ == "__main__":
    main()
