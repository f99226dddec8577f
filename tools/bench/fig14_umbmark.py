"""Figure 14: the firmware on robots/realistic.ini (docs/imperfections.md), and UMBmark
with its correction (docs/imperfections.md §10, Borenstein & Feng 1996).

Rows 14a: the figures of the ideal robots (figure 11's tracking, step and 16 m square,
figure 13's goto from random starts) on the realistic robot, same functions.

Rows 14b: UMBmark. A square of side L = 4 m (as in the paper) driven on odometry as
the paper drives it, `ddrive umbmark`'s square (`ddrive.umbmark.square_goals`, at its
defaults 0.3 m/s and 1 rad/s): for each corner, one CMD_GOTO straight to it (any
heading) that stops there, then one that turns in place to the next leg's heading; each
goal sent once the previous one is REACHED (in the replay: after a budget, and the run
fails unless the tx log shows it REACHED within it), RUNS times
clockwise and RUNS times counter-clockwise, each run one deterministic `--replay` at
`--speed 0 --truth` with its own noise seed (`--seed k`). eps = true - odometry at
the end (start frame) from the --log; `ddrive.umbmark.UmbmarkResult` gives the centres
of gravity, E_max,syst, E_b and E_d. The correction (`ddrive umbmark --apply`'s:
wheel_separation x E_b, wheel_diameter_ratio x E_d, composed with the values in force)
is written at the start of every run of the second round. E_b and E_d come from the
exact square model (eqs. 10.5-10.7, `ddrive umbmark`'s default); target: E_max,syst
reduced >= 10 x (the paper's figure for its correction). An informational row reads the
same 'before' runs with the paper's first-order equations (10.2-10.4) and applies that
correction instead. The next row repeats the whole with the robot file's *random*
imperfections (encoder noise and missed counts, current noise) off, labelled so: it
shows how much of the remaining error is the noise floor; the systematic imperfections
are the file's, untouched. The last row is a 1 m square.
"""
from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import fig11_robots as f11
import fig13_goto as f13
from common import (
    MSG,
    ROOT,
    SIM,
    CandumpLog,
    Ctx,
    Row,
    main_for,
    param_write,
    read_csv,
    run,
)
from ddrive.umbmark import EndError, UmbmarkResult, corrections, square_goals

REALISTIC = ROOT / "robots" / "realistic.ini"
SIDE_M = 4.0
SPEED_M_S, TURN_RAD_S = 0.3, 1.0  # ddrive umbmark's defaults
RUNS = 5
# replay budget per goal beyond the nominal leg / turn time (the run fails if a goal is not
# REACHED within it: check_reached)
LEG_SLACK_S, TURN_SLACK_S = 4.0, 3.0
TARGET = 10.0
NOISE_KEYS = ("encoder_noise_counts", "encoder_miss_probability", "current_noise_a")


def ratio_default() -> float:
    """wheel_diameter_ratio as the firmware starts (the DBC's default: the factory
    configuration leaves it, docs/robots.md §4)."""
    sig = MSG["PARAM_RESPONSE"].get_signal_by_name("value_wheel_diameter_ratio")
    return float(sig.raw_initial) * float(sig.scale)


def quiet_robot(ctx: Ctx) -> Path:
    """realistic.ini with its random imperfections set to 0 (the rest as in the file)."""
    text = REALISTIC.read_text()
    for key in NOISE_KEYS:
        text, n = re.subn(rf"(?m)^{key}\s*=.*$", f"{key} = 0", text)
        assert n == 1, f"{REALISTIC.name} has no single {key}"
    path = ctx.path("realistic-quiet.ini")
    path.write_text(text)
    return path


