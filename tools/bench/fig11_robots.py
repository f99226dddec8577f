"""Figure 11: every robot of robots/ through `--robot FILE` alone (docs/robots.md).

For each robot file, three deterministic `--replay` runs at `--speed 0`, the
simulator seeding its empty parameter store with the file's factory
configuration (nothing else is written):

- tracking: CMD_VELOCITY 0.4 m/s for 3 s, then 1 rad/s in place for 3 s; the
  plant's true v and omega averaged over the last second of each;
- step: acceleration limits off, CMD_WHEELS at 60 % of the robot's no-load top
  wheel speed on both wheels; 10-90 % rise of the true wheel speeds against the
  lower bound the robot's current limit and battery allow (`ddrive-sim
  --print-factory`: bang-bang at the current limit), overshoot, mean error;
- square: figure 7's 4 laps of a 1 m square at 0.5 m/s (16 m), odometry against
  the plant at the end.

Every run also checks that no fault was raised. tests/integration/test_robots.py
asserts the issue's bounds on the same functions.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from common import (
    ROOT,
    SIM,
    CandumpLog,
    Ctx,
    Row,
    crossing,
    main_for,
    param_write,
    read_csv,
    run,
    wheel_step_log,
)
from fig7_square import TURN_S, unwrapped, wrap
from fig7_square import make_log as square_log

ROBOTS = sorted((ROOT / "robots").glob("*.ini"))
IDEAL = [p for p in ROBOTS if p.name != "realistic.ini"]  # the realistic one has its own figures


def factory(robot: Path) -> dict[str, Any]:
    """The robot file's factory configuration and physical figures (JSON of --print-factory)."""
    out = run([SIM, "--print-factory", "--robot", robot]).stdout
    return dict(json.loads(out))


def replay(ctx: Ctx, robot: Path, log: Path | str, duration: float, name: str) -> dict[str, list[float]]:
    csvp = ctx.path(f"{name}.csv")
    run([SIM, "--robot", robot, "--replay", log, "--speed", "0", "--duration", f"{duration:.3f}", "--log", csvp])
    return read_csv(csvp)


def faults_seen(c: dict[str, list[float]]) -> int:
    bits = 0
    for f in c["faults"]:
        bits |= int(f)
    return bits


def tracking(ctx: Ctx, robot: Path, pre: list[tuple[int, bytes]] | None = None,
             name: str | None = None) -> dict[str, float]:
    """0.4 m/s then 1 rad/s; `pre`: frames (id, data) written first (figure 12's constants)."""
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))
    for i, frame in enumerate(pre or []):
        log.add_raw(0.0002 * (i + 1), *frame)
    log.add(0.001, "SET_STATE", request=1)
    t = 0.01
    while t < 6.0:
        lin, ang = (0.4, 0.0) if t < 3.0 else (0.0, 1.0)
        log.add(t, "CMD_VELOCITY", linear=lin, angular=ang)
        t = round(t + 0.02, 6)
    name = name or f"track-{robot.stem}"
    c = replay(ctx, robot, log.write(ctx.path(f"{name}.log")), 6.0, name)
    v = [x for tt, x in zip(c["t"], c["v"]) if 2.0 <= tt < 3.0]
    w = [x for tt, x in zip(c["t"], c["omega"]) if 5.0 <= tt < 6.0]
    return {"v": sum(v) / len(v), "omega": sum(w) / len(w), "faults": faults_seen(c)}


def step(ctx: Ctx, robot: Path, fac: dict[str, Any], pre: list[tuple[int, bytes]] | None = None,
         name: str | None = None) -> dict[str, float]:
    """The 60 % wheel step; `pre`: frames (id, data) written first (figure 12's constants)."""
    target = 0.6 * fac["figures"]["top_wheel_speed_rad_s"]
    t_step, end = 0.5, 2.0
    log = wheel_step_log(target, t_step, end, pre)
    name = name or f"step-{robot.stem}"
    c = replay(ctx, robot, log.write(ctx.path(f"{name}.log")), end, name)
    i0 = next(i for i, x in enumerate(c["t"]) if x >= t_step - 1e-9)
    rise, over, err = 0.0, 0.0, 0.0
    for side in ("left", "right"):
        y = c[f"{side}_speed"]
        t10 = crossing(c["t"], y, 0.1 * target, i0)
        t90 = crossing(c["t"], y, 0.9 * target, i0)
        rise = max(rise, (t90 - t10) if t10 is not None and t90 is not None else math.inf)
        over = max(over, (max(y[i0:]) - target) / target)
        win = [abs(v - target) for x, v in zip(c["t"], y) if t_step + 0.5 <= x <= t_step + 1.0 + 1e-9]
        err = max(err, sum(win) / len(win) / target)
    return {"target": target, "rise_s": rise, "bound_s": fac["figures"]["step_60_rise_bound_s"],
            "overshoot": max(0.0, over), "mean_err": err, "faults": faults_seen(c)}


