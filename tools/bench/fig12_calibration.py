"""Figure 12: calibration from wrong motor constants, on every robot of robots/
(docs/calibration.md).

For each robot file, deterministic `--replay` runs at `--speed 0`: the simulator
seeds the store with the robot file's factory configuration (the right geometry),
then the log WRITEs the DEFAULT robot's motor_resistance, motor_back_emf, speed_kp
and speed_ki (the commissioning case: datasheet constants of another motor),
requests SET_STATE CALIBRATE and, when the run is over, READs the four back.
Reported per robot: the calibration time (CALIBRATING in the --log), the error
of each constant against the robot file, the axle's wander (the plant's true
pose of A), and figure 11's 60 % wheel step before (default robot's constants)
and after (the calibrated ones).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import fig11_robots as f11
from common import (
    DB,
    MSG,
    SIM,
    CandumpLog,
    Ctx,
    Row,
    main_for,
    msg_id,
    param_index,
    param_write,
    read_csv,
    run,
)

CONSTANTS = ("motor_resistance", "motor_back_emf", "speed_kp", "speed_ki")
CALIBRATING = 5
CALIB_END_S = 12.0  # a run takes about 6 s of simulated time


def parse_tx(path: Path) -> list[tuple[float, int, bytes]]:
    out = []
    for line in path.read_text().splitlines():
        ts, _, frame = line.split()
        fid, data = frame.split("#")
        out.append((float(ts.strip("()")), int(fid, 16), bytes.fromhex(data)))
    return out


def calibrate(ctx: Ctx, robot: Path, start: dict[str, float] | None, name: str,
              extra: list[str] | None = None, estop_at: float | None = None,
              disable_at: float | None = None) -> dict[str, Any]:
    """One calibration run: write `start` (physical values), CALIBRATE at 0.05 s, read the
    constants back at CALIB_END_S. Returns the values read, CALIB_STATUS frames, the time
    spent CALIBRATING, the warnings and faults seen, and the true wander of A."""
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))
    for k, (p, v) in enumerate((start or {}).items()):
        log.add_raw(0.001 * (k + 1), *param_write(p, v))
    log.add(0.05, "SET_STATE", request=2)
    if estop_at is not None:
        log.add(estop_at, "ESTOP")
    if disable_at is not None:
        log.add(disable_at, "SET_STATE", request=0)
    for k, p in enumerate(CONSTANTS):
        log.add_raw(CALIB_END_S + 0.001 * k, msg_id("PARAM_REQUEST"),
                    MSG["PARAM_REQUEST"].encode({"op": 0, "index": param_index(p), f"value_{p}": 0},
                                                scaling=False, strict=False))
    lp = log.write(ctx.path(f"{name}.log"))
    csvp, txp = ctx.path(f"{name}.csv"), ctx.path(f"{name}.tx.log")
    run([SIM, "--robot", robot, "--replay", lp, "--speed", "0", "--duration", f"{CALIB_END_S + 0.2:.3f}",
         "--log", csvp, "--tx-log", txp, *(extra or [])])
    c = read_csv(csvp)
    values: dict[str, float] = {}
    status: list[dict[str, Any]] = []
    for t, fid, data in parse_tx(txp):
        if fid == msg_id("PARAM_RESPONSE"):
            m = DB.decode_message(MSG["PARAM_RESPONSE"].frame_id, data, decode_choices=False)
            idx = int(m["index"])
            for p in CONSTANTS:
                if idx == param_index(p) and t >= CALIB_END_S - 1e-6:
                    values[p] = float(m[f"value_{p}"])
        elif fid == msg_id("CALIB_STATUS"):
            m = DB.decode_message(MSG["CALIB_STATUS"].frame_id, data, decode_choices=False)
            status.append({"t": t, **{k: int(v) for k, v in m.items()}})
    cal_t = [t for t, s in zip(c["t"], c["state"]) if int(s) == CALIBRATING]
    x0, y0 = c["x"][0], c["y"][0]
    warn = 0
    faults = 0
    for w, f in zip(c["warnings"], c["faults"]):
        warn |= int(w)
        faults |= int(f)
    return {"values": values, "status": status, "result": status[-1]["result"] if status else None,
            "time_s": (cal_t[-1] - cal_t[0]) if cal_t else 0.0, "warnings_end": int(c["warnings"][-1]),
            "state_end": int(c["state"][-1]), "faults": faults, "warnings_seen": warn,
            "wander_m": max(math.hypot(x - x0, y - y0) for x, y in zip(c["x"], c["y"]))}


def default_constants() -> dict[str, float]:
    p = f11.factory(f11.ROOT / "robots" / "default.ini")["params"]
    return {k: float(p[k]) for k in CONSTANTS}


def truth(robot: Path) -> dict[str, float]:
    p = f11.factory(robot)["params"]
    return {k: float(p[k]) for k in CONSTANTS}


def step_with(ctx: Ctx, robot: Path, consts: dict[str, float], name: str) -> dict[str, float]:
    """Figure 11's wheel step with these constants written first."""
    fac = f11.factory(robot)
    fac = {**fac, "params": {**fac["params"], **consts}}
    return f11.step(ctx, robot, fac, pre=[param_write(k, v) for k, v in consts.items()], name=name)


