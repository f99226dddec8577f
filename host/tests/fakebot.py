"""A scripted stand-in for the ddrive firmware on python-can's virtual bus.

It answers as docs/firmware.md says the firmware does, with frames packed by hand with
``struct`` from the documented tables (not through cantools), so the tests check the DBC and
the host's decoding against an independent reading of the protocol. Its parameter table
(defaults, ranges, scales, access) is the DBC's, read with cantools (``load_params``).
Motion is ideal: commanded speeds take effect at once and the pose integrates them exactly (arc).
``CMD_GOTO`` goals are driven turn-then-straight at the speed limits (not the firmware's law:
only the queue, the repeats and ``GOAL_STATUS`` are the protocol's).
"""

from __future__ import annotations

import math
import os
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import can

# docs/protocol.md §3 message numbers (low five bits of the id).
ESTOP, HEARTBEAT, SET_STATE, CLEAR_FAULTS = 0x00, 0x01, 0x02, 0x03
CMD_VELOCITY, CMD_WHEELS, CMD_GOTO, SET_POSE = 0x04, 0x05, 0x06, 0x07
PARAM_REQUEST, PARAM_RESPONSE = 0x08, 0x09
ODOM_POSE, ODOM_TWIST, WHEEL_STATE, POWER_STATE, SIM_TRUTH = 0x0A, 0x0B, 0x0C, 0x0D, 0x1F
GOAL_STATUS = 0x0E
GOAL_NONE, GOAL_ACTIVE, GOAL_REACHED, GOAL_ABORTED = range(4)
REASON_NONE, REASON_QUEUE_FULL, REASON_MOTION, REASON_STOPPED = range(4)
APPEND, ANY_HEADING = 1, 2
BOOT, IDLE, ACTIVE, FAULT, ESTOPPED = 0, 1, 2, 3, 4
OK, UNKNOWN_INDEX, OUT_OF_RANGE, READ_ONLY, NOT_IN_THIS_STATE, NVM_ERROR = range(6)
READ, WRITE, SAVE, LOAD_DEFAULTS = range(4)
CMD_TIMEOUT = 1

DLC = {
    ESTOP: None,
    SET_STATE: 3,  # request, E2E counter, E2E CRC
    CLEAR_FAULTS: 0,
    CMD_VELOCITY: 6,
    CMD_WHEELS: 8,
    CMD_GOTO: 8,
    SET_POSE: 8,
    PARAM_REQUEST: 8,
}


@dataclass
class ParamRow:
    """One parameter as the DBC declares it: raw int32 values, physical = raw x scale."""

    name: str
    scale: float
    default: int
    minimum: int
    maximum: int
    idle_only: bool = False
    stopped_only: bool = False  #: ParamAccess STOPPED: IDLE, FAULT or ESTOP
    read_only: bool = False


def load_params(dbc: str | os.PathLike[str] | None = None) -> list[ParamRow]:
    """The parameter table, by index, read with cantools from the DBC (``$DDRIVE_DBC`` or
    proto/ddrive.dbc): default (GenSigStartValue), range, scale and ParamAccess are the
    DBC's, as for the firmware, so the fake cannot drift from it."""
    import cantools
    from cantools.database.can import Database

    path = dbc or os.environ.get("DDRIVE_DBC") or ROOT / "proto" / "ddrive.dbc"
    db = cantools.database.load_file(str(path), strict=True)
    assert isinstance(db, Database)
    msg = db.get_message_by_name("PARAM_RESPONSE")
    names: dict[int, object] = dict(msg.get_signal_by_name("index").choices or {})
    rows = []
    for index in sorted(names):
        sig = msg.get_signal_by_name(f"value_{names[index]}")
        attr = sig.dbc.attributes.get("ParamAccess") if sig.dbc else None
        access = attr.definition.choices[int(attr.value)] if attr is not None else "ANY"
        assert sig.raw_initial is not None, f"value_{names[index]} has no GenSigStartValue"
        assert sig.minimum is not None and sig.maximum is not None, f"value_{names[index]}: range"
        rows.append(ParamRow(
            str(names[index]), sig.scale, int(sig.raw_initial),
            round(sig.minimum / sig.scale), round(sig.maximum / sig.scale),
            idle_only=access == "IDLE", stopped_only=access == "STOPPED",
            read_only=access == "READ_ONLY",
        ))
    return rows


