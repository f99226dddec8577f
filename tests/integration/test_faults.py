"""Fault injection (ddrive-sim --fault KIND@T[+DURATION][:ARG]) against the firmware's
fault handling (docs/firmware.md §6, §9): each injected fault raises its flag within a
stated bound, stops the motors, stays latched until CLEAR_FAULTS and clears only once
the cause is gone.

Two kinds of test:
- deterministic: a --replay log at --speed 0, the firmware state read from --log rows
  every 1 ms (the log sets odom_period to 1 ms) and the frames it sent from --tx-log;
  these measure each fault's detection time exactly, in simulated time, and print it;
- live over vcan0 at --speed 1, seen as any CAN tool sees the robot; detection is
  bracketed by the HEARTBEAT counter (heartbeat n is sent at simulated n x 100 ms).

The bounds come from firmware/include/safety.h: the encoder check ("driven and
still": |voltage| > 3 V and |speed| < 0.3 rad/s) debounces 200 ms, the under-voltage
check (< 9.0 V) 50 ms and clears only from 9.5 V up.
"""
from __future__ import annotations

import csv
import math
import subprocess
import time
from pathlib import Path
from typing import Any

import candump
import pytest
from conftest import BUILD, CHANNEL, pil_argv
from simbus import (
    MSG,
    PARAM_OPS,
    decode,
    drain,
    msg_id,
    param,
    param_index,
    param_request,
    payload,
    send,
)

SIM = BUILD / "ddrive-sim"

# HEARTBEAT bits and states (the DBC's)
UNDERVOLTAGE, ENCODER_LEFT, ENCODER_RIGHT = 4, 8, 16
CMD_TIMEOUT = 1
IDLE, ACTIVE, FAULT = 1, 2, 3

# safety.h: debounce times and what may add to them
ENCODER_DEBOUNCE_S = 0.200
UNDERVOLTAGE_DEBOUNCE_S = 0.050
STEP_S = 0.001
# Before the 200 ms debounce starts, the speed estimate must fall below 0.3 rad/s and
# the PI output pass 3 V: the estimator's lag (tens of ms) and the integrator's wind-up.
ENCODER_DETECT_MAX_S = ENCODER_DEBOUNCE_S + 0.100
# the battery reading is immediate: the debounce plus at most two steps of alignment
UNDERVOLTAGE_DETECT_MAX_S = UNDERVOLTAGE_DEBOUNCE_S + 2 * STEP_S
WARNINGS = {str(v): k for k, v in MSG["HEARTBEAT"].get_signal_by_name("warnings").choices.items()}
CLEAR_REFUSED = WARNINGS["CLEAR_REFUSED"]  # CLEAR_FAULTS' test found the cause present
# CLEAR_FAULTS' pulse test of an ENCODER_* fault lasts at most 200 ms, then brakes at most as long
PROOF_MAX_S = 0.400 + 2 * STEP_S

PARAM_INDEX = {str(v): k for k, v in MSG["PARAM_REQUEST"].get_signal_by_name("index").choices.items()}


# ---------------------------------------------------------------- replay helpers

def frame_line(t: float, name: str, node: int = 1, **signals: Any) -> str:
    """One candump -L line of message `name` at t seconds."""
    data = payload(name, node, strict=False, **signals)
    return candump.line(t, msg_id(name, node), data)


def param_line(t: float, op: int, name: str, value: float = 0) -> str:
    return frame_line(t, "PARAM_REQUEST", op=op, index=PARAM_INDEX[name], **{f"value_{name}": value})


def commands(t0: float, t1: float, name: str = "CMD_WHEELS", period: float = 0.05,
             **signals: float) -> list[str]:
    """A motion command every `period` from t0 up to (not including) t1."""
    n = round((t1 - t0) / period)
    return [frame_line(t0 + k * period, name, **signals) for k in range(n)]


