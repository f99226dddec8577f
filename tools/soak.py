#!/usr/bin/env python3
"""Soak test of the firmware in the simulator: hours of random driving at --speed 0.

    tools/soak.py --hours H [--epoch-us N] [--seed S] [--sim PATH] [--keep DIR]

Generates a --replay log of random drive commands (CMD_VELOCITY and CMD_WHEELS within
the default limits, explicit stops, pauses that let the watchdog expire, now and then a
SET_POSE), one frame about every 100 ms, written in chunks to a temporary file; runs

    ddrive-sim --replay LOG --speed 0 --duration H*3600 --epoch-us N --log CSV --tx-log TX

with CSV and TX named pipes that are processed as they stream (24 h is gigabytes), and
checks, over the whole run:

- no fault, ever: the --log `faults` column is 0 and `state` never FAULT;
- the watchdog expires exactly in the pauses: CMD_TIMEOUT is set in a --log row if and
  only if the row is at least cmd_timeout after the last motion command and before the
  next one;
- odometry stays consistent with the plant's truth, since the last SET_POSE (the truth
  is carried into the odometry's frame at each reset). Bounds, from encoder quantisation
  (1 count = 2 pi / 1920 rad of wheel; the heading comes from the count difference, exact
  up to less than one count per wheel, and does not grow with distance):
      heading  |err| <= 2 counts x (2 pi / 1920) x r / 2b + 0.1 mrad = 1.74 mrad from the
               start (both at 0); twice that after a SET_POSE, which takes the fractional
               count of that moment along (3.37 mrad)
      position |err| <= (heading bound) x (distance driven since the reset) + 1 mm
- telemetry periods exact in simulated time (from the --tx-log stamps): HEARTBEAT and
  POWER_STATE every 100 ms, ODOM_POSE, ODOM_TWIST and WHEEL_STATE every 20 ms;
- the run crosses the firmware's 32-bit microsecond wrap (every 71.6 min: --epoch-us
  defaults to 60 s before the first one, so 24 h cross it 20 times) and the 16-bit
  encoder counters' wrap (every 65536 counts = 34 wheel turns, 10.7 m at r = 0.05 m).

With --chaos the soak injects seeded random faults of every kind instead (docs/protocol.md
"Clearing a fault", "Bus-off"), in runs of 16 (ddrive-sim's --fault limit), each in a
slot of its own with e2e_mode CHECK and a --log row every control step (odom_period 1 ms):
ENABLE, drive both wheels, the fault comes for 1-4 s, CLEAR_FAULTS 0.5 s after the cause
went away, ENABLE again, drive 2 s, DISABLE. Per fault it checks that

- it was latched while its cause lasted (ENCODER_* for encoder-dead/wheel-stall/motor-open,
  UNDERVOLTAGE for battery-sag; bus-off: ACTIVE -> IDLE with CAN_ERROR; can-tx-fail:
  CAN_ERROR; can-rx-drop: nothing to latch), and no other fault bit came;
- the motors were at 0 V in the step the robot left ACTIVE;
- a latched fault stayed until CLEAR_FAULTS and cleared then (after the pulse test);
- the robot drove again: ACTIVE, no fault, both wheels within 20 % of the command.

Prints progress (simulated hours done) and a summary; exit status 0 when every check
holds, 1 when one fails, 2 on bad arguments.
"""
from __future__ import annotations

import argparse
import math
import os
import random
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SIM = ROOT / "build" / "rel" / "ddrive-sim"
sys.path.insert(0, str(ROOT / "tests" / "support"))  # the candump -L helper the tests use
import candump

NODE = 1
# message ids for node 1 (proto/ddrive.dbc: id = node << 5 | msg)
ID_SET_STATE, ID_CMD_VELOCITY, ID_CMD_WHEELS, ID_SET_POSE = 0x22, 0x24, 0x25, 0x27
ID_CLEAR_FAULTS, ID_PARAM_REQUEST = 0x23, 0x28
NAMES = {0x21: "HEARTBEAT", 0x2D: "POWER_STATE", 0x2A: "ODOM_POSE", 0x2B: "ODOM_TWIST",
         0x2C: "WHEEL_STATE"}

WARN_CMD_TIMEOUT = 1


DB = None  # cantools database of proto/ddrive.dbc, loaded on first use


def dbc():
    global DB
    if DB is None:
        import cantools  # the project venv's

        DB = cantools.database.load_file(str(ROOT / "proto" / "ddrive.dbc"))
    return DB


