"""Figure 11: CMD_GOTO posture regulation (docs/goto.md) on the simulator, judged
against the plant's truth.

Row 11a per robot file: from 50 seeded random start poses to goals within 3 m (any
bearing, any goal heading, REVERSE_OK set), one deterministic `--replay` log each at
`--speed 0`: SET_POSE the start, ENABLE, CMD_GOTO at once and repeated every 50 ms
(it feeds the watchdog) until 1 s after GOAL_STATUS could say REACHED, with
`--truth --log --tx-log`. From the runs: the final pose error of the plant's truth
(mapped into the odometry frame through the start pose) against the goal, median and
worst, mm and degrees; the time from the first CMD_GOTO to GOAL_STATUS REACHED against
a rotate-translate-rotate lower bound with the same speed and acceleration limits
(trapezoidal profiles, forward or reverse, whichever is shorter); how many runs backed
up (odom_v < -0.05 m/s) although the goal was in front (x > 0 in the start frame).
Targets: worst <= 10 mm and <= 1 deg, median time <= 1.5 x the bound.

Row 11b: a 2 m square path (3 corners passed, the 4th reached with the start heading)
at max_linear_speed 0.5 m/s, for several goal_blend settings: the truth's worst
cross-track error on the straight parts (farther than 0.5 m from a corner) of the three
legs that end at a passed corner (the last leg bends into the goal heading), and the
corner cut (closest approach to each passed corner), informational.

    .venv/bin/python tools/bench/fig11_goto.py [--quick] [robots/a.ini robots/b.ini ...]
"""
from __future__ import annotations

import math
import random
import sys
from pathlib import Path

from common import (
    MSG,
    ROOT,
    SIM,
    CandumpLog,
    Ctx,
    Row,
    main_for,
    median,
    param_write,
    read_csv,
    run,
)

RUNS = 50
SEED = 15
REPEAT_S = 0.05
MAX_S = 30.0  # a run that has not reached its goal by then counts as a miss
FLAG_APPEND, FLAG_ANY_HEADING, FLAG_REVERSE_OK = 1, 2, 4


def default_robots() -> list[Path]:
    """The default robot, and robots/heavy.ini, robots/small.ini where they exist."""
    out = [ROOT / "robots" / "default.ini"]
    out += [p for p in (ROOT / "robots" / "heavy.ini", ROOT / "robots" / "small.ini") if p.exists()]
    return out


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def defaults() -> dict[str, float]:
    """Speed and acceleration limits: the DBC's defaults (GenSigStartValue), physical."""
    msg = MSG["PARAM_RESPONSE"]
    out: dict[str, float] = {}
    for name in ("max_linear_speed", "max_angular_speed", "max_linear_accel", "max_angular_accel"):
        sig = msg.get_signal_by_name(f"value_{name}")
        out[name] = float(sig.dbc.attributes["GenSigStartValue"].value) * float(sig.scale)
    return out


def trapezoid_s(dist: float, vmax: float, amax: float) -> float:
    """Shortest time over `dist` from rest to rest with |v| <= vmax, |a| <= amax."""
    if dist <= 0:
        return 0.0
    if dist >= vmax * vmax / amax:
        return dist / vmax + vmax / amax
    return 2.0 * math.sqrt(dist / amax)