def square_frames(log: CandumpLog, t0: float, side: float, clockwise: bool) -> list[tuple[float, int]]:
    """`ddrive umbmark`'s square (`ddrive.umbmark.square_goals`: the same goals, flags and
    order; the odometry starts at the start frame's origin): each goal on its own (no APPEND),
    repeated every REPEAT_S until the next one is sent after a budget for its leg or turn.
    Returns (time sent, goal_id) of each goal, for `check_reached`."""
    out = []
    t = t0
    for i, (x, y, th) in enumerate(square_goals(side, clockwise)):
        budget = side / SPEED_M_S + LEG_SLACK_S if th is None else (math.pi / 2) / TURN_RAD_S + TURN_SLACK_S
        out.append((t, i + 1))
        end = t + budget
        while t < end:
            log.add(t, "CMD_GOTO", x=x, y=y, theta=th or 0.0, goal_id=i + 1,
                    flags=f13.FLAG_ANY_HEADING if th is None else 0)
            t = round(t + f13.REPEAT_S, 6)
    out.append((t, 0))
    return out


def check_reached(name: str, tx: Path, sends: list[tuple[float, int]]) -> None:
    """Each goal REACHED (GOAL_STATUS) before the next one was sent: the robot stopped at
    every corner and after every turn, as in `ddrive umbmark` (which waits for it)."""
    ev = f13.goal_events(tx)
    for (t_sent, gid), (t_next, _) in zip(sends, sends[1:]):
        reached = [t for t, d in ev if d["goal_id"] == gid and str(d["status"]) == "REACHED"
                   and t_sent <= t]
        if not reached or reached[0] > t_next:
            raise RuntimeError(f"{name}: goal {gid} not REACHED within its budget "
                               f"({t_next - t_sent:.2f} s): raise LEG_SLACK_S/TURN_SLACK_S")


def one_square(ctx: Ctx, robot: Path, clockwise: bool, seed: int, params: dict[str, float],
               name: str, side: float = SIDE_M) -> EndError:
    """One UMBmark square; eps = true - odometry at the end, in the start frame."""
    log = CandumpLog()
    pre = [("odom_period", 10), ("max_linear_speed", SPEED_M_S), ("max_angular_speed", TURN_RAD_S),
           *params.items()]
    for k, (p, v) in enumerate(pre):
        log.add_raw(0.0005 * k, *param_write(p, v))
    log.add(0.005, "SET_STATE", request=1)
    sends = square_frames(log, 0.010, side, clockwise)
    end = sends[-1][0]
    path = log.write(ctx.path(f"{name}.log"))
    csv, tx = ctx.path(f"{name}.csv"), ctx.path(f"{name}.tx.log")
    run([SIM, "--robot", robot, "--replay", path, "--speed", "0", "--truth", "--seed", str(seed),
         "--duration", f"{end + 0.5:.3f}", "--log", csv, "--tx-log", tx], timeout=1200)
    check_reached(name, tx, sends)
    c = read_csv(csv)
    if any(int(f) for f in c["faults"]):
        raise RuntimeError(f"{name}: a fault was raised")
    # start frame: truth's first pose (odometry starts at 0, 0, 0)
    x0, y0, th0 = c["x"][0], c["y"][0], c["theta"][0]
    dx, dy = c["x"][-1] - x0, c["y"][-1] - y0
    tx_, ty = math.cos(th0) * dx + math.sin(th0) * dy, -math.sin(th0) * dx + math.cos(th0) * dy
    return EndError(tx_ - c["odom_x"][-1], ty - c["odom_y"][-1])


def umbmark(ctx: Ctx, robot: Path, params: dict[str, float], runs: int, tag: str,
            side: float = SIDE_M, method: str = "exact") -> UmbmarkResult:
    track = params.get("wheel_separation", f11.factory(robot)["params"]["wheel_separation"])
    cw = tuple(one_square(ctx, robot, True, 1 + k, params, f"{tag}-cw{k}", side) for k in range(runs))
    ccw = tuple(one_square(ctx, robot, False, 101 + k, params, f"{tag}-ccw{k}", side) for k in range(runs))
    return UmbmarkResult(side, float(track), cw, ccw, method=method)