E2E_COUNTERS: dict[str, int] = {}  # the next alive counter per protected message


def encode(name: str, **signals: float) -> bytes:
    """The payload of `name` (node 1) by cantools from the DBC: no scale written twice.
    A protected message (docs/protocol.md, end-to-end protection) gets the next alive
    counter of its kind and its CRC, as the host tool sends it."""
    from ddrive.dbc import e2e_crc  # the project venv's

    msg = dbc().get_message_by_name(name)
    if not any(s.name == "e2e_crc" for s in msg.signals):
        return msg.encode(signals)
    counter = E2E_COUNTERS.get(name, 0)
    E2E_COUNTERS[name] = (counter + 1) & 0x0F
    data = msg.encode({**signals, "e2e_counter": counter, "e2e_crc": 0})
    return data[:-1] + bytes((e2e_crc(msg.frame_id | NODE << 5, data),))


def param_default(name: str) -> float:
    """A parameter's default, physical, from the DBC (its GenSigStartValue)."""
    sig = dbc().get_message_by_name("PARAM_RESPONSE").get_signal_by_name(f"value_{name}")
    return sig.raw_initial * sig.scale + sig.offset


CMD_TIMEOUT_US = round(param_default("cmd_timeout") * 1e6)  # cmd_timeout's default
# the firmware's default geometry (the DBC's defaults; the default robot matches them)
WHEEL_RADIUS_M, TRACK_M = param_default("wheel_radius"), param_default("wheel_separation")
CPR = round(param_default("encoder_cpr"))
_HB_US, _ODOM_US = (round(param_default(n) * 1000) for n in ("heartbeat_period", "odom_period"))  # ms
PERIODIC_US = {0x21: _HB_US, 0x2D: _HB_US, 0x2A: _ODOM_US, 0x2B: _ODOM_US, 0x2C: _ODOM_US}
HEADING_BOUND_RAD = 2 * (2 * math.pi / CPR) * WHEEL_RADIUS_M / TRACK_M + 1e-4
HEADING_BOUND_AFTER_RESET_RAD = 4 * (2 * math.pi / CPR) * WHEEL_RADIUS_M / TRACK_M + 1e-4
POSITION_BOUND_BASE_M = 1e-3
WRAP_US = 1 << 32
ENCODER_WRAP_RAD = 65536 * 2 * math.pi / CPR
FAULT_STATE = 3


def line(t_us: int, fid: int, data: bytes) -> str:
    return candump.line(t_us / 1e6, fid, data) + "\n"


def cmd_velocity(v_m_s: float, w_rad_s: float) -> Callable[[], bytes]:
    """Frames of one command: each call the next alive counter."""
    return lambda: encode("CMD_VELOCITY", linear=round(v_m_s, 3), angular=round(w_rad_s, 3))


def cmd_wheels(left: float, right: float) -> Callable[[], bytes]:
    return lambda: encode("CMD_WHEELS", left=round(left, 3), right=round(right, 3))


def set_pose(x_m: float, y_m: float, theta_rad: float) -> bytes:
    return encode("SET_POSE", x=round(x_m, 4), y=round(y_m, 4), theta=round(theta_rad, 4))


