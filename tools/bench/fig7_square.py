"""docs/targets.md figure 7: odometry against the plant after 4 laps of a 1 m square at
0.5 m/s (16 m of legs), default robot and default limits.

A deterministic `--replay` log at `--speed 0` (CMD_VELOCITY every 20 ms; a command
change falls on a whole millisecond): ENABLE, then 16 times: a leg at 0.5 m/s for
2.0 s (the 2 m/s^2 ramp loses 62.5 mm going up and gives it back coming down, so
the commanded leg is 1 m), 0.4 s at rest, a left turn in place at 1.5 rad/s for
pi/3 s (pi/2; the 10 rad/s^2 ramp is symmetric likewise), 0.4 s at rest; then
1 s at rest; odom_period is set to 1 ms first (it changes only the telemetry), so
the --log has a row every 1 ms. From the --log: the firmware's
odometry (odom_x, odom_y, odom_theta) against the plant's truth (x, y, theta of
the axle midpoint A), at the end and the worst on the way. Deterministic: 1 run.
"""
from __future__ import annotations

import math

from common import SIM, CandumpLog, Ctx, Row, main_for, param_write, read_csv, run

V = 0.5
LEG_S = 2.0
W = 1.5
TURN_S = (math.pi / 2) / W
REST_S = 0.4
LAPS = 4


def make_log(ctx: Ctx, turn_s: float = TURN_S, name: str = "square") -> tuple[str, float]:
    """(path, duration): the square as a sequence of constant commands."""
    segs: list[tuple[float, float, float]] = []  # (duration, v, w)
    for _ in range(4 * LAPS):
        segs += [(LEG_S, V, 0.0), (REST_S, 0.0, 0.0), (turn_s, 0.0, W), (REST_S, 0.0, 0.0)]
    segs.append((1.0, 0.0, 0.0))
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))  # a --log row every 1 ms (telemetry only)
    log.add(0.001, "SET_STATE", request=1)
    t = 0.010
    for dur, v, w in segs:
        end = round(t + dur, 3)  # whole ms
        k = t
        while k < end - 1e-9:
            log.add(k, "CMD_VELOCITY", linear=v, angular=w)
            k = round(k + 0.02, 6)
        t = end
    return str(log.write(ctx.path(f"{name}.log"))), t


def unwrapped(a: list[float]) -> list[float]:
    out = [a[0]]
    for x in a[1:]:
        out.append(out[-1] + wrap(x - out[-1]))
    return out


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def measure(ctx: Ctx) -> list[Row]:
    # pass 1: the nominal turn time; the turns come out a little long or short (the wheel
    # loops' tracking and the CoM offset), so pass 2 scales the turn time by what the
    # firmware's own odometry says a turn was (as a host driving on odometry would)
    log, dur = make_log(ctx, TURN_S, "square_pass1")
    p1 = ctx.path("square_pass1.csv")
    run([SIM, "--replay", log, "--speed", "0", "--duration", f"{dur:.3f}", "--log", p1])
    c1 = read_csv(p1)
    per_turn = unwrapped(c1["odom_theta"])[-1] / (4 * LAPS)
    turn_s = round(TURN_S * (math.pi / 2) / per_turn, 3) if per_turn > 0.5 else TURN_S
    log, dur = make_log(ctx, turn_s)
    csvp = ctx.path("square.csv")
    run([SIM, "--replay", log, "--speed", "0", "--duration", f"{dur:.3f}", "--log", csvp])
    c = read_csv(csvp)
    pos = [math.hypot(ox - x, oy - y) for ox, oy, x, y in zip(c["odom_x"], c["odom_y"], c["x"], c["y"])]
    ang = [abs(wrap(ot - th)) for ot, th in zip(c["odom_theta"], c["theta"])]
    path_m = sum(math.hypot(c["x"][i] - c["x"][i - 1], c["y"][i] - c["y"][i - 1]) for i in range(1, len(c["x"])))
    turned = c["theta"][-1]
    end_pos, end_ang = pos[-1], ang[-1]
    worst_pos, worst_ang = max(pos), max(ang)
    tw = c["t"][pos.index(worst_pos)]
    how = (f"`ddrive-sim --replay square.log --speed 0 --duration {dur:.3f} --log square.csv`; 16 legs of "
           f"0.5 m/s x 2.0 s and 16 turns of 1.5 rad/s x {turn_s:.3f} s (pi/3 s = {TURN_S:.3f} s scaled by a first "
           f"pass, whose turns were {math.degrees(per_turn):.2f} deg by odometry), 0.4 s rests; plant truth: "
           f"{path_m:.3f} m driven, heading {math.degrees(turned):.2f} deg (4 x 360 = 1440), ends at "
           f"({c['x'][-1] * 1e3:+.1f}, {c['y'][-1] * 1e3:+.1f}) mm; odom_period 1 ms, --log rows every 1 ms; "
           f"deterministic, 1 run")
    return [
        Row("7 odometry vs plant, 4 laps of a 1 m square: position at the end", f"{end_pos * 1e3:.2f} mm",
            "<= 10 mm", end_pos <= 0.010, how),
        Row("7 ... position, worst along the path", f"{worst_pos * 1e3:.2f} mm", "<= 10 mm", worst_pos <= 0.010,
            f"max over {len(pos)} log rows (at t = {tw:.2f} s); same run"),
        Row("7 ... heading at the end", f"{math.degrees(end_ang):.3f} deg", "<= 0.1 deg",
            math.degrees(end_ang) <= 0.1, "|wrap(odom_theta - theta)|; same run"),
        Row("7 ... heading, worst along the path", f"{math.degrees(worst_ang):.3f} deg", "<= 0.1 deg",
            math.degrees(worst_ang) <= 0.1, "max over the log rows; same run"),
    ]


if __name__ == "__main__":
    main_for(measure)
