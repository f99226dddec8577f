"""Sweep the wheel speed loop's `speed_kp`; report each step response's rise time and overshoot.

    python examples/kp_sweep.py -i socketcan -c vcan0 --kp 0.2 0.5 1 2 --target 10

Each step: both wheels 0 -> TARGET rad/s with CMD_WHEELS, WHEEL_STATE recorded; rise time is
10 % -> 90 % of TARGET, overshoot the peak above TARGET. Parameters are restored at the end.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence

import can

import ddrive


def step_metrics(samples: list[tuple[float, float]], target: float) -> tuple[float, float]:
    """(10-90 % rise time in s, overshoot in %) of (t, speed) samples of a step to target.

    The rise time is NaN if the speed never reaches 90 % of the target.
    """
    t10 = next((t for t, v in samples if v >= 0.1 * target), math.nan)
    t90 = next((t for t, v in samples if v >= 0.9 * target), math.nan)
    peak = max((v for _, v in samples), default=0.0)
    return t90 - t10, max(0.0, 100.0 * (peak - target) / target)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Sweep speed_kp, measure step responses.")
    parser.add_argument("-i", "--interface", default="socketcan")
    parser.add_argument("-c", "--channel", default="vcan0")
    parser.add_argument("-n", "--node", type=int, default=1)
    parser.add_argument("--kp", type=float, nargs="+", default=[0.2, 0.5, 1.0, 2.0])
    parser.add_argument("--target", type=float, default=10.0, help="wheel rad/s")
    parser.add_argument("--duration", type=float, default=1.0, help="s per step")
    args = parser.parse_args(argv)

    with (
        can.Bus(interface=args.interface, channel=args.channel) as bus,
        ddrive.Robot(bus, node_id=args.node) as robot,
    ):
        saved = {n: robot.param_get(n) for n in ("speed_kp", "max_angular_accel")}
        samples: list[tuple[float, float]] = []

        def record(_name: str, value: object) -> None:
            if isinstance(value, ddrive.Wheels):
                samples.append((value.timestamp, value.left_speed))

        robot.add_listener(record)
        try:
            robot.param_set("max_angular_accel", 0)  # 0 = no limit: see the loop alone
            robot.enable()
            print(f"{'speed_kp':>10} {'rise ms':>8} {'overshoot %':>12}")
            for kp in args.kp:
                kp_now = robot.param_set("speed_kp", kp)
                robot.drive_wheels(0.0, 0.0, duration=0.5)  # start from rest
                samples.clear()
                robot.drive_wheels(args.target, args.target, duration=args.duration)
                rise, overshoot = step_metrics(list(samples), args.target)
                print(f"{kp_now:10.3f} {1000 * rise:8.1f} {overshoot:12.1f}")
        finally:
            robot.remove_listener(record)
            robot.drive_wheels(0.0, 0.0, duration=0.5)
            for name, value in saved.items():
                robot.param_set(name, value)


if __name__ == "__main__":
    main()
