"""The Hypothesis state machine: random sequences of every command (well-formed or not, with
E2E right, wrong, repeated, jumped or replayed, from three senders), every fault kind and
bus-off, and time steps, each run on the rig (rig.py), whose invariants I1..I9 are checked
after every 1 ms control step.

Values come from small pools so that sequences meet: a few goals that share ids and targets,
speeds at and beyond the limits, the protection parameters and a few others. When a sequence
breaks an invariant, its actions (the shrunk one last) are written to build/seq/found/ as a
regression case: copy the file to tests/sequence/regressions/ and name the defect.
"""

from __future__ import annotations

import json
from typing import Any

import binding
import rig
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, rule
from rig import PROTO, Rig, Violation

FOUND = binding.ROOT / "build" / "seq" / "found"

SENDERS = st.integers(0, 2)
E2E = st.sampled_from(["ok", "ok", "ok", "ok", "crc", "repeat", "jump", "old"])
SPEED = st.sampled_from([0.0, 0.2, -0.2, 0.8, -0.8, 1.5, -1.5, 3.0])
TURN = st.sampled_from([0.0, 0.5, -0.5, 3.0, -6.0])
WHEEL = st.sampled_from([0.0, 5.0, -5.0, 20.0, -30.0, 60.0])
# goals: (x, y, theta, id); a few ids with two targets each, so repeats, replacements and
# APPENDs of the same id meet
GOALS = st.sampled_from([
    (1.0, 0.0, 0.0, 1), (-1.0, 0.0, 0.0, 1), (3.0, 0.5, 1.5, 2), (-3.0, 0.0, 3.0, 2),
    (0.5, -0.5, -1.5, 3), (0.0, 0.0, 0.0, 4), (-0.5, 0.0, 0.0, 5), (10.0, 0.0, 0.0, 6),
])
FLAGS = st.sampled_from([0, 0, 1, 2, 4, 5, 6, 7, 8])  # 8: an unknown flag (rejected)
STEPS = st.sampled_from([1, 2, 5, 20, 20, 50, 100, 300, 1000])
# PARAM_REQUEST WRITE: the protection settings and a few others, at values inside and at the
# edges of the DBC's ranges (out-of-range ones too: the firmware must refuse them)
PARAMS = st.sampled_from([
    ("e2e_mode", 1), ("e2e_mode", 0), ("e2e_max_delta", 1), ("e2e_max_delta", 14),
    ("cmd_timeout", 0.0), ("cmd_timeout", 0.05), ("cmd_timeout", 0.25), ("cmd_timeout", 5.0),
    ("timeout_action", 1), ("timeout_action", 0),
    ("max_linear_speed", 0.3), ("max_linear_speed", 1.5), ("max_linear_accel", 0.2),
    ("max_linear_accel", 0.0), ("max_angular_accel", 1.0), ("current_limit", 0.5),
    ("current_limit", 4.0), ("current_limit", 0.0), ("undervoltage_trip", 11.5),
    ("speed_kp", 0.5), ("goal_blend", 0.3), ("heartbeat_period", 10),
])
FAULT_KINDS = st.sampled_from([
    binding.FAULT_ENCODER_DEAD, binding.FAULT_WHEEL_STALL, binding.FAULT_MOTOR_OPEN,
    binding.FAULT_BATTERY_SAG, binding.FAULT_CAN_BUS_OFF, binding.FAULT_CAN_TX_FAIL,
])
HOST_IDS = [PROTO.frame_id(m, rig.NODE) for m in (
    "SET_STATE", "CLEAR_FAULTS", "CMD_VELOCITY", "CMD_WHEELS", "CMD_GOTO", "SET_POSE",
    "PARAM_REQUEST")]


