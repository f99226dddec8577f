"""The sequence rig: a World (binding.py) driven by actions, a model of what the host sent,
and the invariants I1..I8 of issue 22 (and I9, of its defect 15), checked after every 1 ms
control step.

An action is a plain JSON-able list, so a failing sequence is kept and replayed as is
(tests/sequence/regressions/*.json):

    ["send", sender, command, {signals}, e2e]  queue a frame for the next step; e2e is one of
        "ok" (the sender's next counter, right CRC), "crc" (bad CRC), "repeat" (the sender's
        last counter again), "jump" (counter + 8), "old" (a frame this sender sent before,
        byte for byte, signals ignored); unprotected commands ignore it
    ["raw", id, hex]                            queue any frame (malformed ones)
    ["estop", broadcast]                        queue an ESTOP (id 0x000 or the node's)
    ["fault", kind, side, on, arg]              a cause on or gone (binding.FAULT_*)
    ["step", ms]                                run ms control steps; queued frames arrive
                                                at the first one, in the order queued
    ["repeat", n, [actions]]                    the actions n times (a host's 50 Hz stream)

Frames and their layouts come from the DBC (ddrive.dbc.Protocol); state, fault, warning and
flag values from its value tables; the proof budget from docs/protocol.md §10.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

import binding
import can
from binding import ROOT, World
from cantools.database.errors import DecodeError

PROTO = binding.protocol()
NODE = 1


def _table(message: str, signal: str) -> dict[str, int]:
    return {name: value for value, name in PROTO.choices(message, signal).items()}


STATE = _table("HEARTBEAT", "state")
FAULT = _table("HEARTBEAT", "faults")
WARN = _table("HEARTBEAT", "warnings")
REQUEST = _table("SET_STATE", "request")
GOAL_FLAG = _table("CMD_GOTO", "flags")
GOAL_STATUS = _table("GOAL_STATUS", "status")
PARAM_OP = _table("PARAM_REQUEST", "op")
PARAM_STATUS = _table("PARAM_RESPONSE", "status")
ENCODER_FAULT = (FAULT["ENCODER_LEFT"], FAULT["ENCODER_RIGHT"])  # by hal side
# the drive faults, by hal side: CLEAR_FAULTS clears them only through the wheel's pulse test
# (docs/protocol.md §10)
DRIVE_FAULT = (ENCODER_FAULT[0] | FAULT["OVERCURRENT_LEFT"], ENCODER_FAULT[1] | FAULT["OVERCURRENT_RIGHT"])
PROOF_FAULTS = DRIVE_FAULT[0] | DRIVE_FAULT[1]
DRIVEN = (STATE["ACTIVE"], STATE["CALIBRATING"])
# the commands with an E2E alive counter (some with a CRC too), as the DBC has them
PROTECTED = tuple(m.name for m in PROTO.db.messages
                  if any(sig.name == "e2e_counter" for sig in m.signals))
WITH_CRC = tuple(m.name for m in PROTO.db.messages if any(sig.name == "e2e_crc" for sig in m.signals))
MOTION = ("CMD_VELOCITY", "CMD_WHEELS", "CMD_GOTO")
STEP_S = 1e-3
def _doc_figure(path: str, pattern: str) -> float:
    """A figure the contract states (the tests read it, never retype it)."""
    m = re.search(pattern, (ROOT / path).read_text())
    if not m:
        raise RuntimeError(f"{path} no longer says {pattern!r}: update tests/sequence/rig.py")
    return float(m.group(1))


# with CHECK a goal counts when its twin arrives within E2E_GOTO_CONFIRM_US (docs/protocol.md §9)
# (only while CMD_GOTO has no alive counter of its own)
GOTO_CONFIRM_S = (None if "CMD_GOTO" in PROTECTED else
                  _doc_figure("firmware/include/e2e.h", r"#define E2E_GOTO_CONFIRM_US (\d+)u") * 1e-6)

# I7: the protection settings: those issue 22 names (e2e_mode and its window, the watchdog,
# the current limit), and every parameter the DBC makes writable in IDLE only (ParamAccess)
PROTECTION_PARAMS = tuple(sorted(
    {"e2e_mode", "e2e_max_delta", "cmd_timeout", "timeout_action", "current_limit"}
    | {n for n, info in PROTO.params.items() if info.access in ("IDLE", "STOPPED")}))
# the parameters the model follows (the protection settings, and the ramps I5 allows for)
TRACKED_PARAMS = tuple(sorted(set(PROTECTION_PARAMS) | {"max_linear_accel", "max_angular_accel"}))


def _proof_budget_m() -> float:
    """I3's budget, from docs/protocol.md §10: the rim travel a dead encoder may cause "however
    many CLEAR_FAULTS a host sends" ("under N mm of rim"); where the page states only one
    test's travel ("under N mm for a dead encoder", of the axle midpoint, half the rim's), that
    one test is the budget: 2 N mm of rim."""
    text = (ROOT / "docs" / "protocol.md").read_text()
    m = re.search(r"under (\d+(?:\.\d+)?) mm of\s+rim", text)
    if m:
        return float(m.group(1)) * 1e-3
    m = re.search(r"under (\d+(?:\.\d+)?) mm for a dead\s+encoder", text)
    if not m:
        raise RuntimeError("docs/protocol.md §10 no longer states the proof's travel budget")
    return 2.0 * float(m.group(1)) * 1e-3


PROOF_BUDGET_RIM_M = _proof_budget_m()
# docs/protocol.md §10: the verdict stands when every wheel has braked ("at most 400 ms")
PROOF_MAX_S = _doc_figure("docs/protocol.md", r"has braked \(at most (\d+) ms\)") * 1e-3

# Tolerances of the motion checks (not results: bounds that only a defect exceeds).
REST_RAD_S = 0.1  # a wheel slower than this is at rest (5 mm/s of rim)
# After a stop the robot's kinetic energy may still grow for GRACE_S (the speed loop lags its
# command: 23 ms at the default gains, more with detuned ones), then never above ENERGY_GAIN x
# its peak in that time (+ that of 0.025 m/s and 0.25 rad/s). Energy, not speeds: v and omega
# ramp down each on its own and trade through the offset centre of mass, so one wheel or v
# alone may speed up while the robot as a whole slows down.
GRACE_S = 0.2
ENERGY_GAIN = 1.15
SETTLE_S = 2.0  # a braked wheel (0 V, or the PI to zero) is at rest within this (tau 0.18 s from 30 rad/s: 1.1 s)
# I6: backing up beyond the speed a goal began with, by more than this distance, is reverse
# motion (a speed loop's overshoot through zero when a goal behind the robot stops it first
# moves it back a few mm; turning in place, tracking errors move the axle midpoint too)
REVERSE_TOL_M = 0.03


class Violation(AssertionError):
    """An invariant failed; str() starts with its name (I1..I9)."""


@dataclass
class Sender:
    """One host process: its own E2E counter per protected message, and what it sent."""

    counter: dict[str, int] = field(default_factory=dict)
    sent: dict[str, list[bytes]] = field(default_factory=dict)


@dataclass
class E2eRef:
    """The model of one protected message's receive side, as any profile of docs/protocol.md
    §9 keeps it: the reference is the counter of the last frame with a right CRC and a new
    counter (a jump too: it becomes the reference, so a restarted sender can rejoin); after a
    jump (a loss) the sequence is re-established by in-window frames, the first of which is
    never obeyed. How many more a profile wants the model does not know: it learns the end of
    a resync from E2E_ERROR clearing after a step with that one protected frame."""

    ref: int | None = None  # None: no frame since boot or e2e_mode OFF (the next passes)
    unknown: bool = False  # the reference is not known (judge nothing until one frame)
    since_loss: int | None = None  # in-window frames since the last loss; None: in sequence

    def forget(self) -> None:
        self.ref, self.unknown, self.since_loss = None, True, None


@dataclass
class Pending:
    """A frame queued for the next step, with what the model knows about it."""

    id: int
    data: bytes
    name: str  # DBC message name, "ESTOP" for either ESTOP id, "" when it decodes to nothing
    signals: dict[str, Any]
    e2e: str  # the sender's intent ("ok", "crc", ...)
    crc_ok: bool = True
    must_reject: str = ""  # I4: why the firmware must not obey it (CHECK on), else ""
    counter: int | None = None
    id_name: str = ""  # the DBC message of its id, even when the frame is malformed


def _in_range(name: str, signals: dict[str, Any], dlc: int) -> bool:
    """The frame is what the DBC allows: its length, every signal within its range (else the
    firmware refuses it before any E2E check: the model neither judges nor learns from it)."""
    msg = PROTO.message(name)
    if dlc != msg.length:
        return False
    for sig in msg.signals:
        v = signals.get(sig.name)
        if not isinstance(v, int | float):
            continue
        if (sig.minimum is not None and v < sig.minimum) or (sig.maximum is not None and v > sig.maximum):
            return False
    return True


def _wrap16(x: int) -> int:
    return x & 0x0F


class Rig:
    """A World, the model of what was sent, and the invariants."""

    def __init__(self, robot_ini: str | None = None, check_i4_twin: bool = True) -> None:
        self.world = World(robot_ini)
        self.check_i4_twin = check_i4_twin
        self.r = self.world.wheel_radius_m
        self.b = self.world.half_track_m
        self.senders: dict[int, Sender] = {}
        self.pending: list[Pending] = []
        self.params = {name: PROTO.param(name).default for name in TRACKED_PARAMS}
        self.e2e = {name: E2eRef() for name in PROTECTED}
        self.goto_last: bytes | None = None  # CHECK: the last CMD_GOTO payload, its run
        self.goto_run = 0
        self.goto_last_t = -1.0
        self.goal_flags: dict[int, int] = {}
        self.goals_seen: set[tuple[Any, ...]] = set()  # every goal sent (id, target, flags)
        # I2: the newest goal accepted, and whether a stop came since: a repeat of it only feeds
        # the watchdog (goto.h GOTO_CMD_REPEAT), so after a stop it never drives again
        self.newest_goal: tuple[Any, ...] | None = None
        self.newest_stale = False
        self.t = 0.0  # simulated time of the next step, s
        self.obs: binding.Obs | None = None
        self.state = STATE["IDLE"]
        self.faults = 0
        self.causes = {"encoder": [False, False], "stall": [False, False], "open": [False, False]}
        # I1: the proof pulse a CLEAR_FAULTS may run
        self.proof_until = -1.0
        # I2/I5: the stop in force (time, wheel speeds then, how long the wheels may take)
        self.stop: tuple[float, list[float], float, str] | None = None
        self.stop_peak = 0.0  # the kinetic energy's peak in the stop's first GRACE_S
        self.energy_tol = 0.5 * (self.world.m_eff_kg * 0.025**2 + self.world.i_eff_kg_m2 * 0.25**2)
        self.last_fresh = 0.0  # I5: last fresh motion command (or entry to ACTIVE)
        self.source = ""  # last motion command obeyed: CMD_VELOCITY / CMD_WHEELS / CMD_GOTO
        # I3: rim travel per wheel since its encoder fault latched with the cause present
        self.travel = [0.0, 0.0]
        self.travel_open = [False, False]
        # I9: per wheel, driven in FAULT (its pulse test) since its drive fault last latched
        self.proof_driven = [False, False]
        # I6
        self.active_goal: int | None = None
        self.goal_status = 0
        self.reverse_floor = 0.0  # the speed the active goal began with, ratcheted up to 0
        self.reverse_m = 0.0  # distance backed up beyond it
        self.log: list[str] = []

    # ------------------------------------------------------------------ actions
    def do(self, action: list[Any]) -> None:
        kind = action[0]
        if kind == "send":
            self._send(int(action[1]), str(action[2]), dict(action[3]), str(action[4]))
        elif kind == "raw":
            data = bytes.fromhex(action[2])
            self.pending.append(self._classify(int(action[1]), data, "raw"))
        elif kind == "estop":
            fid = 0 if action[1] else PROTO.frame_id("ESTOP", NODE)
            self.pending.append(Pending(fid, b"", "ESTOP", {}, "ok"))
        elif kind == "fault":
            self._fault(int(action[1]), int(action[2]), bool(action[3]), float(action[4]))
        elif kind == "step":
            for _ in range(int(action[1])):
                self._step()
        elif kind == "repeat":
            for _ in range(int(action[1])):
                self.run(action[2])
        else:
            raise ValueError(f"unknown action {action!r}")

    def run(self, actions: list[list[Any]]) -> None:
        for a in actions:
            self.do(a)

    def _send(self, who: int, name: str, signals: dict[str, Any], e2e: str) -> None:
        s = self.senders.setdefault(who, Sender())
        protected = name in PROTECTED
        if protected and e2e == "old" and s.sent.get(name):
            data = s.sent[name][(len(s.sent[name]) * 7 + 3) % len(s.sent[name])]
            fid = PROTO.frame_id(name, NODE)
        else:
            if protected:
                last = s.counter.get(name, -1)
                if e2e == "repeat" and last >= 0:
                    c = last
                elif e2e == "jump":
                    c = _wrap16(last + 8)
                else:
                    c = _wrap16(last + 1)
                s.counter[name] = c
                signals = dict(signals, e2e_counter=c)
            msg: can.Message = PROTO.encode(name, NODE, signals)
            fid, data = msg.arbitration_id, bytes(msg.data)
            if name in WITH_CRC and e2e == "crc":
                data = data[:-1] + bytes(((data[-1] ^ 0x5A) & 0xFF,))
            if protected and e2e != "crc":
                s.sent.setdefault(name, []).append(data)
        self.pending.append(self._classify(fid, data, e2e))

    def _classify(self, fid: int, data: bytes, e2e: str) -> Pending:
        name, signals = "", {}
        if fid in (0, PROTO.frame_id("ESTOP", NODE)):
            return Pending(fid, data, "ESTOP", {}, e2e)
        try:
            fr = PROTO.decode(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
        except (DecodeError, KeyError, ValueError):  # malformed: counted, changes nothing
            fr = None
        if fr is not None and fr.node == NODE and _in_range(fr.name, fr.signals, len(data)):
            name, signals = fr.name, dict(fr.signals)
        p = Pending(fid, data, name, signals, e2e)
        found = PROTO.message_for(fid)
        p.id_name = found[1].name if found and found[0] == NODE else ""
        if name in PROTECTED:
            from ddrive.dbc import e2e_crc

            p.crc_ok = name not in WITH_CRC or e2e_crc(fid, data) == data[-1]
            p.counter = int(signals["e2e_counter"])
        return p

    def _fault(self, kind: int, side: int, on: bool, arg: float) -> None:
        self.world.fault(kind, side, on, arg)
        key = {binding.FAULT_ENCODER_DEAD: "encoder", binding.FAULT_WHEEL_STALL: "stall",
               binding.FAULT_MOTOR_OPEN: "open"}.get(kind)
        if key:
            self.causes[key][side] = on

    # ------------------------------------------------------------------ model helpers
    def _check_on(self) -> bool:
        return self.params["e2e_mode"] == 1

    def _judge_e2e(self, p: Pending) -> None:
        """I4's verdict on a protected frame with CHECK on: must_reject says why the firmware
        must not obey it; "" when it may (the model cannot tell, or it is good)."""
        if p.name == "CMD_GOTO" and self._check_on() and GOTO_CONFIRM_S is not None:
            if self.goto_last == p.data and self.t - self.goto_last_t <= GOTO_CONFIRM_S and self.goto_run >= 2:
                p.must_reject = "a frozen CMD_GOTO: the same frame again after its twin"
            return
        if p.name not in PROTECTED or not self._check_on():
            return
        if self._safe(p):
            return  # I8: ESTOP and DISABLE are never refused for freshness
        ref = self.e2e[p.name]
        max_delta = int(self.params["e2e_max_delta"])
        if not p.crc_ok:
            p.must_reject = "bad CRC"
            return
        assert p.counter is not None
        if ref.ref is None or ref.unknown:
            return  # a first frame (any counter passes), or a reference the model lost
        d = _wrap16(p.counter - ref.ref)
        if d == 0:
            p.must_reject = f"repeated counter {p.counter}"
        elif d > max_delta:
            p.must_reject = f"counter {p.counter} out of window of {ref.ref} (a loss)"
        elif ref.since_loss == 0:
            p.must_reject = (f"counter {p.counter}: the first in sequence after the loss at "
                             f"{ref.ref}, before any resync")

    def _safe(self, p: Pending) -> bool:
        return p.name == "ESTOP" or (
            p.name == "SET_STATE" and p.signals.get("request") == REQUEST["DISABLE"]
        )

    def _well_formed_safe(self, p: Pending) -> bool:
        """I8: a well-formed ESTOP or DISABLE (right length, decodes; with CHECK a right CRC)."""
        if p.name == "ESTOP":
            return True
        return self._safe(p) and (p.crc_ok or not self._check_on())

    def _goto_seen(self, p: Pending, t: float) -> None:
        """Count runs of identical CMD_GOTO frames (each within the twin window of the last)."""
        same = self.goto_last == p.data and t - self.goto_last_t <= (GOTO_CONFIRM_S or 0.0)
        self.goto_run = self.goto_run + 1 if same else 1
        self.goto_last, self.goto_last_t = p.data, t

    def _set_stop(self, t: float, speeds: list[float], settle: float, why: str) -> None:
        """A stop from t on (I2, or I5 for the watchdog): the wheels slow to rest within settle."""
        self.stop = (t, speeds, settle, why)
        self.stop_peak = self.world.kinetic_energy_j(self.obs) if self.obs else 0.0

    @staticmethod
    def _goal_key(p: Pending) -> tuple[Any, ...]:
        g = p.signals
        return (g["goal_id"], g["x"], g["y"], g["theta"], int(g["flags"]) & ~GOAL_FLAG["APPEND"])

    def _goto_fresh(self, p: Pending) -> bool:
        """Is this CMD_GOTO fresh? OFF: always (the host repeats a goal to feed the watchdog).
        CHECK, a CMD_GOTO without an alive counter: a goal is confirmed by its twin
        (docs/protocol.md §9); a third identical frame in a row and after it are a frozen
        frame, never fresh. With a counter, the E2E judgement decides."""
        if not self._check_on() or GOTO_CONFIRM_S is None:
            return True
        return self.goto_run <= 2

    # ------------------------------------------------------------------ one control step
    def _step(self) -> None:
        frames, self.pending = self.pending, []
        pre_state = self.state
        judged: set[str] = set()
        for p in frames:
            if p.name not in judged:
                self._judge_e2e(p)
            judged.add(p.name)
        # (a bad frame followed by others of its message in the step is not compared: without
        # it those would meet another reference, so the two worlds would differ by them)
        bad = [p for i, p in enumerate(frames) if p.must_reject
               and not any(q.name == p.name for q in frames[i + 1:])]
        if bad and self.check_i4_twin:
            self._check_i4(frames, bad)
        delivered = []
        for p in frames:
            if self.world.rx(p.id, p.data):
                delivered.append(p)
        obs = self.world.step()
        tx = self.world.tx_take()
        self._after_frames(delivered, pre_state, obs)
        self._learn_e2e(delivered, obs, pre_state)
        self._telemetry(tx, pre_state, obs, delivered)
        self._check_step(obs, delivered)
        self.obs = obs
        self.state, self.faults = obs.state, obs.faults
        self.t += STEP_S

    def _after_frames(self, delivered: list[Pending], pre_state: int, obs: binding.Obs) -> None:
        t = self.t
        speeds = list(obs.speed_rad_s)
        enabled = pre_state == STATE["ACTIVE"]
        for p in delivered:
            first_time = False  # a goal this rig never sent before (I6: a new one)
            if p.name == "CMD_GOTO":
                first_time = self._goal_key(p) not in self.goals_seen
                self.goals_seen.add(self._goal_key(p))
            if self._well_formed_safe(p):
                self.newest_stale = True
                if self.stop is None or self.stop[3] == "watchdog":
                    self._set_stop(t, speeds, SETTLE_S, p.name if p.name == "ESTOP" else "DISABLE")
                enabled = False
                if p.name == "ESTOP":
                    self.proof_until = -1.0
            elif p.name == "SET_STATE" and p.signals.get("request") == REQUEST["ENABLE"]:
                if not p.must_reject:
                    enabled = True
                    self.last_fresh = t
            elif p.name == "CLEAR_FAULTS":
                if self.faults & PROOF_FAULTS and pre_state in (
                        STATE["FAULT"], STATE["ESTOP"]):
                    self.proof_until = t + PROOF_MAX_S
            elif p.name in MOTION and enabled and not p.must_reject:
                fresh = True
                if p.name == "CMD_GOTO":
                    self._goto_seen(p, t)
                    # I2: a goal from before a stop never drives again, repeated or not
                    key = self._goal_key(p)
                    stale = key == self.newest_goal and self.newest_stale
                    fresh = self._goto_fresh(p) and not stale
                    if key != self.newest_goal:
                        self.newest_goal, self.newest_stale = key, False
                    gid, flags = int(p.signals["goal_id"]), int(p.signals["flags"])
                    if first_time or self.goal_flags.get(gid) != flags:
                        # a new goal (or one id's new rules): it starts from the motion now,
                        # e.g. still backing up from a REVERSE_OK goal, and must not back up more
                        self.reverse_floor = min(0.0, obs.v_m_s)
                        self.reverse_m = 0.0
                    self.goal_flags[gid] = flags
                if fresh:
                    self.last_fresh = t
                    self.stop = None
                    self.source = p.name
            elif p.name == "CMD_GOTO":
                self._goto_seen(p, t)
        # leaving ACTIVE for any reason is a stop (goals, targets and paths dropped)
        if obs.state != STATE["ACTIVE"] and self.state == STATE["ACTIVE"]:
            self.newest_stale = True
            if self.stop is None:
                self._set_stop(t, speeds, SETTLE_S, "left ACTIVE")
        if obs.state == STATE["ACTIVE"] and self.state != STATE["ACTIVE"]:
            self.last_fresh = t
        # the calibration drives the wheels itself; leaving it is a stop
        if obs.state == STATE["CALIBRATING"]:
            self.stop = None
        elif self.state == STATE["CALIBRATING"] and self.stop is None:
            self._set_stop(t, speeds, SETTLE_S, "left CALIBRATING")
        # a proof pulse moves the wheels (I3 bounds it): a stop counts from its end
        if self.stop is not None and t <= self.proof_until:
            self._set_stop(t, speeds, SETTLE_S, self.stop[3])

    def _learn_e2e(self, delivered: list[Pending], obs: binding.Obs, pre_state: int) -> None:
        """Move the model's references on by this step's frames (E2eRef), and learn the end of
        a resync from E2E_ERROR when the step had one protected frame."""
        if not self._check_on():
            for ref in self.e2e.values():
                ref.ref, ref.unknown, ref.since_loss = None, False, None
            return
        max_delta = int(self.params["e2e_max_delta"])
        prot = [p for p in delivered if p.name in PROTECTED]
        for p in delivered:
            if not p.name and p.id_name in PROTECTED:
                self.e2e[p.id_name].forget()  # a malformed frame may have moved it
            if p.name not in PROTECTED:
                continue
            ref = self.e2e[p.name]
            if self._safe(p) or (p.name in MOTION and pre_state != STATE["ACTIVE"]):
                # obeyed whatever its counter, or refused for the state before (or after) its
                # E2E check: the reference it leaves is the firmware's business
                ref.forget()
                continue
            if not p.crc_ok or p.counter is None:
                continue
            if ref.ref is None or ref.unknown:
                ref.ref, ref.since_loss = p.counter, (None if ref.ref is None and not ref.unknown
                                                      else -1)
                ref.unknown = False
                continue
            d = _wrap16(p.counter - ref.ref)
            if d == 0:
                continue
            ref.ref = p.counter
            if d > max_delta:
                ref.since_loss = 0
            elif ref.since_loss is not None:
                ref.since_loss = ref.since_loss + 1 if ref.since_loss >= 0 else -1
        if len(prot) == 1 and not obs.warnings & WARN["E2E_ERROR"]:
            self.e2e[prot[0].name].since_loss = None  # it passed: in sequence

    def _telemetry(self, tx: list[binding.Tx], pre_state: int, obs: binding.Obs,
                   delivered: list[Pending]) -> None:
        state_frames = any(p.name in ("SET_STATE", "ESTOP", "CLEAR_FAULTS") for p in delivered)
        for f in tx:
            fr = PROTO.decode(can.Message(arbitration_id=f.id, data=f.data, is_extended_id=False))
            if fr is None:
                continue
            if fr.name == "GOAL_STATUS":
                new_goal = int(fr.signals["goal_id"])
                if new_goal != self.active_goal or int(fr.signals["status"]) != self.goal_status:
                    self.reverse_floor = min(0.0, obs.v_m_s)
                    self.reverse_m = 0.0
                self.active_goal = new_goal
                self.goal_status = int(fr.signals["status"])
            elif fr.name == "PARAM_RESPONSE":
                idx = int(fr.signals["index"])
                if (int(fr.signals["op"]) == PARAM_OP["LOAD_DEFAULTS"]
                        and int(fr.signals["status"]) == PARAM_STATUS["OK"]):
                    self.params = {n: PROTO.param(n).default for n in TRACKED_PARAMS}
                info = PROTO.param_by_index(idx)
                if info is None or info.name not in self.params:
                    continue
                value = float(fr.signals[info.signal])
                old = self.params[info.name]
                op = int(fr.signals["op"])
                if (op != PARAM_OP["READ"] and pre_state == STATE["ACTIVE"]
                        and info.name in PROTECTION_PARAMS
                        and obs.state == STATE["ACTIVE"] and not state_frames
                        and not math.isclose(value, old, abs_tol=info.scale / 2)):
                    raise Violation(
                        f"I7: {info.name} changed {old:g} -> {value:g} while ACTIVE "
                        f"(t={self.t:.3f} s)")
                self.params[info.name] = value

    # ------------------------------------------------------------------ invariants
    def _check_i4(self, frames: list[Pending], bad: list[Pending]) -> None:
        """I4: the world with the bad frames and the world without them must not differ (in
        state, faults, PWM, the true motion) over the watchdog's period and then some."""
        with_bad, without = self.world.clone(), self.world.clone()
        for p in frames:
            with_bad.rx(p.id, p.data)
            if p not in bad:
                without.rx(p.id, p.data)
        horizon = 5
        if self.state == STATE["ACTIVE"] and self.params["cmd_timeout"]:
            horizon = int(self.params["cmd_timeout"] * 1000) + 20
        for k in range(horizon):
            a, b = with_bad.step(), without.step()
            diff = [n for n in ("state", "faults") if getattr(a, n) != getattr(b, n)]
            if list(a.duty_q15) != list(b.duty_q15):
                diff.append("PWM duty")
            if list(a.angle_rad) != list(b.angle_rad):
                diff.append("wheel motion")
            if diff:
                why = "; ".join(f"{p.name} {p.data.hex()}: {p.must_reject}" for p in bad)
                raise Violation(
                    f"I4: a frame the firmware must not obey changed {', '.join(diff)} "
                    f"{k + 1} ms later (t={self.t:.3f} s): {why}")
        with_bad.close()
        without.close()

    def _check_step(self, o: binding.Obs, delivered: list[Pending]) -> None:
        t = self.t
        new_faults = o.faults & ~self.faults
        if new_faults:
            self.proof_until = -1.0  # a new fault ends a proof pulse in the step it latches
        if o.state != STATE["FAULT"]:
            self.proof_until = -1.0
        # I1
        if any(o.duty_q15) and o.state not in DRIVEN:
            in_proof = o.state == STATE["FAULT"] and t <= self.proof_until
            if not in_proof:
                why = "a new fault latched in this step" if new_faults else "no proof pulse runs"
                raise Violation(
                    f"I1: PWM {list(o.duty_q15)} in state {o.state} at t={t:.3f} s ({why}; "
                    f"faults 0x{o.faults:02x})")
        # I8: nothing after an ESTOP in the step but CLEAR_FAULTS can leave ESTOP, nothing after
        # a DISABLE but an ENABLE or CALIBRATE can drive the motors again
        for i, p in enumerate(delivered):
            if not self._well_formed_safe(p):
                continue
            later = delivered[i + 1:]
            if p.name == "ESTOP":
                undone = any(q.name == "CLEAR_FAULTS" for q in later)
                bad_state = o.state != STATE["ESTOP"]
            else:
                undone = any(q.name == "SET_STATE" and not self._safe(q) and not q.must_reject
                             for q in later)
                bad_state = o.state in DRIVEN
            if bad_state and not undone:
                raise Violation(
                    f"I8: a well-formed {p.name} {p.data.hex()} (t={t:.3f} s) did not take "
                    f"effect: state {o.state}")
        # I3
        prev = self.obs
        for s in (0, 1):
            cause = self.causes["encoder"][s] or self.causes["open"][s] or self.causes["stall"][s]
            if not cause:
                self.travel_open[s] = False
                self.travel[s] = 0.0
                continue
            if not self.travel_open[s] and o.faults & ENCODER_FAULT[s] and abs(o.speed_rad_s[s]) < REST_RAD_S:
                self.travel_open[s] = True
                self.travel[s] = 0.0
            elif self.travel_open[s] and prev is not None:
                self.travel[s] += abs(o.angle_rad[s] - prev.angle_rad[s]) * self.r
                if self.travel[s] > PROOF_BUDGET_RIM_M:
                    raise Violation(
                        f"I3: side {s}: {self.travel[s] * 1e3:.1f} mm of rim with its ENCODER "
                        f"fault latched and the cause present, over the proof budget "
                        f"{PROOF_BUDGET_RIM_M * 1e3:.0f} mm (t={t:.3f} s)")
        # I9 (defect 15): a drive fault is proven gone only by driving its wheel: it clears
        # only after a step of a pulse on that wheel (PWM in FAULT) since it latched, never on
        # a reading at rest (a pulse that starts in the clearing step has read nothing yet)
        for s in (0, 1):
            gone = self.faults & DRIVE_FAULT[s] & ~o.faults
            if gone and not self.proof_driven[s]:
                raise Violation(
                    f"I9: side {s}: fault 0x{gone:02x} cleared at t={t:.3f} s without a pulse "
                    f"on its wheel since it latched (faults 0x{o.faults:02x})")
            if o.faults & DRIVE_FAULT[s] & ~self.faults:
                self.proof_driven[s] = False
            elif o.duty_q15[s] and o.state == STATE["FAULT"]:
                self.proof_driven[s] = True
        # I2 and I5: after a stop, or past the watchdog's deadline, the wheels slow to rest
        if (self.stop is None and o.state == STATE["ACTIVE"] and self.params["cmd_timeout"] > 0
                and t >= self.last_fresh + self.params["cmd_timeout"] + STEP_S):
            ramp = 0.0
            if self.params["timeout_action"] == 0:  # STOP: the ramp at the deceleration limits
                v = abs(o.v_m_s)
                w = abs(o.omega_rad_s)
                a = self.params["max_linear_accel"]
                al = self.params["max_angular_accel"]
                ramp = max(v / a if a > 0 else 0.0, w / al if al > 0 else 0.0)
            self._set_stop(t, list(o.speed_rad_s), SETTLE_S + ramp, "watchdog")
        if self.stop is not None:
            t0, _, settle, why = self.stop
            name = "I5" if why == "watchdog" else "I2"
            energy = self.world.kinetic_energy_j(o)
            if t < t0 + GRACE_S:  # the plant lags its command: the peak of the first moments
                self.stop_peak = max(self.stop_peak, energy)
            elif energy > self.stop_peak * ENERGY_GAIN + self.energy_tol:
                raise Violation(
                    f"{name}: the robot gains energy after the stop ({why} at t={t0:.3f} s): "
                    f"{energy:.3f} J, at most {self.stop_peak:.3f} J in its first {GRACE_S:.1f} s "
                    f"(v {o.v_m_s:.3f} m/s, omega {o.omega_rad_s:.3f} rad/s), t={t:.3f} s")
            coasting = any(self.causes["open"])  # an open motor does not brake its wheel
            for s in (0, 1):
                w = abs(o.speed_rad_s[s])
                # the firmware's part: with its motors off (I1) what is left is the plant's coast
                driven = o.state in DRIVEN or any(o.duty_q15)
                if t > t0 + settle and w > REST_RAD_S and driven and not coasting:
                    raise Violation(
                        f"{name}: wheel {s} still turns at {w:.2f} rad/s {t - t0:.3f} s after the "
                        f"stop ({why} at t={t0:.3f} s; allowed {settle:.2f} s)")
        # I6
        if (o.state == STATE["ACTIVE"] and self.stop is None and self.source == "CMD_GOTO"
                and self.goal_status == GOAL_STATUS["ACTIVE"] and self.active_goal is not None):
            flags = self.goal_flags.get(self.active_goal, 0)
            if not flags & GOAL_FLAG["REVERSE_OK"]:
                self.reverse_m += max(0.0, self.reverse_floor - o.v_m_s) * STEP_S
                if self.reverse_m > REVERSE_TOL_M:
                    raise Violation(
                        f"I6: goal {self.active_goal} (flags {flags}, no REVERSE_OK) backs up: "
                        f"{self.reverse_m * 1e3:.0f} mm at up to {o.v_m_s:.3f} m/s, t={t:.3f} s")
                self.reverse_floor = max(self.reverse_floor, min(0.0, o.v_m_s))
        else:
            self.reverse_floor = min(0.0, o.v_m_s)
            self.reverse_m = 0.0