def rtr_bound(start: tuple[float, float, float], goal: tuple[float, float, float], lim: dict[str, float]) -> float:
    """Rotate-translate-rotate lower bound, forward or reverse."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    d = math.hypot(dx, dy)
    los = math.atan2(dy, dx)
    best = math.inf
    for face in (los, los + math.pi):
        t = trapezoid_s(abs(wrap(face - start[2])), lim["max_angular_speed"], lim["max_angular_accel"])
        t += trapezoid_s(d, lim["max_linear_speed"], lim["max_linear_accel"])
        t += trapezoid_s(abs(wrap(goal[2] - face)), lim["max_angular_speed"], lim["max_angular_accel"])
        best = min(best, t)
    return best


def goal_frames(log: CandumpLog, t0: float, t1: float, goals: list[tuple[float, float, float | None]]) -> None:
    """The goals at t0 (the first replaces the queue), then the newest one repeated to t1."""
    def flags(i: int) -> int:
        f = 0 if i == 0 else FLAG_APPEND
        return f | (FLAG_ANY_HEADING if goals[i][2] is None else 0) | FLAG_REVERSE_OK

    def add(t: float, i: int) -> None:
        x, y, th = goals[i]
        log.add(t, "CMD_GOTO", x=x, y=y, theta=th or 0.0, goal_id=i + 1, flags=flags(i))

    for i in range(len(goals)):
        add(t0, i)
    t = round(t0 + REPEAT_S, 6)
    while t < t1:
        add(t, len(goals) - 1)
        t = round(t + REPEAT_S, 6)


def goal_events(tx_log: Path) -> list[tuple[float, dict]]:
    """(time s, decoded GOAL_STATUS) of every GOAL_STATUS the firmware sent."""
    gs = MSG["GOAL_STATUS"]
    out = []
    t_first = None
    for line in tx_log.read_text().splitlines():
        ts, _ch, frame = line.split()
        fid, data = frame.split("#")
        t = float(ts.strip("()"))
        if t_first is None:
            t_first = t
        if int(fid, 16) & 0x1F == gs.frame_id & 0x1F:
            out.append((t, gs.decode(bytes.fromhex(data))))
    return out


def one_goto(ctx: Ctx, robot: Path, k: int, start: tuple[float, float, float],
             goal: tuple[float, float, float], lim: dict[str, float]) -> dict[str, float]:
    log = CandumpLog()
    log.add(0.001, "SET_POSE", x=start[0], y=start[1], theta=start[2])
    log.add(0.002, "SET_STATE", request=1)
    t_goal = 0.010
    bound = rtr_bound(start, goal, lim)
    goal_frames(log, t_goal, t_goal + min(MAX_S, 3 * bound + 5.0), [goal])
    name = f"goto_{robot.stem}_{k}"
    path = log.write(ctx.path(f"{name}.log"))
    csv, tx = ctx.path(f"{name}.csv"), ctx.path(f"{name}.tx.log")
    run([SIM, "--robot", robot, "--replay", path, "--speed", "0", "--truth", "--log", csv,
         "--tx-log", tx])
    ev = goal_events(tx)
    reached = [t for t, d in ev if str(d["status"]) == "REACHED"]
    c = read_csv(csv)
    # the plant starts at its origin, the odometry at `start`: truth in the odometry frame
    cs, sn = math.cos(start[2]), math.sin(start[2])
    x = start[0] + cs * c["x"][-1] - sn * c["y"][-1]
    y = start[1] + sn * c["x"][-1] + cs * c["y"][-1]
    th = start[2] + c["theta"][-1]
    ex, ey = goal[0] - start[0], goal[1] - start[1]
    in_front = cs * ex + sn * ey > 0
    return {
        "pos_mm": 1000 * math.hypot(x - goal[0], y - goal[1]),
        "head_deg": abs(math.degrees(wrap(th - goal[2]))),
        "time_s": (reached[0] - t_goal) if reached else math.inf,
        "bound_s": bound,
        "reversed_in_front": float(in_front and min(c["odom_v"]) < -0.05),
        "in_front": float(in_front),
    }


def gotos(ctx: Ctx, robot: Path) -> Row:
    lim = defaults()
    rng = random.Random(SEED)
    n = 10 if ctx.quick else RUNS
    res = []
    for k in range(n):
        start = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi))
        r, a = 3.0 * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
        goal = (start[0] + r * math.cos(a), start[1] + r * math.sin(a), rng.uniform(-math.pi, math.pi))
        res.append(one_goto(ctx, robot, k, start, goal, lim))
    pos = [r["pos_mm"] for r in res]
    head = [r["head_deg"] for r in res]
    ratio = [r["time_s"] / r["bound_s"] for r in res if r["bound_s"] > 0]
    missed = sum(1 for r in res if math.isinf(r["time_s"]))
    rev = int(sum(r["reversed_in_front"] for r in res))
    front = int(sum(r["in_front"] for r in res))
    ok = max(pos) <= 10.0 and max(head) <= 1.0 and median(ratio) <= 1.5 and missed == 0
    value = (f"{robot.name}: final error median {median(pos):.2f} mm / {median(head):.3f} deg, "
             f"worst {max(pos):.2f} mm / {max(head):.3f} deg; time / RTR bound median "
             f"{median(ratio):.2f} (worst {max(ratio):.2f}); reversed with the goal in front "
             f"{rev}/{front}; not reached {missed}/{n}")
    how = (f"{n} seeded ({SEED}) random starts (|x|,|y| <= 1 m, any heading), goals within 3 m, "
           "REVERSE_OK; `ddrive-sim --robot R --replay goto_R_k.log --speed 0 --truth --log "
           "--tx-log`: SET_POSE, ENABLE, CMD_GOTO repeated every 50 ms; truth at the end of "
           "the run vs the goal; time to GOAL_STATUS REACHED vs rotate-translate-rotate at "
           "the default limits")
    return Row("11a goto from random starts", value, "worst <= 10 mm, <= 1 deg; median time <= 1.5x RTR",
               ok, how, extra={"robot": str(robot), "runs": res})


def square_path(ctx: Ctx, blend_m: float, side: float = 2.0, speed: float = 0.5,
                robot: Path | None = None) -> dict[str, float]:
    log = CandumpLog()
    log.add_raw(0.0, *param_write("max_linear_speed", speed))
    log.add_raw(0.0005, *param_write("goal_blend", blend_m))
    log.add(0.002, "SET_STATE", request=1)
    corners = [(side, 0.0, None), (side, side, None), (0.0, side, None), (0.0, 0.0, 0.0)]
    goal_frames(log, 0.010, 0.010 + 8 * side / speed + 5.0, corners)
    name = f"path_{round(blend_m * 1000)}mm"
    path = log.write(ctx.path(f"{name}.log"))
    csv, tx = ctx.path(f"{name}.csv"), ctx.path(f"{name}.tx.log")
    run([SIM, "--robot", robot or ROOT / "robots" / "default.ini", "--replay", path, "--speed", "0",
         "--truth", "--log", csv, "--tx-log", tx])
    c = read_csv(csv)
    pts = list(zip(c["x"], c["y"]))
    legs = [((0.0, 0.0), (side, 0.0)), ((side, 0.0), (side, side)), ((side, side), (0.0, side)),
            ((0.0, side), (0.0, 0.0))]
    cross = 0.0
    # the legs that end at a passed corner; the last one's approach is shaped by the goal
    # heading (it arrives turning from -y to +x), not a straight-line task
    for (ax, ay), (bx, by) in legs[:3]:
        ux, uy = (bx - ax) / side, (by - ay) / side
        for x, y in pts:
            along = (x - ax) * ux + (y - ay) * uy
            if 0.5 < along < side - 0.5:
                across = abs(-(x - ax) * uy + (y - ay) * ux)
                if across < 0.5:  # this leg's points, not another's
                    cross = max(cross, across)
    cut = max(min(math.hypot(x - cx, y - cy) for x, y in pts) for cx, cy, _ in corners[:3])
    reached = [t for t, d in goal_events(tx) if str(d["status"]) == "REACHED"]
    return {"blend_mm": blend_m * 1000, "cross_mm": cross * 1000, "cut_mm": cut * 1000,
            "time_s": reached[0] - 0.010 if reached else math.inf}


def paths(ctx: Ctx) -> Row:
    blends = [0.02, 0.05, 0.1, 0.2]
    res = [square_path(ctx, b) for b in blends]
    value = "; ".join(f"blend {r['blend_mm']:.0f} mm: cross-track {r['cross_mm']:.1f} mm, "
                      f"corner cut {r['cut_mm']:.1f} mm, {r['time_s']:.2f} s" for r in res)
    how = ("2 m square path (3 corners passed, the last reached), max_linear_speed 0.5 m/s, "
           "`ddrive-sim --replay path_Bmm.log --speed 0 --truth --log`; cross-track: worst "
           "distance of the truth from the leg farther than 0.5 m from its corners; corner cut: "
           "worst closest approach to a passed corner")
    return Row("11b goto path at 0.5 m/s", value, "info", None, how, extra={"runs": res})


def measure(ctx: Ctx, robots: list[Path] | None = None) -> list[Row]:
    rows = [gotos(ctx, r) for r in (robots or default_robots())]
    rows.append(paths(ctx))
    return rows


if __name__ == "__main__":
    files = [Path(a).resolve() for a in sys.argv[1:] if not a.startswith("--")]
    main_for(lambda ctx: measure(ctx, files or None))