def generate(path: Path, duration_s: float, rng: random.Random) -> tuple[list[int], list[tuple[int, int]]]:
    """Write the replay log; returns the times (us) of its SET_POSE frames and the
    pauses between motion commands longer than cmd_timeout, as (last command, next).

    Frames every 100 ms (the replay grid; the --log rows fall on it too). Segments of
    1-20 s: an arc (CMD_VELOCITY) or a wheel pair (CMD_WHEELS), each followed by its
    reverse so the robot stays near where it started, then a stop; now and then a pause
    without commands (the watchdog expires: CMD_TIMEOUT, not a fault) or a SET_POSE."""
    end_us = int(duration_s * 1e6)
    poses: list[int] = []
    pauses: list[tuple[int, int]] = []
    last_cmd = 0  # the ENABLE: the watchdog counts from entering ACTIVE
    chunk: list[str] = []
    t = 0
    step = 100_000
    with open(path, "w") as f:
        f.write(line(0, ID_SET_STATE, encode("SET_STATE", request=1)))
        t = step

        def emit(fid: int, data: Callable[[], bytes], seconds: float) -> None:
            nonlocal t, last_cmd
            n = max(1, int(seconds * 10))
            for _ in range(n):
                if t >= end_us:
                    return
                if t - last_cmd >= CMD_TIMEOUT_US:
                    pauses.append((last_cmd, t))
                chunk.append(line(t, fid, data()))
                last_cmd = t
                t += step
            if len(chunk) > 10000:
                f.writelines(chunk)
                chunk.clear()

        while t < end_us:
            seconds = rng.uniform(1.0, 20.0)
            if rng.random() < 0.5:
                v, w = rng.uniform(-1.2, 1.2), rng.uniform(-4.0, 4.0)
                emit(ID_CMD_VELOCITY, cmd_velocity(v, w), seconds)
                emit(ID_CMD_VELOCITY, cmd_velocity(-v, -w), seconds)
            else:
                left, right = rng.uniform(-25.0, 25.0), rng.uniform(-25.0, 25.0)
                emit(ID_CMD_WHEELS, cmd_wheels(left, right), seconds)
                emit(ID_CMD_WHEELS, cmd_wheels(-left, -right), seconds)
            emit(ID_CMD_VELOCITY, cmd_velocity(0.0, 0.0), rng.uniform(0.2, 2.0))
            r = rng.random()
            if r < 0.05:
                t += int(rng.uniform(0.5, 5.0) * 10) * step      # silence: the watchdog stops it
            elif r < 0.06 and t < end_us:
                poses.append(t)
                chunk.append(line(t, ID_SET_POSE, set_pose(rng.uniform(-100, 100), rng.uniform(-100, 100),
                                                           rng.uniform(-3.1, 3.1))))
                t += step
        f.writelines(chunk)
    if end_us - last_cmd >= CMD_TIMEOUT_US:
        pauses.append((last_cmd, end_us + CMD_TIMEOUT_US))
    return poses, pauses


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Csv:
    """Checks of the --log stream: faults, odometry against truth."""

    def __init__(self, poses: list[int], pauses: list[tuple[int, int]], total_s: float, progress: bool):
        self.poses = [p / 1e6 for p in poses]
        self.pauses = [(a / 1e6, b / 1e6) for a, b in pauses]
        self.wd_spurious = 0          # rows with CMD_TIMEOUT outside a pause
        self.wd_missed = 0            # rows in a pause, past cmd_timeout, without it
        self.wd_first_bad: str | None = None
        self.total_s = total_s
        self.progress = progress
        self.rows = 0
        self.fault_rows = 0
        self.first_fault: str | None = None
        self.worst_pos = 0.0          # m
        self.worst_pos_ratio = 0.0    # of the bound
        self.worst_head = 0.0         # rad
        self.worst_head_ratio = 0.0   # of the bound
        self.max_dist = 0.0           # m from the origin (truth)
        self.enc_travel = 0.0         # rad of wheel, both wheels, |.|
        self.t_end = 0.0
        self.error: str | None = None

    def run(self, path: str) -> None:
        try:
            self._run(path)
        except Exception as e:  # noqa: BLE001 - reported in the summary
            self.error = f"--log: {e!r}"

    def _run(self, path: str) -> None:
        with open(path) as f:
            head = f.readline().strip().split(",")
            ix = {k: i for i, k in enumerate(head)}
            it, ixx, iy, ith, iv = ix["t"], ix["x"], ix["y"], ix["theta"], ix["v"]
            il, ir = ix["left_speed"], ix["right_speed"]
            iox, ioy, ioth = ix["odom_x"], ix["odom_y"], ix["odom_theta"]
            ist, ifa, iwa = ix["state"], ix["faults"], ix["warnings"]
            pauses, pi = self.pauses, 0
            timeout_s = CMD_TIMEOUT_US / 1e6
            ref = None           # (truth x, y, theta, odom x, y, theta) at the last reset
            dist = 0.0
            prev_t = 0.0
            pose_i = 0
            next_report = 0.0
            for ln in f:
                c = ln.split(",")
                t = float(c[it])
                self.rows += 1
                if c[ifa] != "0" or c[ist] == str(FAULT_STATE):
                    self.fault_rows += 1
                    if self.first_fault is None:
                        self.first_fault = ln.strip()
                # CMD_TIMEOUT exactly in the pauses: from cmd_timeout after the last command
                # to the next one (which clears it in the step it arrives)
                while pi < len(pauses) and pauses[pi][1] < t - 1e-7:
                    pi += 1
                wd = int(c[iwa]) & WARN_CMD_TIMEOUT
                inside = pi < len(pauses) and pauses[pi][0] + timeout_s - 1e-7 <= t < pauses[pi][1] - 1e-7
                if bool(wd) != inside:
                    if wd:
                        self.wd_spurious += 1
                    else:
                        self.wd_missed += 1
                    if self.wd_first_bad is None:
                        self.wd_first_bad = ln.strip()
                dt = t - prev_t
                prev_t = t
                v = float(c[iv])
                dist += abs(v) * dt
                self.enc_travel += (abs(float(c[il])) + abs(float(c[ir]))) * dt
                tx, ty, tth = float(c[ixx]), float(c[iy]), float(c[ith])
                ox, oy, oth = float(c[iox]), float(c[ioy]), float(c[ioth])
                reset = pose_i < len(self.poses) and t >= self.poses[pose_i] - 1e-7
                if ref is None or reset:
                    if reset:
                        pose_i += 1
                    ref = (tx, ty, tth, ox, oy, oth)
                    dist = 0.0
                    continue
                rtx, rty, rtth, rox, roy, roth = ref
                a = roth - rtth
                dx, dy = tx - rtx, ty - rty
                ex = rox + math.cos(a) * dx - math.sin(a) * dy - ox
                ey = roy + math.sin(a) * dx + math.cos(a) * dy - oy
                eh = abs(wrap_angle(tth - rtth + roth - oth))
                ep = math.hypot(ex, ey)
                hb = HEADING_BOUND_RAD if pose_i == 0 else HEADING_BOUND_AFTER_RESET_RAD
                bound = hb * dist + POSITION_BOUND_BASE_M
                self.worst_head_ratio = max(self.worst_head_ratio, eh / hb)
                self.worst_pos = max(self.worst_pos, ep)
                self.worst_pos_ratio = max(self.worst_pos_ratio, ep / bound)
                self.worst_head = max(self.worst_head, eh)
                self.max_dist = max(self.max_dist, math.hypot(tx, ty))
                if self.progress and t >= next_report:
                    print(f"  soak: {t / 3600:6.2f} of {self.total_s / 3600:.2f} simulated hours", flush=True)
                    next_report += max(self.total_s / 20, 60.0)
            self.t_end = prev_t


