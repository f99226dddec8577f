"""A scenario's ``umbmark`` stage: the UMBmark squares driven bus-free on the run's own robot
before the scenario, and the correction ``ddrive umbmark --apply`` writes, as parameter
writes at the scenario's start (docs/campaigns.md §3).

Each square is ``ddrive.umbmark.square_goals`` (the goals ``ddrive umbmark`` drives), each
goal sent alone and repeated until the next one after a time budget for its leg or turn (a
replay cannot wait for GOAL_STATUS; the stage checks afterwards that every goal was REACHED
before the next one was sent, else the run is an error). The end errors go through
``ddrive.umbmark.UmbmarkResult`` (the exact square model) and ``corrections``, so the
numbers are ``ddrive umbmark``'s.
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess
from pathlib import Path
from typing import Any

from ..dbc import Protocol
from ..umbmark import (
    RADIUS_RATIO_PARAM,
    TRACK_PARAM,
    EndError,
    UmbmarkResult,
    corrections,
    square_goals,
)
from .frames import write_log

KEYS = {"side_m", "runs", "speed_m_s", "turn_rad_s", "leg_slack_s", "turn_slack_s"}
#: CMD_GOTO repeated this often while a goal stands (it feeds the watchdog, docs/goto.md)
REPEAT_S = 0.05


def square_frames(
    u: dict[str, Any], clockwise: bool
) -> tuple[list[tuple[float, str, dict[str, Any]]], list[tuple[float, int]]]:
    """The frames of one square, and (time sent, goal id) of each goal (then the end, 0)."""
    frames: list[tuple[float, str, dict[str, Any]]] = [
        (0.0, "param:odom_period", {"value": 10}),
        (0.0, "param:max_linear_speed", {"value": u["speed_m_s"]}),
        (0.0, "param:max_angular_speed", {"value": u["turn_rad_s"]}),
        (0.005, "SET_STATE", {"request": "ENABLE"}),
    ]
    sends = []
    t = 0.010
    for i, (x, y, th) in enumerate(square_goals(u["side_m"], clockwise)):
        leg = th is None
        budget = (
            u["side_m"] / u["speed_m_s"] + u["leg_slack_s"]
            if leg
            else (math.pi / 2) / u["turn_rad_s"] + u["turn_slack_s"]
        )
        sends.append((t, i + 1))
        end = t + budget
        sig = {
            "x": x,
            "y": y,
            "theta": 0.0 if th is None else th,
            "goal_id": i + 1,
            "flags": "ANY_HEADING" if leg else 0,
        }
        while t < end:
            frames.append((t, "CMD_GOTO", sig))
            t = round(t + REPEAT_S, 6)
    sends.append((t, 0))
    return frames, sends


def _reached(tx: Path, sends: list[tuple[float, int]], proto: Protocol) -> int | None:
    """The first goal not REACHED before the next one was sent, or None."""
    gs = proto.message("GOAL_STATUS")
    fid = f"{proto.frame_id('GOAL_STATUS', 1):03X}"
    reached = "REACHED"
    ev = []
    for line in tx.read_text().splitlines():
        parts = line.split()
        f, _, data = parts[2].partition("#")
        if f == fid:
            d: Any = gs.decode(bytes.fromhex(data))
            ev.append((float(parts[0].strip("()")), int(d["goal_id"]), str(d["status"])))
    for (t_sent, gid), (t_next, _) in itertools.pairwise(sends):
        if not any(g == gid and s == reached and t_sent <= t <= t_next for t, g, s in ev):
            return gid
    return None


def run_stage(
    u: dict[str, Any], robot: Path, seed: int, work: Path, sim: Path, timeout_s: float
) -> tuple[list[tuple[float, str, dict[str, Any]]], dict[str, float]]:
    """Drive ``runs`` squares each way; returns the correction as frames at t = 0 and
    the figures (E_b, E_d, E_max,syst before)."""
    import numpy as np

    proto = Protocol.load()
    work.mkdir(parents=True, exist_ok=True)
    fac = subprocess.run(
        [str(sim), "--print-factory", "--robot", str(robot)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    track = float(json.loads(fac.stdout)["params"][TRACK_PARAM])
    ratio = proto.param(RADIUS_RATIO_PARAM).default
    ends: dict[bool, list[EndError]] = {True: [], False: []}
    for k in range(int(u["runs"])):
        for cw in (True, False):
            name = f"{'cw' if cw else 'ccw'}{k}"
            frames, sends = square_frames(u, cw)
            log = write_log(work / f"{name}.log", frames, proto)
            argv = [
                str(sim),
                "--robot",
                str(robot),
                "--replay",
                str(log),
                "--speed",
                "0",
                "--seed",
                str(seed + 1 + 2 * k + cw),
                "--duration",
                f"{sends[-1][0] + 0.5:.3f}",
                "--log",
                f"{name}.csv",
                "--tx-log",
                f"{name}.tx.log",
            ]
            subprocess.run(
                argv,
                cwd=work,
                capture_output=True,
                text=True,
                timeout=timeout_s,
                check=True,
                start_new_session=True,
            )
            missed = _reached(work / f"{name}.tx.log", sends, proto)
            if missed is not None:
                raise RuntimeError(
                    f"umbmark {name}: goal {missed} not REACHED within its budget "
                    "(raise leg_slack_s / turn_slack_s)"
                )
            with (work / f"{name}.csv").open() as f:
                header = f.readline().strip().split(",")
            c = np.loadtxt(work / f"{name}.csv", delimiter=",", skiprows=1, ndmin=2)
            col = {h: c[:, i] for i, h in enumerate(header)}
            x0, y0, th0 = col["x"][0], col["y"][0], col["theta"][0]
            dx, dy = col["x"][-1] - x0, col["y"][-1] - y0
            tx_ = math.cos(th0) * dx + math.sin(th0) * dy
            ty = -math.sin(th0) * dx + math.cos(th0) * dy
            ends[cw].append(EndError(float(tx_ - col["odom_x"][-1]), float(ty - col["odom_y"][-1])))
    res = UmbmarkResult(float(u["side_m"]), track, tuple(ends[True]), tuple(ends[False]))
    corr = corrections(res, float(ratio if ratio is not None else 1.0))
    frames = [
        (0.0, f"param:{TRACK_PARAM}", {"value": corr.track_m}),
        (0.0, f"param:{RADIUS_RATIO_PARAM}", {"value": corr.diameter_ratio}),
    ]
    e_max = max(math.hypot(res.cg_cw.x, res.cg_cw.y), math.hypot(res.cg_ccw.x, res.cg_ccw.y))
    return frames, {"umb.e_b": res.e_b, "umb.e_d": res.e_d, "umb.e_max_mm": 1000 * e_max}