def run_replay(tmp_path: Path, lines: list[str], duration: float,
               *extra: str, name: str = "run") -> tuple[list[dict[str, float]], list[tuple[float, int, bytes]]]:
    """Run ddrive-sim on a replay log at --speed 0; returns (--log rows, --tx-log frames).
    Lines are sorted by their timestamp first (the log must not go backwards)."""
    log = tmp_path / f"{name}.log"
    ordered = sorted(lines, key=lambda s: float(s[1:s.index(")")]))
    # the replay's times count from its first frame: start it at 0
    assert float(ordered[0][1:ordered[0].index(")")]) == 0.0
    log.write_text("\n".join(ordered) + "\n")
    out, tx = tmp_path / f"{name}.csv", tmp_path / f"{name}.tx.log"
    subprocess.run(pil_argv([str(a) for a in (SIM, "--replay", log, "--speed", "0", "--duration", str(duration),
                                              "--log", out, "--tx-log", tx, *extra)]), check=True, timeout=120)
    with open(out) as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    return rows, read_tx_log(tx)


def read_tx_log(path: Path) -> list[tuple[float, int, bytes]]:
    """(t, id, data) of each line of a candump -L file."""
    return candump.read(path)


def first(rows: list[dict[str, float]], pred, after: float = -1.0) -> dict[str, float] | None:
    return next((r for r in rows if r["t"] >= after - 1e-9 and pred(r)), None)


def between(rows: list[dict[str, float]], t0: float, t1: float) -> list[dict[str, float]]:
    return [r for r in rows if t0 - 1e-9 <= r["t"] < t1 - 1e-9]


def fast_log() -> list[str]:
    """ENABLE at 0 and odom_period = 1 ms, so --log has a row every step."""
    return [frame_line(0.0, "SET_STATE", request=1), param_line(0.0005, 1, "odom_period", 1)]


# ---------------------------------------------------------------- deterministic: plant faults

# kind, fault bit, the wheel command that drives the faulty wheel, and whether the robot is
# already driving when the fault comes. Here the open motor circuit is met from rest with the
# other wheel held ("driven and still"); the test below opens it while driving straight, where
# the firmware sees it as current expected but none flowing.
PLANT_FAULTS = [
    ("encoder-dead-left", ENCODER_LEFT, {"left": 5.0, "right": 5.0}, True),
    ("encoder-dead-right", ENCODER_RIGHT, {"left": 5.0, "right": 5.0}, True),
    ("wheel-stall-left", ENCODER_LEFT, {"left": 5.0, "right": 5.0}, True),
    ("wheel-stall-right", ENCODER_RIGHT, {"left": 5.0, "right": 5.0}, True),
    ("motor-open-left", ENCODER_LEFT, {"left": 5.0, "right": 0.0}, False),
    ("motor-open-right", ENCODER_RIGHT, {"left": 0.0, "right": 5.0}, False),
    ("battery-sag", UNDERVOLTAGE, {"left": 5.0, "right": 5.0}, True),
]

T_FAULT, T_CLEAR1, T_ENABLE2, T_GONE, T_CLEAR2, T_ENABLE3, T_END = 1.0, 1.5, 1.55, 2.0, 2.2, 2.3, 3.5
T_DRIVE_LATE = T_FAULT + 0.05  # start of driving when the fault comes at rest