ROOT = Path(__file__).resolve().parents[2]
PARAMS = load_params()


def i24(value: float, scale: float) -> bytes:
    raw = round(value / scale)
    assert -(1 << 23) <= raw < (1 << 23)
    return (raw & 0xFFFFFF).to_bytes(3, "little")


def from_i24(data: bytes) -> int:
    raw = int.from_bytes(data, "little")
    return raw - (1 << 24) if raw & 0x800000 else raw


def pose_bytes(x: float, y: float, theta: float) -> bytes:
    return i24(x, 1e-4) + i24(y, 1e-4) + struct.pack("<h", round(theta / 1e-4))


class FakeRobot:
    """A fake ddrive node on virtual channel ``channel``; a context manager (own thread)."""

    def __init__(
        self,
        channel: str,
        node: int = 1,
        heartbeat_ms: int = 20,
        odom_ms: int = 10,
        truth: bool = False,
        truth_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        wheel_radius: float = 0.05,
        half_track: float = 0.10,
        dbc: str | os.PathLike[str] | None = None,
    ) -> None:
        self.channel = channel
        self.node = node
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.state = IDLE
        self.saved: dict[int, int] | None = None  # the parameters at the last good SAVE
        self.faults = 0
        self.fault_cause = False  # faults re-latch on CLEAR_FAULTS while this is set
        self.warnings = 0
        self.rx_errors = 0
        self.counter = 0
        self.table = load_params(dbc) if dbc is not None else PARAMS
        self.index = {row.name: i for i, row in enumerate(self.table)}
        self.params = {i: p.default for i, p in enumerate(self.table)}
        for name, ms in (("heartbeat_period", heartbeat_ms), ("odom_period", odom_ms)):
            self.params[self.index[name]] = round(ms / self.scale(name))  # the DBC's unit: ms
        self.truth = truth
        self.truth_offset = truth_offset
        #: SET_POSE moves the odometry frame, not the robot: SIM_TRUTH stays where it is
        #: (the offset is recomputed), as on the simulator. Off: truth = offset o odometry.
        self.truth_world = False
        self.r = wheel_radius
        self.b = half_track
        self.x = self.y = self.theta = 0.0
        self.v = self.w = 0.0
        self.extent = (0.0, 0.0, 0.0, 0.0)  # min x, max x, min y, max y driven
        self.last_cmd = time.monotonic()
        # Scripting knobs.
        self.silent = False  # send nothing at all
        self.ignore_state_requests = False
        self.param_silent = False
        self.param_status: int | None = None  # force this status on every response
        self.nvm_fail = False
        self.telemetry: dict[str, tuple[float, ...]] | None = None  # fixed values to send
        self.lazy_goals = False  # report each goal REACHED at once, without moving
        self.after_write: Callable[[FakeRobot, int], None] | None = None  # (self, index)
        self.received: list[can.Message] = []
        self.goals: list[tuple[float, float, float, int, int]] = []  # x, y, theta, id, flags
        self.goal_report = (0, GOAL_NONE, REASON_NONE)  # id, status, reason of the last change
        self.goal_changed = False
        self.next_goal_report = 0.0
        self.held = (0.0, 0.0, 0.0, 0, 0)  # the last goal reached
        self.lock = threading.Lock()
        self._running = False
        self._thread = threading.Thread(target=self._run, name=f"fakebot {channel} {node}")

    # ---------------------------------------------------------------- lifetime
    def scale(self, name: str) -> float:
        """The DBC scale of parameter ``name`` (physical = raw x scale)."""
        return self.table[self.index[name]].scale

    def value(self, name: str) -> float:
        """Parameter ``name`` now in force, physical (the DBC's unit; periods in s)."""
        v = self.params[self.index[name]] * self.scale(name)
        return v * 1e-3 if name.endswith("_period") else v  # the DBC's periods are in ms

    def __enter__(self) -> FakeRobot:
        self._running = True
        self._thread.start()
        return self

    def __exit__(
        self, t: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._running = False
        self._thread.join(5.0)
        self.bus.shutdown()

    def wait_frames(
        self, msg: int, done: Callable[[list[can.Message]], bool], timeout: float = 30.0
    ) -> list[can.Message]:
        """Frames of ``msg`` received, once ``done(frames)`` holds (AssertionError if never)."""
        deadline = time.monotonic() + timeout
        while True:
            frames = self.frames(msg)
            if done(frames):
                return frames
            assert time.monotonic() < deadline, f"fake robot: {len(frames)} frames of {msg:#x}"
            time.sleep(0.005)

    def frames(self, msg: int) -> list[can.Message]:
        with self.lock:
            return [m for m in self.received if m.arbitration_id & 0x1F == msg]

    # ---------------------------------------------------------------- loop
    def _run(self) -> None:
        now = time.monotonic()
        next_hb = now
        next_odom = now
        last = now
        while self._running:
            wait = max(0.0, min(next_hb, next_odom) - time.monotonic())
            msg = self.bus.recv(min(wait, 0.005))
            if msg is not None:
                self._receive(msg)
            now = time.monotonic()
            with self.lock:
                self._watchdog(now)
                self._steer()
                self._integrate(now - last)
                last = now
                if now >= next_hb:
                    next_hb = now + self.value("heartbeat_period")
                    self._send_heartbeat()
                if now >= next_odom:
                    next_odom = now + self.value("odom_period")
                    self._send_odometry()
                if self.goal_changed or (self.goals and now >= self.next_goal_report):
                    self.goal_changed = False
                    self.next_goal_report = now + 0.1
                    self._send_goal_status()

    def _send(self, msg: int, data: bytes) -> None:
        if not self.silent:
            self.bus.send(
                can.Message(arbitration_id=(self.node << 5) | msg, data=data, is_extended_id=False)
            )

    def _send_heartbeat(self) -> None:
        self.counter = (self.counter + 1) & 0xFF
        self._send(
            HEARTBEAT,
            struct.pack(
                "<BBBHB",
                self.state,
                self.faults,
                self.warnings,
                self.rx_errors & 0xFFFF,
                self.counter,
            ),
        )
        t = self.telemetry
        cur = t["power"] if t else (0.1 * self.v, -0.1 * self.v, 12.0)
        self._send(
            POWER_STATE,
            i24(cur[0], 1e-3) + i24(cur[1], 1e-3) + struct.pack("<H", round(cur[2] / 1e-2)),
        )

    def _send_odometry(self) -> None:
        t = self.telemetry
        pose = t["pose"] if t else (self.x, self.y, self.theta)
        self._send(ODOM_POSE, pose_bytes(*pose))
        twist = t["twist"] if t else (self.v, self.w)
        self._send(ODOM_TWIST, struct.pack("<hh", round(twist[0] / 1e-3), round(twist[1] / 1e-3)))
        if t:
            wheels = t["wheels"]
        else:
            left, right = (self.v - self.w * self.b) / self.r, (self.v + self.w * self.b) / self.r
            wheels = (left, right, left / 2.88, right / 2.88)
        self._send(WHEEL_STATE, struct.pack("<hhhh", *(round(value / 1e-2) for value in wheels)))
        if self.truth:
            tx, ty, tt = t["truth"] if t and "truth" in t else self._truth_pose(pose)
            self._send(SIM_TRUTH, pose_bytes(tx, ty, tt))

    def _truth_pose(
        self, pose: tuple[float, ...] | None = None
    ) -> tuple[float, float, float]:
        """The true pose: the odometry pose (default the fake's) through ``truth_offset``."""
        px, py, pth = pose if pose is not None else (self.x, self.y, self.theta)
        ox, oy, ot = self.truth_offset
        c, s = math.cos(ot), math.sin(ot)
        tt = math.atan2(math.sin(pth + ot), math.cos(pth + ot))
        return ox + c * px - s * py, oy + s * px + c * py, tt

    def _integrate(self, dt: float) -> None:
        if self.state != ACTIVE:
            self.v = self.w = 0.0
        if self.v == 0 and self.w == 0:
            return
        dth = self.w * dt
        if abs(dth) < 1e-9:
            self.x += self.v * dt * math.cos(self.theta)
            self.y += self.v * dt * math.sin(self.theta)
        else:
            radius = self.v / self.w
            self.x += radius * (math.sin(self.theta + dth) - math.sin(self.theta))
            self.y -= radius * (math.cos(self.theta + dth) - math.cos(self.theta))
        self.theta = math.atan2(math.sin(self.theta + dth), math.cos(self.theta + dth))
        self.extent = (
            min(self.extent[0], self.x),
            max(self.extent[1], self.x),
            min(self.extent[2], self.y),
            max(self.extent[3], self.y),
        )

    def _watchdog(self, now: float) -> None:
        timeout = self.value("cmd_timeout")
        if self.state == ACTIVE and timeout > 0 and now - self.last_cmd > timeout:
            self.v = self.w = 0.0
            self.warnings |= CMD_TIMEOUT  # goals wait (stopped) for the next CMD_GOTO
        if self.state != ACTIVE:
            self._abort_goals(REASON_STOPPED)

    # ---------------------------------------------------------------- goals
    def _abort_goals(self, reason: int) -> None:
        if self.goals:
            self.goal_report = (self.goals[0][3], GOAL_ABORTED, reason)
            self.goals = []
            self.goal_changed = True

    def _goto(self, data: bytes) -> None:
        x, y, theta, goal_id, flags = struct.unpack("<hhhBB", data)
        flags &= 0x0F  # byte 7's upper nibble is the E2E alive counter (docs/protocol.md §9)
        goal = (x * 1e-3, y * 1e-3, theta * 1e-4, goal_id, flags)
        if self.state != ACTIVE or goal_id == 0 or flags & ~7:
            self.rx_errors += 1
            return
        self.last_cmd = time.monotonic()
        self.warnings &= ~CMD_TIMEOUT
        held = self.goals or ([self.held] if self.goal_report[1] == GOAL_REACHED else [])
        if any(g[:4] == goal[:4] for g in held):
            return  # a repeat: feeds the watchdog only
        if self.lazy_goals:
            self.held, self.goals = goal, []
            self.goal_report = (goal_id, GOAL_REACHED, REASON_NONE)
            self.goal_changed = True
            return
        if flags & APPEND and self.goals:
            if len(self.goals) >= 16:
                self.rx_errors += 1
                self.goal_report = (*self.goal_report[:2], REASON_QUEUE_FULL)
                self.goal_changed = True
                return
            self.goals.append(goal)
        else:
            self.goals = [goal]
            self.goal_report = (goal_id, GOAL_ACTIVE, REASON_NONE)
        self.goal_changed = True

    def _steer(self) -> None:
        """Turn to the active goal, then straight to it; the last one: turn to its heading."""
        if not self.goals or self.state != ACTIVE or self.warnings & CMD_TIMEOUT:
            return
        gx, gy, gth, goal_id, flags = self.goals[0]
        last = len(self.goals) == 1
        dx, dy = gx - self.x, gy - self.y
        dist = math.hypot(dx, dy)
        tol = 0.002 if last else 0.02
        if dist > tol:
            err = math.atan2(math.sin(math.atan2(dy, dx) - self.theta),
                             math.cos(math.atan2(dy, dx) - self.theta))
            self.w = max(-1.0, min(1.0, 10 * err)) * self.value("max_angular_speed")
            self.v = 0.0 if abs(err) > 0.05 else min(self.value("max_linear_speed"), 5 * dist)
            return
        if not last:
            self.goals.pop(0)
            self.goal_report = (self.goals[0][3], GOAL_ACTIVE, REASON_NONE)
            self.goal_changed = True
            return
        err = math.atan2(math.sin(gth - self.theta), math.cos(gth - self.theta))
        if flags & ANY_HEADING or abs(err) < 0.002:
            self.v = self.w = 0.0
            self.held = self.goals.pop(0)
            self.goal_report = (goal_id, GOAL_REACHED, REASON_NONE)
            self.goal_changed = True
            return
        self.v, self.w = 0.0, max(-1.0, min(1.0, 10 * err)) * self.value("max_angular_speed")

    def _send_goal_status(self) -> None:
        goal_id, status, reason = self.goal_report
        dist = math.hypot(self.goals[0][0] - self.x, self.goals[0][1] - self.y) if self.goals else 0
        head = self.goals[0][2] - self.theta if self.goals else 0.0
        head = math.atan2(math.sin(head), math.cos(head))
        data = struct.pack("<BBB", goal_id, status | reason << 4, max(0, len(self.goals) - 1))
        data += round(dist * 1000).to_bytes(3, "little") + struct.pack("<h", round(head / 1e-4))
        self._send(GOAL_STATUS, data)

    # ---------------------------------------------------------------- requests
    def _receive(self, msg: can.Message) -> None:
        node, number = msg.arbitration_id >> 5, msg.arbitration_id & 0x1F
        if msg.is_extended_id or node not in (self.node, 0) or (node == 0 and number != ESTOP):
            return
        with self.lock:
            self.received.append(msg)
            data = bytes(msg.data)
            if number not in DLC or (DLC[number] is not None and len(data) != DLC[number]):
                self.rx_errors += 1
                return
            self._handle(number, data)

    def _handle(self, number: int, data: bytes) -> None:
        if number == ESTOP:
            self.state, self.v, self.w = ESTOPPED, 0.0, 0.0
        elif number == SET_STATE and not self.ignore_state_requests:
            if data[0] == 1 and self.state == IDLE:
                self.state = ACTIVE
            elif data[0] == 0 and self.state == ACTIVE:
                self.state = IDLE
            else:
                self.rx_errors += 1
        elif number == CLEAR_FAULTS and not self.ignore_state_requests:
            if self.state in (FAULT, ESTOPPED) and not self.fault_cause:
                self.state, self.faults = IDLE, 0
        elif number == CMD_GOTO:
            self._goto(data)
        elif number in (CMD_VELOCITY, CMD_WHEELS):
            if self.state == ACTIVE:
                self._abort_goals(REASON_MOTION)
            self.last_cmd = time.monotonic()
            self.warnings &= ~CMD_TIMEOUT
            if number == CMD_VELOCITY:
                lin, ang = struct.unpack("<hh", data[:4])
                v, w = lin * 1e-3, ang * 1e-3
            else:
                left, right = (int.from_bytes(data[k:k + 3], "little", signed=True) * 1e-3
                               for k in (0, 3))
                v, w = self.r * (left + right) / 2, self.r * (right - left) / (2 * self.b)
            vmax, wmax = self.value("max_linear_speed"), self.value("max_angular_speed")
            if self.state == ACTIVE:
                self.v, self.w = max(-vmax, min(vmax, v)), max(-wmax, min(wmax, w))
        elif number == SET_POSE:
            truth = self._truth_pose()
            self.x, self.y = from_i24(data[0:3]) * 1e-4, from_i24(data[3:6]) * 1e-4
            self.theta = struct.unpack("<h", data[6:8])[0] * 1e-4
            if self.truth_world:  # offset = truth o odometry^-1: the truth does not jump
                c, s = math.cos(truth[2] - self.theta), math.sin(truth[2] - self.theta)
                self.truth_offset = (
                    truth[0] - (c * self.x - s * self.y),
                    truth[1] - (s * self.x + c * self.y),
                    truth[2] - self.theta,
                )
        elif number == PARAM_REQUEST:
            self._param(*struct.unpack("<BBxxi", data))

    def _param(self, op: int, index: int, value: int) -> None:
        known = index < len(self.table)
        status = OK
        if op in (READ, WRITE) and not known:
            status = UNKNOWN_INDEX
        elif op == WRITE:
            row = self.table[index]
            if row.read_only:
                status = READ_ONLY
            elif row.idle_only and self.state != IDLE:
                status = NOT_IN_THIS_STATE
            elif row.stopped_only and self.state not in (IDLE, FAULT, ESTOPPED):
                status = NOT_IN_THIS_STATE
            elif not row.minimum <= value <= row.maximum:
                status = OUT_OF_RANGE
            else:
                self.params[index] = value
                if self.after_write is not None:
                    self.after_write(self, index)
        elif op == SAVE:
            status = NVM_ERROR if self.nvm_fail else OK
            if status == OK:
                self.saved = dict(self.params)
        elif op == LOAD_DEFAULTS:
            self.params = {i: p.default for i, p in enumerate(self.table)}
        if self.param_status is not None:
            status = self.param_status
        if self.param_silent:
            return
        now_value = self.params.get(index, 0) if known else 0
        self._send(PARAM_RESPONSE, struct.pack("<BBBxi", op, index, status, now_value))