class Sequences(RuleBasedStateMachine):
    """One rig per example; every rule is one or a few rig actions."""

    def __init__(self) -> None:
        super().__init__()
        self.rig = Rig()
        self.actions: list[list[Any]] = []
        self.last_goal: list[Any] | None = None  # the host's current goal frame

    def _do(self, *actions: list[Any]) -> None:
        for a in actions:
            self.actions.append(a)
            try:
                self.rig.do(a)
            except Violation as exc:
                _keep(self.actions, exc)
                raise

    @initialize(check=st.booleans(), start=st.sampled_from(["idle", "active", "driving", "goal"]))
    def start(self, check: bool, start: str) -> None:
        """Where a sequence starts: e2e_mode CHECK or OFF; IDLE, ACTIVE, driving at 0.8 m/s or
        holding a far goal (so that short sequences reach the states where features meet)."""
        if check:
            self._do(_param("e2e_mode", 1), ["step", 1])
        if start != "idle":
            self._do(["send", 0, "SET_STATE", {"request": rig.REQUEST["ENABLE"]}, "ok"], ["step", 1])
        if start == "driving":
            self._do(["repeat", 20, [["send", 0, "CMD_VELOCITY", {"linear": 0.8, "angular": 0.0},
                                      "ok"], ["step", 20]]])
        if start == "goal":  # twice: with CHECK a goal counts on its twin
            self.last_goal = _goal(0, (10.0, 0.0, 0.0, 6), 0)
            self._do(["repeat", 2, [self.last_goal, ["step", 20]]], ["step", 200])

    # ------------------------------------------------------------------ commands
    @rule(who=SENDERS, request=st.sampled_from([0, 1, 1, 2, 3]), e2e=E2E)
    def set_state(self, who: int, request: int, e2e: str) -> None:
        if request == 3:  # outside the DBC's choices: a frame that does not apply
            self._do(["raw", PROTO.frame_id("SET_STATE", rig.NODE), "030000"])
            return
        self._do(["send", who, "SET_STATE", {"request": request}, e2e])

    @rule(who=SENDERS, v=SPEED, w=TURN, e2e=E2E)
    def velocity(self, who: int, v: float, w: float, e2e: str) -> None:
        self._do(["send", who, "CMD_VELOCITY", {"linear": v, "angular": w}, e2e])

    @rule(who=SENDERS, left=WHEEL, right=WHEEL, e2e=E2E)
    def wheels(self, who: int, left: float, right: float, e2e: str) -> None:
        self._do(["send", who, "CMD_WHEELS", {"left": left, "right": right}, e2e])

    @rule(who=SENDERS, v=SPEED, w=TURN, n=st.integers(1, 60))
    def drive(self, who: int, v: float, w: float, n: int) -> None:
        """A host streaming CMD_VELOCITY at 50 Hz (counters right)."""
        self._do(["repeat", n, [["send", who, "CMD_VELOCITY", {"linear": v, "angular": w}, "ok"],
                                ["step", 20]]])

    @rule(who=SENDERS, goal=GOALS, flags=FLAGS, n=st.integers(1, 100))
    def goto(self, who: int, goal: tuple[float, float, float, int], flags: int, n: int) -> None:
        """A host repeating one CMD_GOTO at 50 Hz (n = 1: a lone frame)."""
        self.last_goal = _goal(who, goal, flags)
        self._do(["repeat", n, [self.last_goal, ["step", 20]]])

    @rule(n=st.integers(1, 100))
    def repeat_goal(self, n: int) -> None:
        """The host goes on repeating its goal (after whatever happened meanwhile)."""
        if self.last_goal is not None:
            self._do(["repeat", n, [self.last_goal, ["step", 20]]])

    @rule(burst=st.lists(st.sampled_from(["ESTOP", "CLEAR_FAULTS", "DISABLE", "ENABLE"]),
                         min_size=2, max_size=3))
    def state_burst(self, burst: list[str]) -> None:
        """Several state commands in one step (lockstep makes it likely), then the step."""
        for b in burst:
            if b == "ESTOP":
                self._do(["estop", True])
            elif b == "CLEAR_FAULTS":
                self._do(["send", 0, "CLEAR_FAULTS", {}, "ok"])
            else:
                self._do(["send", 0, "SET_STATE", {"request": rig.REQUEST[b]}, "ok"])
        self._do(["step", 1])

    @rule(who=SENDERS, a=GOALS, b=GOALS, c=GOALS, flags=FLAGS, n=st.integers(1, 100))
    def path(self, who: int, a: Any, b: Any, c: Any, flags: int, n: int) -> None:
        """A path: a new goal and two APPENDs in one step, repeated at 50 Hz."""
        frames = [_goal(who, a, flags & ~1), _goal(who, b, flags | 1), _goal(who, c, flags | 1)]
        self._do(["repeat", n, [*frames, ["step", 20]]])

    @rule(who=SENDERS, n=st.integers(1, 250))
    def clear_faults(self, who: int, n: int) -> None:
        """CLEAR_FAULTS, once or every 20 ms."""
        self._do(["repeat", n, [["send", who, "CLEAR_FAULTS", {}, "ok"], ["step", 20]]])

    @rule(who=SENDERS, x=st.sampled_from([0.0, 1.0, -2.5]), theta=st.sampled_from([0.0, 3.0]))
    def set_pose(self, who: int, x: float, theta: float) -> None:
        self._do(["send", who, "SET_POSE", {"x": x, "y": 0.0, "theta": theta}, "ok"])

    @rule(who=SENDERS, p=PARAMS)
    def param_write(self, who: int, p: tuple[str, float]) -> None:
        self._do(_param(p[0], p[1], who))

    @rule(who=SENDERS, op=st.sampled_from(["READ", "SAVE", "LOAD_DEFAULTS"]), name=PARAMS)
    def param_other(self, who: int, op: str, name: tuple[str, float]) -> None:
        info = PROTO.param(name[0])
        self._do(["send", who, "PARAM_REQUEST",
                  {"op": rig.PARAM_OP[op], "index": info.index, info.signal: 0}, "ok"])

    @rule(broadcast=st.booleans())
    def estop(self, broadcast: bool) -> None:
        self._do(["estop", broadcast])

    @rule(fid=st.sampled_from(HOST_IDS), data=st.binary(min_size=0, max_size=8))
    def malformed(self, fid: int, data: bytes) -> None:
        """Any bytes at a command's id: wrong length, values out of range, garbage."""
        self._do(["raw", fid, data.hex()])

    # ------------------------------------------------------------------ the world
    @rule(kind=FAULT_KINDS, side=st.integers(0, 1), on=st.booleans(),
          arg=st.sampled_from([0.0, 8.0, 10.0, 50.0, 100.0]))
    def fault(self, kind: int, side: int, on: bool, arg: float) -> None:
        if kind == binding.FAULT_BATTERY_SAG and on and arg > 60.0:
            arg = 8.0
        self._do(["fault", kind, side, on, arg])

    @rule(ms=STEPS)
    def step(self, ms: int) -> None:
        self._do(["step", ms])

    def teardown(self) -> None:
        self.rig.world.close()