@pytest.mark.parametrize("kind,bit,drive,moving", PLANT_FAULTS, ids=[k[0] for k in PLANT_FAULTS])
def test_plant_fault_detected_latched_and_cleared_once_cause_gone(tmp_path, kind, bit, drive, moving):
    spec = f"{kind}@{T_FAULT}+{T_GONE - T_FAULT}" + (":8.0" if kind == "battery-sag" else "")
    t_drive = 0.01 if moving else T_DRIVE_LATE
    lines = fast_log()
    lines += commands(t_drive, T_CLEAR1, **drive)          # drive; commands keep coming in FAULT
    lines.append(frame_line(T_CLEAR1, "CLEAR_FAULTS"))     # the cause is still there
    lines.append(frame_line(T_ENABLE2, "SET_STATE", request=1))
    lines += commands(T_ENABLE2 + 0.001, T_GONE - 0.05, **drive)
    lines.append(frame_line(T_CLEAR2, "CLEAR_FAULTS"))     # the cause has gone
    lines.append(frame_line(T_ENABLE3, "SET_STATE", request=1))
    lines += commands(T_ENABLE3 + 0.001, T_END, **drive)
    rows, _ = run_replay(tmp_path, lines, T_END, "--fault", spec)

    before = between(rows, 0.1, T_FAULT)
    assert all(r["faults"] == 0 and r["state"] == ACTIVE for r in before), "no fault before it is injected"

    hit = first(rows, lambda r: int(r["faults"]) != 0, after=T_FAULT)
    assert hit is not None, f"{kind}: no fault flag"
    t0 = T_FAULT if moving else T_DRIVE_LATE
    detect = hit["t"] - t0
    print(f"\n{kind}: flag {int(hit['faults'])} {detect * 1e3:.0f} ms after "
          f"{'injection' if moving else 'the first drive command after injection'} (simulated)")
    assert int(hit["faults"]) == bit and hit["state"] == FAULT
    if bit == UNDERVOLTAGE:
        assert UNDERVOLTAGE_DEBOUNCE_S - 1e-9 <= detect <= UNDERVOLTAGE_DETECT_MAX_S
    else:
        assert ENCODER_DEBOUNCE_S - 1e-9 <= detect <= ENCODER_DETECT_MAX_S

    # motors off from the step it latched, latched while commands keep coming
    latched = between(rows, hit["t"], T_CLEAR1)
    assert all(r["left_voltage"] == 0 and r["right_voltage"] == 0 for r in latched)
    assert all(int(r["faults"]) == bit and r["state"] == FAULT for r in latched)
    for side in ("left", "right"):  # the wheels brake (zero volts: tau = 0.18 s) towards rest
        assert abs(latched[-1][f"{side}_speed"]) <= 0.5 * abs(hit[f"{side}_speed"]) + 0.05, side

    if bit == UNDERVOLTAGE:
        # CLEAR_FAULTS with the battery still low: stays latched, ENABLE refused
        assert all(int(r["faults"]) == bit and r["state"] == FAULT
                   for r in between(rows, T_CLEAR1 + 0.002, T_GONE))
    else:
        # CLEAR_FAULTS runs its pulse test (docs/protocol.md "Clearing a fault"): the cause
        # is still there, so the fault stays latched, CLEAR_REFUSED says why, ENABLE is refused
        assert all(int(r["faults"]) == bit and r["state"] == FAULT for r in between(rows, T_CLEAR1, T_GONE))
        verdict = first(rows, lambda r: int(r["warnings"]) & CLEAR_REFUSED, after=T_CLEAR1)
        assert verdict is not None and verdict["t"] - T_CLEAR1 <= PROOF_MAX_S, "no CLEAR_REFUSED"
        print(f"{kind}: CLEAR_FAULTS refused {(verdict['t'] - T_CLEAR1) * 1e3:.0f} ms after it came")
        assert all(int(r["warnings"]) & CLEAR_REFUSED for r in between(rows, verdict["t"], T_CLEAR2))

    # the cause gone, still latched until CLEAR_FAULTS
    assert all(int(r["faults"]) == bit and r["state"] == FAULT
               for r in between(rows, T_GONE, T_CLEAR2))
    # cleared once the cause is gone (an ENCODER_* fault after its pulse test passed); the
    # robot obeys again and no fault comes back
    cleared = first(rows, lambda r: r["faults"] == 0, after=T_CLEAR2)
    assert cleared is not None and cleared["t"] - T_CLEAR2 <= (0.002 if bit == UNDERVOLTAGE else PROOF_MAX_S)
    tail = between(rows, cleared["t"], T_END)
    assert all(r["faults"] == 0 for r in tail)
    assert all(not int(r["warnings"]) & CLEAR_REFUSED for r in tail)
    assert all(r["state"] == IDLE for r in between(rows, cleared["t"], T_ENABLE3))
    end = rows[-1]
    assert end["state"] == ACTIVE
    # the last 0.3 s on average: one encoder count near standstill is a speed-estimate
    # spike of some 0.3 rad/s, so a single row says little
    last = between(rows, T_END - 0.3, T_END + 0.001)
    for side in ("left", "right"):
        for col in (f"est_{side}_speed", f"{side}_speed"):
            mean = sum(r[col] for r in last) / len(last)
            assert mean == pytest.approx(drive[side], abs=0.1), col