def square(ctx: Ctx, robot: Path) -> dict[str, float]:
    """Figure 7's square on this robot: two passes, the second with the turn time scaled by
    what the firmware's odometry said a turn was (as a host on odometry would)."""
    log, dur = square_log(ctx, TURN_S, f"sq1-{robot.stem}")
    c1 = replay(ctx, robot, log, dur, f"sq1-{robot.stem}")
    per_turn = unwrapped(c1["odom_theta"])[-1] / 16
    turn_s = round(TURN_S * (math.pi / 2) / per_turn, 3) if per_turn > 0.5 else TURN_S
    log, dur = square_log(ctx, turn_s, f"sq-{robot.stem}")
    c = replay(ctx, robot, log, dur, f"sq-{robot.stem}")
    return {"pos_m": math.hypot(c["odom_x"][-1] - c["x"][-1], c["odom_y"][-1] - c["y"][-1]),
            "heading_rad": abs(wrap(c["odom_theta"][-1] - c["theta"][-1])),
            "worst_pos_m": max(math.hypot(ox - x, oy - y)
                               for ox, oy, x, y in zip(c["odom_x"], c["odom_y"], c["x"], c["y"])),
            "faults": faults_seen(c)}


def robot_rows(ctx: Ctx, robot: Path) -> list[Row]:
    """Tracking, step and square rows of one robot file (figure 14 uses it on realistic.ini)."""
    fac = factory(robot)
    tr, st, sq = tracking(ctx, robot), step(ctx, robot, fac), square(ctx, robot)
    name = robot.name
    lin_err, ang_err = abs(tr["v"] / 0.4 - 1), abs(tr["omega"] / 1.0 - 1)
    rows = [
        Row(f"11 {name}: tracking 0.4 m/s / 1 rad/s", f"{lin_err * 100:.2f} % / {ang_err * 100:.2f} %",
            "<= 2 %", lin_err <= 0.02 and ang_err <= 0.02 and tr["faults"] == 0,
            f"`ddrive-sim --robot robots/{name} --replay track.log --speed 0`; true v over 2-3 s = "
            f"{tr['v']:.4f} m/s, omega over 5-6 s = {tr['omega']:.4f} rad/s; faults {tr['faults']}"),
        Row(f"11 {name}: step to 60 % of top wheel speed, rise", f"{st['rise_s'] * 1e3:.1f} ms",
            f"<= 1.3 x {st['bound_s'] * 1e3:.1f} ms (current-limit bound)",
            st["rise_s"] <= 1.3 * st["bound_s"] and st["faults"] == 0,
            f"CMD_WHEELS 0 -> {st['target']:.2f} rad/s, accel limits off; the bound is bang-bang at the "
            f"robot's current_limit {fac['params']['current_limit']:.3g} A and {robot.stem}'s battery "
            f"(`ddrive-sim --print-factory`); worse wheel; x{st['rise_s'] / st['bound_s']:.2f} of the bound"),
        Row(f"11 {name}: step overshoot / mean error 0.5-1.0 s", f"{st['overshoot'] * 100:.2f} % / "
            f"{st['mean_err'] * 100:.3f} %", "<= 5 % / <= 1 %", st["overshoot"] <= 0.05 and st["mean_err"] <= 0.01,
            f"same run; gains kp {fac['params']['speed_kp']:.4g}, ki {fac['params']['speed_ki']:.4g} from "
            f"control_bandwidth {fac['params']['control_bandwidth']:.3g} Hz (docs/robots.md §2)"),
        Row(f"11 {name}: 16 m square, odometry vs truth at the end",
            f"{sq['pos_m'] * 1e3:.2f} mm, {math.degrees(sq['heading_rad']):.3f} deg", "<= 10 mm, <= 0.1 deg",
            sq["pos_m"] <= 0.010 and math.degrees(sq["heading_rad"]) <= 0.1 and sq["faults"] == 0,
            f"figure 7's replay on this robot; worst on the way {sq['worst_pos_m'] * 1e3:.2f} mm; "
            f"faults {sq['faults']}; top speed {fac['figures']['top_speed_m_s']:.2f} m/s"),
    ]
    return rows


def measure(ctx: Ctx) -> list[Row]:
    return [row for robot in IDEAL for row in robot_rows(ctx, robot)]


if __name__ == "__main__":
    main_for(measure)
