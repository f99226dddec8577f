"""Host-script scenarios shipped with ddrive (docs/campaigns.md §3): ``fn(robot, args, rng)``
drives a lockstepped ``Robot`` and returns the values it measured."""

from __future__ import annotations

import random
from typing import Any

from ..robot import Robot
from ..umbmark import apply_corrections, run_umbmark


def umbmark_then_goto(robot: Robot, args: dict[str, Any], rng: random.Random) -> dict[str, float]:
    """UMBmark (``side_m``, ``runs`` each way, at ``speed_m_s``/``turn_rad_s``), its
    correction applied (``ddrive umbmark --apply``), then a goal (``goal_x``, ``goal_y`` from
    where it stands, any heading, reversing allowed) driven on the corrected odometry.

    Returns ``e_b``, ``e_d`` (UMBmark's), ``goal_error_mm`` (against SIM_TRUTH), and
    ``goal_s`` (simulated seconds to REACHED)."""
    del rng  # the draws are the spec's
    robot.enable()
    radius = robot.param_get("wheel_radius")
    umb = run_umbmark(
        robot,
        float(args.get("side_m", 1.0)),
        runs=int(args.get("runs", 1)),
        speed_m_s=float(args.get("speed_m_s", 0.3)),
        turn_rad_s=float(args.get("turn_rad_s", 1.0)),
    )
    apply_corrections(robot, umb, radius)  # leaves the robot IDLE
    # the goal from here: odometry restarts at 0 and its frame is anchored on SIM_TRUTH
    # again, so the error is the goto's, not the squares' drift before the correction
    robot.set_pose(0.0, 0.0, 0.0)
    robot.enable()
    goal = robot.goto(float(args["goal_x"]), float(args["goal_y"]), None, reverse_ok=True)
    err = goal.truth_error
    return {
        "e_b": umb.e_b,
        "e_d": umb.e_d,
        "goal_error_mm": float("nan") if err is None else 1000.0 * err[0],
        "goal_s": goal.seconds,
    }


__all__ = ["umbmark_then_goto"]