class Tx:
    """Checks of the --tx-log stream: periods of the periodic messages."""

    def __init__(self) -> None:
        self.last: dict[int, int] = {}
        self.count: dict[int, int] = {k: 0 for k in PERIODIC_US}
        self.worst_dev_us: dict[int, int] = {k: 0 for k in PERIODIC_US}
        self.first_bad: str | None = None
        self.lines = 0
        self.error: str | None = None

    def run(self, path: str) -> None:
        try:
            self._run(path)
        except Exception as e:  # noqa: BLE001
            self.error = f"--tx-log: {e!r}"

    def _run(self, path: str) -> None:
        periodic = PERIODIC_US
        last, count, worst = self.last, self.count, self.worst_dev_us
        with open(path) as f:
            for ln in f:
                self.lines += 1
                sp = ln.index(" ")
                hs = ln.index("#", sp)
                fid = int(ln[hs - 3:hs], 16)
                if fid not in periodic:
                    continue
                dot = ln.index(".")
                t = int(ln[1:dot]) * 1_000_000 + int(ln[dot + 1:dot + 7])
                count[fid] += 1
                p = last.get(fid)
                last[fid] = t
                if p is not None:
                    dev = abs(t - p - periodic[fid])
                    if dev > worst[fid]:
                        worst[fid] = dev
                        if self.first_bad is None and dev:
                            self.first_bad = ln.strip()


# ---------------------------------------------------------------- --chaos

CHAOS_KINDS = ["encoder-dead-left", "encoder-dead-right", "wheel-stall-left", "wheel-stall-right",
               "motor-open-left", "motor-open-right", "battery-sag", "can-bus-off", "can-tx-fail",
               "can-rx-drop"]
ENCODER_LEFT, ENCODER_RIGHT, UNDERVOLTAGE = 8, 16, 4
STATE_IDLE, STATE_ACTIVE = 1, 2
FAULTS_PER_RUN = 16  # ddrive-sim's --fault limit
CHAOS_LEAD_S = 1.5   # driving before the fault
CHAOS_CLEAR_S = 0.5  # CLEAR_FAULTS this long after the cause went away
CHAOS_ENABLE_S = 0.5  # then ENABLE (the pulse test and its brake last at most 0.4 s)
CHAOS_DRIVE_S = 2.0  # then drive