def paper_form(r: UmbmarkResult) -> str:
    return (f"x_cg,cw {r.cg_cw.x * 1e3:+.1f} y_cg,cw {r.cg_cw.y * 1e3:+.1f} / x_cg,ccw "
            f"{r.cg_ccw.x * 1e3:+.1f} y_cg,ccw {r.cg_ccw.y * 1e3:+.1f} mm; E_max,syst "
            f"{r.e_max_syst_m * 1e3:.1f} mm; E_b {r.e_b:.5f} E_d {r.e_d:.5f}")


def before_after(ctx: Ctx, robot: Path, runs: int, tag: str, side: float = SIDE_M,
                 method: str = "exact", before: UmbmarkResult | None = None) -> dict[str, Any]:
    """UMBmark, its correction by `method`, UMBmark again; `before` reuses earlier runs
    (the same end errors read by another method)."""
    if before is None:
        before = umbmark(ctx, robot, {}, runs, f"{tag}-before", side, method)
    before = dataclasses.replace(before, method=method)
    fix = corrections(before, ratio_default())
    params = {"wheel_separation": fix.track_m, "wheel_diameter_ratio": fix.diameter_ratio}
    after = umbmark(ctx, robot, params, runs, f"{tag}-after", side, method)
    factor = before.e_max_syst_m / after.e_max_syst_m if after.e_max_syst_m > 0 else math.inf
    return {"before": before, "after": after, "params": params, "factor": factor}


def kinematic_end(side: float, clockwise: bool, radii: tuple[float, float], track: float,
                  track_odo: float, ratio_odo: float, r_nom: float, n: int = 400) -> EndError:
    """The paper's square on an ideal kinematic robot with true wheel radii `radii` (left,
    right) and track `track`: on each leg both wheels turn as the odometry (track_odo,
    ratio_odo, mean radius r_nom) says is straight, at each corner oppositely as it says is
    90 degrees in place; the true end is the error (the odometry ends at the start)."""
    rl_o, rr_o = r_nom * 2 / (ratio_odo + 1), r_nom * 2 / (1 / ratio_odo + 1)
    s = -1.0 if clockwise else 1.0
    x = y = th = 0.0
    turn = s * track_odo * (math.pi / 2) / 2
    for _ in range(4):
        for phi_l, phi_r in ((side / rl_o, side / rr_o), (-turn / rl_o, turn / rr_o)):
            dl, dr = radii[0] * phi_l / n, radii[1] * phi_r / n
            for _ in range(n):
                dth = (dr - dl) / track
                x += (dl + dr) / 2 * math.cos(th + dth / 2)
                y += (dl + dr) / 2 * math.sin(th + dth / 2)
                th += dth
    return EndError(x, y)


def kinematic_factor(robot: Path, side: float, method: str) -> tuple[float, float]:
    """(E_max,syst before, after) mm of one correction by `method` on the ideal kinematic
    robot with the robot file's radii and effective track: what the method can do at best."""
    import configparser
    ini = configparser.ConfigParser(inline_comment_prefixes=(";",))
    ini.read(robot)
    imp, r_nom = ini["imperfections"], float(ini["wheel"]["radius_m"])
    radii = (float(imp["wheel_radius_left_m"]), float(imp["wheel_radius_right_m"]))
    track, b_nom = float(imp["effective_track_m"]), float(ini["body"]["wheel_separation_m"])

    def measure(b_odo: float, ratio: float) -> UmbmarkResult:
        return UmbmarkResult(side, b_odo, (kinematic_end(side, True, radii, track, b_odo, ratio, r_nom),),
                             (kinematic_end(side, False, radii, track, b_odo, ratio, r_nom),), method)

    before = measure(b_nom, 1.0)
    fix = corrections(before, 1.0)
    after = measure(fix.track_m, fix.diameter_ratio)
    return before.e_max_syst_m * 1e3, after.e_max_syst_m * 1e3


METHOD_TEXT = {"exact": "the exact square model (eqs. 10.5-10.7, `ddrive umbmark`'s default)",
               "first-order": "the paper's first-order equations (10.2-10.4, `ddrive umbmark --first-order`)"}