def test_motor_open_while_driving_straight_raises_encoder_fault(tmp_path):
    lines = fast_log() + commands(0.01, 4.0, left=5.0, right=5.0)
    rows, _ = run_replay(tmp_path, lines, 4.0, "--fault", "motor-open-left@1.0")
    hit = first(rows, lambda r: int(r["faults"]) != 0, after=1.0)
    end = rows[-1]
    assert hit is not None, (f"no fault: left wheel {end['left_speed']:.2f} rad/s on "
                             f"{end['left_voltage']:.1f} V after 3 s")
    print(f"\nmotor-open-left while driving straight: ENCODER fault after "
          f"{(hit['t'] - 1.0) * 1e3:.0f} ms (open circuit: current expected, none flowing)")
    assert int(hit["faults"]) == ENCODER_LEFT
    # the PI first has to push the voltage past the back-EMF by 3 V (1.5 A expected)
    assert hit["t"] - 1.0 <= ENCODER_DEBOUNCE_S + 0.8
    assert end["left_voltage"] == 0 and end["right_voltage"] == 0


def test_undervoltage_hysteresis_sag_between_trip_and_clear_levels(tmp_path):
    """9.2 V is above the 9.0 V trip: no fault. A sag to 8 V that recovers only to 9.2 V
    (below the 9.5 V clear level) cannot be cleared."""
    lines = fast_log() + commands(0.01, 1.0, left=2.0, right=2.0)
    lines += [frame_line(1.5, "CLEAR_FAULTS"), frame_line(2.5, "CLEAR_FAULTS")]
    rows, _ = run_replay(tmp_path, lines, 3.0, "--fault", "battery-sag@0.2+0.3:9.2",
                         "--fault", "battery-sag@0.6+0.3:8.0", "--fault", "battery-sag@0.9+1.2:9.2")
    assert all(r["faults"] == 0 for r in between(rows, 0, 0.6 + UNDERVOLTAGE_DEBOUNCE_S - 0.002))
    hit = first(rows, lambda r: r["faults"] != 0)
    assert hit and int(hit["faults"]) == UNDERVOLTAGE
    assert hit["t"] - 0.6 == pytest.approx(UNDERVOLTAGE_DEBOUNCE_S, abs=2 * STEP_S)
    # battery at 9.2 V from 0.9 s to 2.1 s: the clear at 1.5 s does not apply
    assert all(int(r["faults"]) == UNDERVOLTAGE and r["state"] == FAULT for r in between(rows, hit["t"], 2.5))
    # back at 12 V: the clear at 2.5 s does
    assert all(r["faults"] == 0 and r["state"] == IDLE for r in between(rows, 2.502, 3.0))


# ---------------------------------------------------------------- deterministic: receive drops

def responses(tx: list[tuple[float, int, bytes]], t0: float = 0.0, t1: float = math.inf) -> int:
    rid = msg_id("PARAM_RESPONSE")
    return sum(1 for t, fid, _ in tx if fid == rid and t0 <= t < t1)


def test_can_rx_drop_loses_its_share_of_requests_then_stops(tmp_path):
    # 400 READs 10 ms apart; 50 % dropped from 0 to 2 s, none after
    lines = [param_line(k * 0.010, 0, "speed_kp") for k in range(400)]
    _, tx = run_replay(tmp_path, lines, 4.1, "--fault", "can-rx-drop@0+2:50")
    during, after = responses(tx, 0, 2.0), responses(tx, 2.0)
    sigma = math.sqrt(200 * 0.25)
    print(f"\ncan-rx-drop 50 %: {during}/200 requests answered while dropping, {after}/200 after")
    assert abs(during - 100) <= 4 * sigma  # binomial(200, 0.5), 4 sigma
    assert after == 200


def test_can_rx_drop_all_stops_the_robot_by_its_watchdog(tmp_path):
    """100 % drops while driving: the commands are lost, so the watchdog expires
    cmd_timeout (250 ms) after the last command that got through."""
    lines = fast_log() + commands(0.01, 2.0, "CMD_VELOCITY", period=0.02, linear=0.3, angular=0.0)
    rows, _ = run_replay(tmp_path, lines, 2.0, "--fault", "can-rx-drop@1.0:100")
    last_cmd = 0.01 + 0.02 * math.floor((1.0 - 0.01) / 0.02 + 1e-9)  # the last one before 1.0 s
    hit = first(rows, lambda r: int(r["warnings"]) & CMD_TIMEOUT, after=1.0)
    assert hit is not None
    print(f"\ncan-rx-drop 100 %: CMD_TIMEOUT {(hit['t'] - 1.0) * 1e3:.0f} ms after injection, "
          f"{(hit['t'] - last_cmd) * 1e3:.0f} ms after the last command received")
    assert hit["t"] - last_cmd == pytest.approx(0.250, abs=STEP_S + 1e-9)
    assert rows[-1]["v"] == pytest.approx(0.0, abs=0.005)  # ramped to a stop
    assert all(r["state"] == ACTIVE and r["faults"] == 0 for r in between(rows, 0.1, 2.0))