def warn_bit(name: str) -> int:
    sig = dbc().get_message_by_name("HEARTBEAT").get_signal_by_name("warnings")
    return next(int(k) for k, v in sig.choices.items() if str(v) == name)


def param_index(name: str) -> int:
    sig = dbc().get_message_by_name("PARAM_REQUEST").get_signal_by_name("index")
    return next(int(k) for k, v in sig.choices.items() if str(v) == name)


def param_write(name: str, value: float) -> bytes:
    return encode("PARAM_REQUEST", op=1, index=param_index(name), **{f"value_{name}": value})


class Slot:
    """One injected fault and the script around it (times in s of simulated time)."""

    def __init__(self, t0: float, kind: str, arg: str, dur: float, wheel: float):
        self.kind, self.arg, self.dur, self.wheel = kind, arg, dur, wheel
        self.t0 = t0
        self.t_fault = t0 + CHAOS_LEAD_S
        self.t_gone = self.t_fault + dur
        self.t_clear = self.t_gone + CHAOS_CLEAR_S
        self.t_enable = self.t_clear + CHAOS_ENABLE_S
        self.t_stop = self.t_enable + CHAOS_DRIVE_S
        self.t_end = self.t_stop + 0.3
        side = ENCODER_LEFT if kind.endswith("-left") else ENCODER_RIGHT
        self.bit = side if kind.split("-")[0] in ("encoder", "wheel", "motor") else (
            UNDERVOLTAGE if kind == "battery-sag" else 0)
        # what the log showed
        self.latched_at: float | None = None    # first row with the fault bit
        self.left_active_at: float | None = None  # first row after the fault not ACTIVE
        self.off_same_step: bool | None = None
        self.can_error = False
        self.other_bits = 0
        self.dropped_early: float | None = None  # fault gone before CLEAR_FAULTS
        self.cleared_at: float | None = None
        self.refused_after_clear = False
        self.drive_rows = 0
        self.drive_ok_rows = 0
        self.speed_sum = [0.0, 0.0]

    def spec(self) -> str:
        return f"{self.kind}@{self.t_fault:.3f}+{self.dur:.3f}{self.arg}"

    def problems(self) -> list[str]:
        p = []
        if self.bit and (self.latched_at is None or self.latched_at > self.t_gone):
            p.append("not latched while its cause lasted")
        if self.kind == "can-bus-off" and not (self.left_active_at is not None and self.can_error):
            p.append("bus-off: no IDLE with CAN_ERROR")
        if self.kind == "can-tx-fail" and not self.can_error:
            p.append("no CAN_ERROR")
        if self.off_same_step is False:
            p.append("motors not at 0 V in the step the robot left ACTIVE")
        if self.other_bits:
            p.append(f"unexpected fault bits {self.other_bits}")
        if self.dropped_early is not None:
            p.append(f"fault gone at {self.dropped_early:.3f} s before CLEAR_FAULTS")
        if self.bit and self.cleared_at is None:
            p.append("not cleared after the cause went away")
        if self.refused_after_clear:
            p.append("CLEAR_REFUSED after the cause went away")
        n = max(self.drive_rows, 1)
        mean = [abs(v) / n for v in self.speed_sum]
        if self.drive_ok_rows != self.drive_rows or self.drive_rows == 0 or \
                any(abs(m - abs(self.wheel)) > 0.2 * abs(self.wheel) for m in mean):
            p.append(f"did not drive again ({self.drive_ok_rows}/{self.drive_rows} rows ACTIVE without "
                     f"fault, mean wheel speeds {mean[0]:.2f} / {mean[1]:.2f} rad/s of {abs(self.wheel):.2f})")
        return [f"{self.spec()}: {x}" for x in p]


def chaos_plan(rng: random.Random, t_start: float, n: int) -> list[Slot]:
    slots = []
    t = t_start
    for _ in range(n):
        kind = rng.choice(CHAOS_KINDS)
        arg = {"battery-sag": ":8.0", "can-tx-fail": f":{rng.choice((10, 50, 100))}",
               "can-rx-drop": f":{rng.choice((30, 100))}"}.get(kind, "")
        dur = round(rng.uniform(1.0, 4.0), 3)
        wheel = round(rng.choice((-1, 1)) * rng.uniform(3.0, 8.0), 3)
        slots.append(Slot(t, kind, arg, dur, wheel))
        t = slots[-1].t_end
    return slots