def _goal(who: int, goal: tuple[float, float, float, int], flags: int) -> list[Any]:
    x, y, theta, gid = goal
    signals = {"x": x, "y": y, "theta": theta, "goal_id": gid, "flags": flags}
    if flags > max(rig.GOAL_FLAG.values()) * 2 - 1:  # beyond the DBC's flags: a raw frame
        if "CMD_GOTO" in rig.PROTECTED:
            signals["e2e_counter"] = 0
        data = PROTO.message("CMD_GOTO").encode(signals, strict=False)
        return ["raw", PROTO.frame_id("CMD_GOTO", rig.NODE), bytes(data).hex()]
    return ["send", who, "CMD_GOTO", signals, "ok"]


def _param(name: str, value: float, who: int = 0) -> list[Any]:
    info = PROTO.param(name)
    return ["send", who, "PARAM_REQUEST",
            {"op": rig.PARAM_OP["WRITE"], "index": info.index, info.signal: value}, "ok"]


def _keep(actions: list[list[Any]], exc: Violation) -> None:
    """Write the failing sequence as a regression case (the last one written is the shrunk)."""
    FOUND.mkdir(parents=True, exist_ok=True)
    inv = str(exc).split(":", 1)[0]
    case = {"defect": None, "invariant": inv, "why": str(exc), "actions": actions}
    (FOUND / f"last-{inv}.json").write_text(json.dumps(case) + "\n")