# ---------------------------------------------------------------- --fault parsing

@pytest.mark.parametrize("spec", ["wheel-stall-left@1+0", "wheel-stall-left@1+-2", "battery-sag@1+2",
                                  "battery-sag@1+x:8", "can-rx-drop@1:101", "wheel-stall@1",
                                  "wheel-stall-left@-1", "wheel-stall-left@1+2:3"])
def test_bad_fault_spec_exits_2_naming_it(tmp_path, spec):
    r = subprocess.run([SIM, "--replay", "/dev/null", "--speed", "0", "--duration", "0.01",
                        "--fault", spec], capture_output=True, text=True, timeout=30, check=False)
    assert r.returncode == 2, r.stderr
    assert spec in r.stderr


def test_help_documents_every_fault_kind_and_test_options():
    out = subprocess.run([SIM, "--help"], capture_output=True, text=True, check=True).stdout
    for word in ("encoder-dead-left|right", "wheel-stall-left|right", "motor-open-left|right",
                 "battery-sag:VOLTS", "can-rx-drop:PERCENT", "+DURATION", "--epoch-us", "--tx-log"):
        assert word in out, word


# ---------------------------------------------------------------- live, over vcan0

class Live:
    """Drive a running ddrive-sim over vcan0 and watch its heartbeats."""

    def __init__(self, bus):
        self.bus = bus
        self.hb: dict[str, Any] | None = None
        self.ws: dict[str, Any] | None = None

    def pump(self, seconds: float, cmd: dict[str, float] | None = None, until=None) -> dict | None:
        """Send cmd (CMD_WHEELS) every 20 ms for up to `seconds`; return the first heartbeat
        satisfying until (None: run the whole time and return None)."""
        end = time.monotonic() + seconds
        next_cmd = 0.0
        while time.monotonic() < end:
            now = time.monotonic()
            if cmd is not None and now >= next_cmd:
                send(self.bus, "CMD_WHEELS", **cmd)
                next_cmd = now + 0.02
            msg = self.bus.recv(timeout=0.005)
            d = decode(msg) if msg is not None else None
            if d is None:
                continue
            if d[0] == "WHEEL_STATE":
                self.ws = d[1]
            if d[0] == "HEARTBEAT":
                self.hb = d[1]
                if until is not None and until(d[1]):
                    return d[1]
        return None


LIVE = [
    ("encoder-dead-left", "", ENCODER_LEFT, {"left": 5.0, "right": 5.0}, True),
    ("wheel-stall-right", "", ENCODER_RIGHT, {"left": 5.0, "right": 5.0}, True),
    ("motor-open-left", "", ENCODER_LEFT, {"left": 5.0, "right": 0.0}, False),
    ("battery-sag", ":8.0", UNDERVOLTAGE, {"left": 5.0, "right": 5.0}, True),
]