def chaos_log(path: Path, slots: list[Slot]) -> None:
    lines = [line(0, ID_PARAM_REQUEST, param_write("odom_period", 1)),
             line(200, ID_PARAM_REQUEST, param_write("e2e_mode", 1))]
    us = lambda t: round(t * 1e6)
    for sl in slots:
        lines.append(line(us(sl.t0), ID_SET_STATE, encode("SET_STATE", request=1)))
        t = sl.t0 + 0.01
        while t < sl.t_clear - 0.2:  # commands keep coming in FAULT (rejected there)
            lines.append(line(us(t), ID_CMD_WHEELS, encode("CMD_WHEELS", left=sl.wheel, right=sl.wheel)))
            t += 0.05
        lines.append(line(us(sl.t_clear), ID_CLEAR_FAULTS, b""))
        lines.append(line(us(sl.t_enable), ID_SET_STATE, encode("SET_STATE", request=1)))
        t = sl.t_enable + 0.01
        while t < sl.t_stop:
            lines.append(line(us(t), ID_CMD_WHEELS, encode("CMD_WHEELS", left=sl.wheel, right=sl.wheel)))
            t += 0.05
        lines.append(line(us(sl.t_stop), ID_CMD_WHEELS, encode("CMD_WHEELS", left=0.0, right=0.0)))
        lines.append(line(us(sl.t_stop + 0.2), ID_SET_STATE, encode("SET_STATE", request=0)))
    path.write_text("".join(lines))


def chaos_check(path: str, slots: list[Slot], err: list[str], tx_dropped: list[int]) -> None:
    try:
        can_error, refused = warn_bit("CAN_ERROR"), warn_bit("CLEAR_REFUSED")
        with open(path) as f:
            head = f.readline().strip().split(",")
            ix = {k: i for i, k in enumerate(head)}
            it, ist, ifa, iwa = ix["t"], ix["state"], ix["faults"], ix["warnings"]
            ilv, irv, ils, irs = ix["left_voltage"], ix["right_voltage"], ix["left_speed"], ix["right_speed"]
            itx = ix["tx_dropped"]
            k = 0
            prev_state = 0
            for ln in f:
                c = ln.split(",")
                t = float(c[it])
                while k < len(slots) and t >= slots[k].t_end - 1e-7:
                    k += 1
                tx_dropped[-1] = int(c[itx])
                if k == len(slots):
                    continue  # read to the end: the simulator must not die of SIGPIPE
                sl = slots[k]
                state, faults, warns = int(c[ist]), int(c[ifa]), int(c[iwa])
                if sl.t_fault - 1e-7 <= t < sl.t_clear - 1e-7:
                    if faults & ~sl.bit:
                        sl.other_bits |= faults & ~sl.bit
                    if sl.bit and faults & sl.bit and sl.latched_at is None:
                        sl.latched_at = t
                    if sl.latched_at is not None and not faults & sl.bit and sl.dropped_early is None:
                        sl.dropped_early = t
                    if warns & can_error and t < sl.t_gone + 0.05:
                        sl.can_error = True
                    if prev_state == STATE_ACTIVE and state != STATE_ACTIVE and sl.left_active_at is None:
                        sl.left_active_at = t
                        sl.off_same_step = float(c[ilv]) == 0.0 and float(c[irv]) == 0.0
                elif sl.t_clear - 1e-7 <= t < sl.t_enable - 1e-7:
                    if faults & ~sl.bit:
                        sl.other_bits |= faults & ~sl.bit
                    if sl.bit and faults == 0 and sl.cleared_at is None:
                        sl.cleared_at = t
                    if warns & refused and t > sl.t_clear + 0.45:
                        sl.refused_after_clear = True
                elif sl.t_enable + 1.0 - 1e-7 <= t < sl.t_stop - 1e-7:
                    sl.drive_rows += 1
                    sl.drive_ok_rows += state == STATE_ACTIVE and faults == 0
                    sl.speed_sum[0] += float(c[ils])
                    sl.speed_sum[1] += float(c[irs])
                prev_state = state
    except Exception as e:  # noqa: BLE001 - reported in the summary
        err.append(f"--log: {e!r}")


