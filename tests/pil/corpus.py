"""The PIL regression corpus (docs/pil.md): deterministic `--replay` runs that cover every path
of the firmware, built with tools/bench/common.py's frame helpers (cantools on proto/ddrive.dbc,
so no id, scale or layout is written here). Each scenario is a replay log plus ddrive-sim
arguments; tests/pil/test_pil.py runs each through tools/pil-diff on the PIL images, and the
bench (tools/bench/fig17_pil.py) counts instructions per step on the same runs, by path.
"""
from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "bench"))
from common import MSG, CandumpLog, msg_id, param_index, param_write, wheel_step_log

OP_SAVE = 2  # PARAM_REQUEST op SAVE (proto/ddrive.dbc VAL_ 40 op)


@dataclass
class Scenario:
    name: str
    build: Callable[[], CandumpLog]
    args: list[str] = field(default_factory=list)  # more ddrive-sim arguments
    nvm: str | None = None  # "fresh": an empty store; "saved": the store the "save" scenario left
    path: str = "drive"  # which per-path row of the bench it feeds (docs/pil.md)


def _param_op(op: int) -> tuple[int, bytes]:
    return msg_id("PARAM_REQUEST"), MSG["PARAM_REQUEST"].encode(
        {"op": op, "index": 0, "value_node_id": 1}, scaling=False, strict=False)


def _drive(end: float = 2.0, v: float = 0.4, w: float = 0.6) -> CandumpLog:
    """ENABLE, then CMD_VELOCITY (v, w) every 20 ms to `end`, then silence: the watchdog's
    CMD_TIMEOUT and its STOP ramp."""
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))
    log.add(0.005, "SET_STATE", request=1)
    t = 0.02
    while t < end:
        log.add(t, "CMD_VELOCITY", linear=v, angular=w if t < end / 2 else -w)
        t = round(t + 0.02, 6)
    return log


def _idle() -> CandumpLog:
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))
    log.add_raw(1.0, msg_id("PARAM_REQUEST"), MSG["PARAM_REQUEST"].encode(
        {"op": 0, "index": param_index("speed_kp"), "value_speed_kp": 0}, scaling=False, strict=False))
    return log


def _estop() -> CandumpLog:
    log = _drive(1.5)
    log.add(0.7, "ESTOP")
    log.add(0.9, "CLEAR_FAULTS")
    log.add(0.95, "SET_STATE", request=1)
    return log


def _goto() -> CandumpLog:
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))
    log.add(0.001, "SET_POSE", x=0.0, y=0.0, theta=0.0)
    log.add(0.002, "SET_STATE", request=1)
    goals = [(0.6, 0.0, None), (0.6, 0.6, 1.57)]
    t = 0.01
    while t < 6.0:
        for i, (x, y, th) in enumerate(goals if t == 0.01 else goals[-1:]):
            k = i if t == 0.01 else len(goals) - 1
            flags = (0 if k == 0 else 1) | (2 if th is None else 0) | 4  # APPEND, ANY_HEADING, REVERSE_OK
            log.add(t, "CMD_GOTO", x=x, y=y, theta=th or 0.0, goal_id=k + 1, flags=flags)
        t = round(t + 0.1, 6)
    return log


def _calibration() -> CandumpLog:
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))
    log.add(0.05, "SET_STATE", request=2)
    return log


def _e2e() -> CandumpLog:
    """e2e_mode CHECK, then protected frames (alive counter and CRC from the host's encoder), one
    with a corrupt CRC and one replayed (a stale counter)."""
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))
    log.add_raw(0.001, *param_write("e2e_mode", 1))
    log.add(0.005, "SET_STATE", request=1)
    t = 0.02
    last = b""
    while t < 1.0:
        log.add(t, "CMD_VELOCITY", linear=0.3, angular=0.2)
        last = log.lines[-1][2]
        t = round(t + 0.02, 6)
    bad = bytearray(last)
    bad[-1] ^= 0x5A
    log.add_raw(0.5005, msg_id("CMD_VELOCITY"), bytes(bad))
    log.add_raw(0.6005, msg_id("CMD_VELOCITY"), last)
    return log


def _save() -> CandumpLog:
    log = CandumpLog()
    log.add_raw(0.0, *param_write("odom_period", 1))
    log.add_raw(0.002, *param_write("speed_kp", 0.05))
    log.add_raw(0.003, *param_write("cmd_timeout", 0.3))
    log.add_raw(0.010, *_param_op(OP_SAVE))
    log.add_raw(0.020, *param_write("speed_kp", 0.06))
    log.add_raw(0.030, *_param_op(OP_SAVE))
    return log


def _step() -> CandumpLog:
    return wheel_step_log(10.0, 0.2, 1.0)


DRIVE_FAULTS = [
    "encoder-dead-left@0.5", "wheel-stall-right@0.5", "motor-open-left@0.5", "battery-sag@0.5+0.5:8.5",
    "can-rx-drop@0:30", "can-bus-off@0.5+0.1", "can-tx-fail@0.3+0.4:40",
]

SCENARIOS: list[Scenario] = [
    Scenario("idle", _idle, path="idle"),
    Scenario("wheel-step", _step),
    Scenario("drive-watchdog", _drive),
    Scenario("drive-epoch-wrap", _drive, ["--epoch-us", str(2**32 - 700_000)]),
    Scenario("estop", _estop),
    Scenario("goto", _goto, path="goto"),
    Scenario("calibration", _calibration, ["--duration", "8"], path="calibration"),
    Scenario("e2e", _e2e, path="e2e"),
    Scenario("save", _save, nvm="fresh", path="save"),
    Scenario("load-saved", _drive, nvm="saved"),
    *[Scenario(f"fault-{f.split('@')[0]}", _drive, ["--fault", f]) for f in DRIVE_FAULTS],
]

BY_NAME = {s.name: s for s in SCENARIOS}