@pytest.mark.parametrize("kind,arg,bit,drive,moving", LIVE, ids=[k[0] for k in LIVE])
def test_live_fault_latches_stops_and_clears_after_cause(spawn, bus, tmp_path, kind, arg, bit, drive,
                                                         moving):
    t_fault, t_gone = 1.5, 3.5  # simulated s
    pr = spawn([SIM, "--channel", CHANNEL, "--nvm", tmp_path / "nvm.bin",
                "--fault", f"{kind}@{t_fault}+{t_gone - t_fault}{arg}"], "ddrive-sim")
    live = Live(bus)
    assert live.pump(120, until=lambda h: True), "no heartbeat"
    if not moving:  # from rest, after the fault came (heartbeat n: simulated n x 100 ms)
        assert live.pump(60, until=lambda h: h["counter"] * 0.1 >= t_fault + 0.05)
    t0 = live.hb["counter"] * 0.1 if not moving else t_fault  # simulated, within 0.1 s
    send(bus, "SET_STATE", request=1)
    assert live.pump(30, drive, until=lambda h: h["state"] == ACTIVE)
    hb = live.pump(60, drive, until=lambda h: h["faults"] != 0)
    assert hb is not None, f"{kind}: no fault flag"
    # heartbeat n goes out at simulated n x 100 ms (mod 256); the one before had no flag
    detect_hi = hb["counter"] * 0.1 - t0
    print(f"\n{kind} live: flag {hb['faults']} in heartbeat {hb['counter']}: detected within "
          f"({detect_hi - 0.1:.2f}, {detect_hi:.2f}] s of "
          f"{'injection' if moving else 'starting to drive (+- 0.1 s)'}")
    assert hb["faults"] == bit and hb["state"] == FAULT
    limit = UNDERVOLTAGE_DETECT_MAX_S if bit == UNDERVOLTAGE else ENCODER_DETECT_MAX_S
    assert detect_hi - (0.1 if moving else 0.2) < limit
    # latched and motors off while commands keep coming
    live.ws = None
    live.pump(0.5, drive)
    assert live.hb["faults"] == bit and live.hb["state"] == FAULT
    assert live.ws is not None and live.ws["left_voltage"] == 0 and live.ws["right_voltage"] == 0
    # wait for the cause to go (simulated t_gone), then clear: IDLE, no fault
    assert live.pump(60, until=lambda h: h["counter"] * 0.1 >= t_gone + 0.2)
    assert live.hb["faults"] == bit, "latched until CLEAR_FAULTS"
    send(bus, "CLEAR_FAULTS")
    assert live.pump(30, until=lambda h: h["state"] == IDLE and h["faults"] == 0)
    send(bus, "SET_STATE", request=1)
    assert live.pump(30, drive, until=lambda h: h["state"] == ACTIVE)
    live.pump(1.0, drive)
    assert live.hb["faults"] == 0 and live.hb["state"] == ACTIVE
    drain(bus)
    assert pr.stop() == 0


def test_live_undervoltage_clear_refused_while_battery_low(spawn, bus, tmp_path):
    spawn([SIM, "--channel", CHANNEL, "--nvm", tmp_path / "nvm.bin", "--fault", "battery-sag@0.5:8.0"],
          "ddrive-sim")
    live = Live(bus)
    assert live.pump(120, until=lambda h: h["faults"] == UNDERVOLTAGE)
    send(bus, "CLEAR_FAULTS")
    param(bus, "READ", "firmware_version")  # answered after CLEAR_FAULTS was handled
    hb = live.pump(30, until=lambda h: True)  # the next heartbeat
    assert hb["faults"] == UNDERVOLTAGE and hb["state"] == FAULT


def test_live_can_rx_drop_loses_requests_in_proportion(spawn, bus, tmp_path):
    spawn([SIM, "--channel", CHANNEL, "--nvm", tmp_path / "nvm.bin", "--fault", "can-rx-drop@0:50"],
          "ddrive-sim")
    Live(bus).pump(120, until=lambda h: True)
    # n READs, one per odometry period (the robot's 20 ms: no queue overflows); then a
    # sentinel READ of another parameter, repeated until it is answered: the firmware
    # answers in order, so every answer to the n has come by then. No timeout decides.
    sentinel = "firmware_version"
    names = [name for name in PARAM_INDEX if name != sentinel]
    answered = 0
    sentinel_answered = False
    deadline = time.monotonic() + 300

    def one_period() -> None:
        nonlocal answered, sentinel_answered
        while True:
            assert time.monotonic() < deadline, "no ODOM_TWIST for minutes"
            m = bus.recv(timeout=1.0)
            d = decode(m) if m is not None else None
            if d and d[0] == "PARAM_RESPONSE" and d[1]["op"] == PARAM_OPS["READ"]:
                if d[1]["index"] == param_index(sentinel):
                    sentinel_answered = True
                else:
                    answered += 1
            if d and d[0] == "ODOM_TWIST":
                return

    drain(bus)
    n = 80
    for k in range(n):
        param_request(bus, "READ", names[k % len(names)])
        one_period()
    for _ in range(1000):  # each try is answered with p = 0.5
        if sentinel_answered:
            break
        param_request(bus, "READ", sentinel)
        one_period()
    assert sentinel_answered
    print(f"\ncan-rx-drop 50 % live: {answered}/{n} PARAM_REQUESTs answered")
    assert abs(answered - n / 2) <= 4 * math.sqrt(n * 0.25)