def chaos_main(a: argparse.Namespace) -> int:
    total_s = a.hours * 3600.0
    rng = random.Random(a.seed)
    wall0 = time.monotonic()
    injected: dict[str, int] = {}
    latched: dict[str, int] = {}
    cleared: dict[str, int] = {}
    drove: dict[str, int] = {}
    problems: list[str] = []
    left_active = off_same_step = 0
    tx_dropped = [0]  # frames the firmware could not send, per run (the last --log row)
    sim_s = 0.0
    runs = 0
    while sim_s < total_s:
        slots = chaos_plan(rng, 0.5, FAULTS_PER_RUN)
        run_s = slots[-1].t_end + 0.1
        with tempfile.TemporaryDirectory(prefix="ddrive-chaos-") as tmp:
            log = Path(tmp) / "chaos.log"
            chaos_log(log, slots)
            fifo = os.path.join(tmp, "log.csv")
            os.mkfifo(fifo)
            err: list[str] = []
            tx_dropped.append(0)
            th = threading.Thread(target=chaos_check, args=(fifo, slots, err, tx_dropped))
            th.start()
            argv = [a.sim, "--replay", str(log), "--speed", "0", "--duration", f"{run_s:.6f}",
                    "--seed", str(rng.randrange(1 << 32)), "--log", fifo]
            for sl in slots:
                argv += ["--fault", sl.spec()]
            sim = subprocess.run(argv, capture_output=True, text=True, check=False)
            if sim.returncode != 0:
                try:
                    os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
                except OSError:
                    pass
                problems.append(f"run {runs}: ddrive-sim exited {sim.returncode}: {sim.stderr.strip()}")
            th.join()
            problems += [f"run {runs}: {e}" for e in err]
        for sl in slots:
            injected[sl.kind] = injected.get(sl.kind, 0) + 1
            if not sl.bit or (sl.latched_at is not None and sl.latched_at <= sl.t_gone):
                latched[sl.kind] = latched.get(sl.kind, 0) + (1 if sl.bit or sl.can_error else 0)
            if sl.bit and sl.cleared_at is not None:
                cleared[sl.kind] = cleared.get(sl.kind, 0) + 1
            left_active += sl.left_active_at is not None
            off_same_step += bool(sl.off_same_step)
            sp = sl.problems()
            if not any("did not drive again" in x for x in sp):
                drove[sl.kind] = drove.get(sl.kind, 0) + 1
            problems += [f"run {runs}: {x}" for x in sp]
        sim_s += run_s
        runs += 1
        if not a.quiet:
            print(f"  chaos: {sim_s / 3600:6.3f} of {total_s / 3600:.2f} simulated hours, "
                  f"{sum(injected.values())} faults, {len(problems)} problems", flush=True)
    wall = time.monotonic() - wall0
    print(f"chaos soak summary (seed {a.seed}): {sim_s / 3600:.3f} simulated hours in {runs} runs, "
          f"wall time {wall:.1f} s")
    print(f"  {'kind':<20} {'injected':>8} {'latched':>8} {'cleared':>8} {'drove':>8}")
    for kind in CHAOS_KINDS:
        print(f"  {kind:<20} {injected.get(kind, 0):>8} {latched.get(kind, 0):>8} "
              f"{cleared.get(kind, 0):>8} {drove.get(kind, 0):>8}")
    print("  (latched: the fault bit, or CAN_ERROR for the CAN kinds; cleared: latched faults only)")
    print(f"  left ACTIVE {left_active} times, motors at 0 V in that same step {off_same_step} times")
    print(f"  frames the firmware could not send (bus-off, failed transmissions): {sum(tx_dropped)}")
    for p in problems[:50]:
        print(f"  FAIL: {p}")
    if len(problems) > 50:
        print(f"  ... and {len(problems) - 50} more")
    print("chaos: " + ("FAILED" if problems else "ok"))
    return 1 if problems else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, required=True, help="simulated hours (> 0)")
    ap.add_argument("--epoch-us", type=int, default=WRAP_US - 60_000_000,
                    help="the firmware's time base at simulated 0 (default: 60 s before the wrap)")
    ap.add_argument("--seed", type=int, default=1, help="random seed of the drive log (default 1)")
    ap.add_argument("--sim", default=str(DEFAULT_SIM), help="ddrive-sim binary")
    ap.add_argument("--keep", metavar="DIR", help="write the replay log into DIR and keep it")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    ap.add_argument("--chaos", action="store_true", help="inject seeded random faults of every kind")
    a = ap.parse_args(argv)
    if not a.hours > 0 or not 0 <= a.epoch_us < WRAP_US:
        ap.error("--hours must be > 0 and --epoch-us in 0..2^32-1")
    if not os.access(a.sim, os.X_OK):
        print(f"soak: {a.sim} not built: run `make all`", file=sys.stderr)
        return 2
    if a.chaos:
        return chaos_main(a)
    total_s = a.hours * 3600.0
    wall0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="ddrive-soak-") as tmp:
        log = Path(a.keep or tmp) / "soak-replay.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        poses, pauses = generate(log, total_s, random.Random(a.seed))
        gen_s = time.monotonic() - wall0
        csv_fifo, tx_fifo = os.path.join(tmp, "log.csv"), os.path.join(tmp, "tx.log")
        os.mkfifo(csv_fifo)
        os.mkfifo(tx_fifo)
        c, x = Csv(poses, pauses, total_s, not a.quiet), Tx()
        threads = [threading.Thread(target=c.run, args=(csv_fifo,)),
                   threading.Thread(target=x.run, args=(tx_fifo,))]
        for th in threads:
            th.start()
        sim = subprocess.run([a.sim, "--replay", str(log), "--speed", "0", "--duration", f"{total_s:.6f}",
                              "--epoch-us", str(a.epoch_us), "--log", csv_fifo, "--tx-log", tx_fifo],
                             capture_output=True, text=True, check=False)
        if sim.returncode != 0:
            # unblock readers waiting for a writer that never came
            for p in (csv_fifo, tx_fifo):
                try:
                    os.close(os.open(p, os.O_WRONLY | os.O_NONBLOCK))
                except OSError:
                    pass
        for th in threads:
            th.join()
    wall = time.monotonic() - wall0

    wraps = (a.epoch_us + int(total_s * 1e6)) // WRAP_US
    expect = {k: int(total_s * 1e6 // p) for k, p in PERIODIC_US.items()}
    problems = []
    if sim.returncode != 0:
        problems.append(f"ddrive-sim exited {sim.returncode}: {sim.stderr.strip()}")
    for e in (c.error, x.error):
        if e:
            problems.append(e)
    if c.fault_rows:
        problems.append(f"{c.fault_rows} --log rows with a fault, first: {c.first_fault}")
    if c.wd_spurious or c.wd_missed:
        problems.append(f"watchdog: {c.wd_spurious} rows with CMD_TIMEOUT outside a pause, {c.wd_missed} "
                        f"in a pause without it; first: {c.wd_first_bad}")
    if c.worst_pos_ratio > 1.0 or c.worst_head_ratio > 1.0:
        problems.append("odometry outside its bound")
    worst_dev = max(x.worst_dev_us.values())
    if worst_dev:
        problems.append(f"telemetry period off by {worst_dev} us, first at: {x.first_bad}")
    for k, n in x.count.items():
        if abs(n - expect[k]) > 1:
            problems.append(f"{NAMES[k]}: {n} frames, expected {expect[k]}")
    if abs(c.t_end - total_s) > 0.1:
        problems.append(f"--log ended at {c.t_end:.3f} s, not {total_s:.3f} s")

    print(f"soak summary (seed {a.seed}):")
    print(f"  simulated hours        {c.t_end / 3600:.3f} (wall time {wall:.1f} s, "
          f"{c.t_end / max(wall, 1e-9):.0f} x real time; log generated in {gen_s:.1f} s)")
    print(f"  32-bit us wraps        {wraps} (epoch {a.epoch_us})")
    print(f"  encoder counter travel {c.enc_travel / ENCODER_WRAP_RAD:.0f} x 2^16 counts (both wheels)")
    print(f"  pose resets            {len(poses)}; farthest from the origin {c.max_dist:.1f} m")
    print(f"  worst odometry error   {c.worst_pos * 1e3:.3f} mm ({c.worst_pos_ratio * 100:.1f} % of its bound), "
          f"heading {c.worst_head * 1e3:.3f} mrad ({c.worst_head_ratio * 100:.1f} % of its bound, "
          f"{HEADING_BOUND_RAD * 1e3:.2f} / {HEADING_BOUND_AFTER_RESET_RAD * 1e3:.2f} mrad)")
    print("  worst period deviation " + ", ".join(f"{NAMES[k]} {x.worst_dev_us[k]} us ({x.count[k]} frames)"
                                                  for k in PERIODIC_US))
    print(f"  watchdog               {len(pauses)} pauses > cmd_timeout; CMD_TIMEOUT outside them "
          f"{c.wd_spurious} rows, missing in them {c.wd_missed} rows")
    print(f"  faults                 {c.fault_rows} rows of {c.rows}")
    for p in problems:
        print(f"  FAIL: {p}")
    print("soak: " + ("FAILED" if problems else "ok"))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