def umbmark_row(label: str, res: dict[str, Any], runs: int, note: str, robot: Path = REALISTIC,
                judged: bool = True) -> Row:
    b, a, f = res["before"], res["after"], res["factor"]
    ok = f >= TARGET
    kb, ka = kinematic_factor(robot, b.side_m, b.method)
    why = "" if ok else (
        f"; {'MISS' if judged else 'below 10 x'}, why: the corrected robot still measures E_b {a.e_b:.5f}, "
        f"E_d {a.e_d:.5f}: the estimate leaves that much of the error at L = {b.side_m:g} m "
        f"(alpha {math.degrees(b.alpha_rad):.2f}, beta {math.degrees(b.beta_rad):.2f} deg): an ideal "
        f"kinematic robot with the file's radii and track, driven exactly so, goes {kb:.1f} -> "
        f"{ka:.1f} mm (x{kb / ka if ka > 0 else math.inf:.1f}) with the same method; the runs' spread about their "
        f"centres of gravity (the noise floor) is {spread_mm(a):.1f} mm")
    return Row(
        f"14b UMBmark {label}, {b.method}: E_max,syst before / after the correction",
        f"{b.e_max_syst_m * 1e3:.1f} mm / {a.e_max_syst_m * 1e3:.1f} mm (x{f:.1f})",
        f">= {TARGET:.0f} x" if judged else "info", ok if judged else None,
        f"{b.side_m:g} m square, {runs} runs CW + {runs} CCW, legs and turns in place (a CMD_GOTO each, "
        f"stopping) at {SPEED_M_S} m/s, {TURN_RAD_S} rad/s, `ddrive-sim --robot robots/realistic.ini --replay sq.log --speed 0 --truth "
        f"--seed k`{note}; E_b, E_d by {METHOD_TEXT[b.method]}. Before: {paper_form(b)}. Applied: wheel_separation "
        f"{res['params']['wheel_separation']:.6f} m, wheel_diameter_ratio "
        f"{res['params']['wheel_diameter_ratio']:.6f}. After: {paper_form(a)}{why}",
        extra={"before": b.as_dict(), "after": a.as_dict(), "factor": f, "applied": res["params"]})


def spread_mm(r: UmbmarkResult) -> float:
    """Largest distance of a run's end error from its direction's centre of gravity."""
    out = 0.0
    for runs, cg in ((r.cw, r.cg_cw), (r.ccw, r.cg_ccw)):
        out = max(out, *(math.hypot(e.x - cg.x, e.y - cg.y) for e in runs))
    return out * 1e3


def measure(ctx: Ctx) -> list[Row]:
    runs = 2 if ctx.quick else RUNS
    rows = f11.robot_rows(ctx, REALISTIC)
    rows = [Row("14a" + r.figure[2:], r.value, r.target, r.ok, r.how, r.extra) for r in rows]
    g = f13.gotos(ctx, REALISTIC)
    rows.append(Row(f"14a goto from random starts, {REALISTIC.name}", g.value, g.target, g.ok, g.how, g.extra))
    res = before_after(ctx, REALISTIC, runs, "umb")
    rows.append(umbmark_row("realistic.ini", res, runs, ""))
    paper = before_after(ctx, REALISTIC, runs, "umbp", method="first-order", before=res["before"])
    rows.append(umbmark_row("realistic.ini", paper, runs, " (the same 'before' runs)", judged=False))
    quiet = quiet_robot(ctx)
    rows.append(umbmark_row("realistic.ini, random imperfections off (encoder noise, missed counts, "
                            "current noise = 0)", before_after(ctx, quiet, runs, "umbq"), runs,
                            " on a copy of the file with " + ", ".join(NOISE_KEYS) + " = 0", quiet))
    rows.append(umbmark_row("realistic.ini, 1 m square", before_after(ctx, REALISTIC, runs, "umb1", 1.0),
                            runs, " (the side `tests/integration/test_umbmark.py` uses)"))
    return rows


if __name__ == "__main__":
    main_for(measure)