def measure(ctx: Ctx) -> list[Row]:
    rows = []
    wrong = default_constants()
    for robot in f11.IDEAL:
        nm = robot.stem
        true = truth(robot)
        cal = calibrate(ctx, robot, wrong, f"cal-{nm}")
        got = cal["values"]
        err = {k: (got[k] / true[k] - 1) if k in got else math.inf for k in CONSTANTS}
        ok_c = cal["result"] == 1 and all(abs(err[k]) <= 0.03 for k in ("motor_resistance", "motor_back_emf"))
        rows.append(Row(
            f"12 {robot.name}: calibration from the default robot's constants, R / K_w error",
            f"{err['motor_resistance'] * 100:+.2f} % / {err['motor_back_emf'] * 100:+.2f} %", "within 3 %",
            ok_c, f"`ddrive-sim --robot robots/{robot.name} --replay cal.log --speed 0`: WRITE the default "
            f"robot's 4 constants, SET_STATE CALIBRATE; result {cal['result']}, CALIBRATING for "
            f"{cal['time_s']:.2f} s simulated; gains kp {err['speed_kp'] * 100:+.1f} %, ki "
            f"{err['speed_ki'] * 100:+.1f} % vs the file's rule; axle wander {cal['wander_m'] * 1e3:.1f} mm"))
        rows.append(Row(f"12 {robot.name}: axle wander during calibration", f"{cal['wander_m'] * 1e3:.1f} mm",
                        "<= 20 mm", cal["wander_m"] <= 0.020, "the plant's true pose of A, farthest from its start"))
        if not got:
            continue
        before = step_with(ctx, robot, wrong, f"stepb-{nm}")
        after = step_with(ctx, robot, got, f"stepa-{nm}")
        rows.append(Row(
            f"12 {robot.name}: 60 % wheel step after calibration, rise / overshoot",
            f"x{after['rise_s'] / after['bound_s']:.2f} of bound / {after['overshoot'] * 100:.2f} %",
            "<= 1.3 x / <= 5 %", after["rise_s"] <= 1.3 * after["bound_s"] and after["overshoot"] <= 0.05
            and after["faults"] == 0,
            f"figure 11's step; before (default robot's constants) x{before['rise_s'] / before['bound_s']:.2f} of "
            f"the bound, overshoot {before['overshoot'] * 100:.2f} %, mean error {before['mean_err'] * 100:.2f} %, "
            f"faults {before['faults']}; after: mean error {after['mean_err'] * 100:.3f} %"))
    return rows


if __name__ == "__main__":
    main_for(measure)
