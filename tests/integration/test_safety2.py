"""Safety round 2 over vcan0 (docs/protocol.md "End-to-end protection", "Clearing a
fault", "Bus-off"): a running ddrive-sim with --truth, driven frame by frame.

- e2e_mode CHECK: a flood of bad-CRC frames never moves the robot (SIM_TRUTH), raises
  E2E_ERROR and counts every frame in rx_errors; repeated counters and jumps beyond
  e2e_max_delta are rejected, the next counter in reach is obeyed.
- CLEAR_FAULTS with a persisting stall or dead encoder leaves the fault latched
  (CLEAR_REFUSED) and moves the robot at most 5 mm; with the cause gone it clears.
- can-bus-off: the motors are off in the step the controller went bus-off (--log, a
  row per step), then the controller recovers and the robot is driveable again.
"""
from __future__ import annotations

import csv
import math
import time
from typing import Any

import pytest
from conftest import BUILD, CHANNEL
from simbus import MSG, decode, msg_id, param, payload, send, send_raw, wait_for

SIM = BUILD / "ddrive-sim"

WARN = {str(v): k for k, v in MSG["HEARTBEAT"].get_signal_by_name("warnings").choices.items()}
E2E_ERROR, CAN_ERROR, CLEAR_REFUSED = WARN["E2E_ERROR"], WARN["CAN_ERROR"], WARN["CLEAR_REFUSED"]
STATE = {str(v): k for k, v in MSG["HEARTBEAT"].get_signal_by_name("state").choices.items()}
IDLE, ACTIVE, FAULT = STATE["IDLE"], STATE["ACTIVE"], STATE["FAULT"]
ENCODER_LEFT = 8
CHECK = 1  # e2e_mode CHECK (the DBC's value table)
MOVE_MAX_M = 0.005  # the pulse test's bound on the robot's travel


class Watch:
    """Heartbeats and SIM_TRUTH of a running simulator; optionally streams a command."""

    def __init__(self, bus):
        self.bus = bus
        self.hb: dict[str, Any] | None = None
        self.truth: list[tuple[float, float]] = []  # (x, y) m, every SIM_TRUTH seen

    def pump(self, seconds: float, until=None, cmd: tuple[str, dict[str, float]] | None = None,
             period: float = 0.02) -> dict | None:
        """Run for up to `seconds` (sending cmd every `period`); the first heartbeat that
        satisfies until, else None (until None: run the whole time)."""
        end = time.monotonic() + seconds
        next_cmd = 0.0
        while time.monotonic() < end:
            now = time.monotonic()
            if cmd is not None and now >= next_cmd:
                send(self.bus, cmd[0], **cmd[1])
                next_cmd = now + period
            m = self.bus.recv(timeout=0.005)
            d = decode(m) if m is not None else None
            if d is None:
                continue
            if d[0] == "SIM_TRUTH":
                self.truth.append((d[1]["x"], d[1]["y"]))
            elif d[0] == "HEARTBEAT":
                self.hb = d[1]
                if until is not None and until(d[1]):
                    return d[1]
        return None

    def heartbeats(self, n: int) -> dict:
        """Wait for n more heartbeats (n x 100 ms of simulated time); the last."""
        for k in range(n):
            assert self.pump(30, until=lambda h: True), f"heartbeat {k + 1} of {n} within 30 s"
        assert self.hb is not None
        return self.hb

    def moved_since(self, k: int) -> float:
        """Largest distance (m) of the SIM_TRUTH poses from index k on from pose k."""
        x0, y0 = self.truth[k]
        return max(math.hypot(x - x0, y - y0) for x, y in self.truth[k:])


def enable_checked(bus, watch: Watch) -> None:
    assert param(bus, "WRITE", "e2e_mode", CHECK)["status"] == "OK"
    send(bus, "SET_STATE", request=1)
    assert watch.pump(30, until=lambda h: h["state"] == ACTIVE), "ACTIVE within 30 s"


def rx_errors_reach(watch: Watch, n: int, what: str) -> dict:
    hb = watch.pump(30, until=lambda h: h["rx_errors"] >= n)
    assert hb is not None, f"rx_errors {n} ({what}) within 30 s; last {watch.hb}"
    assert hb["rx_errors"] == n, f"{what}: rx_errors {hb['rx_errors']}, not {n}"
    return hb


# ---------------------------------------------------------------- E2E

def test_e2e_check_bad_crc_flood_never_moves_robot(sim, bus):
    sim()
    w = Watch(bus)
    enable_checked(bus, w)
    hb0 = w.heartbeats(1)
    k0 = len(w.truth) - 1
    assert k0 >= 0, "SIM_TRUTH before the flood"
    fid = msg_id("CMD_VELOCITY")
    flood = 400
    for k in range(flood):
        good = payload("CMD_VELOCITY", linear=0.5, angular=1.0)
        bit = k % 48  # every single-bit error of bytes 0..5, in turn (CRC byte included)
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        send_raw(bus, fid, bytes(bad))
        if k % 4 == 3:
            w.pump(0.004)  # paced below the receive queue's rate: every frame is judged
    hb = rx_errors_reach(w, hb0["rx_errors"] + flood, "every bad frame rejected")
    assert hb["warnings"] & E2E_ERROR and hb["state"] == ACTIVE
    w.heartbeats(2)
    moved = w.moved_since(k0)
    print(f"\nE2E flood: {flood} bad frames, rx_errors +{hb['rx_errors'] - hb0['rx_errors']}, "
          f"robot moved {moved * 1e3:.3f} mm (SIM_TRUTH, {len(w.truth) - k0} poses)")
    assert moved < 1e-4
    # a good frame clears E2E_ERROR and is obeyed: the robot drives
    k1 = len(w.truth) - 1
    assert w.pump(30, until=lambda h: not h["warnings"] & E2E_ERROR,
                  cmd=("CMD_VELOCITY", {"linear": 0.3, "angular": 0.0})), "E2E_ERROR drops on a good frame"
    w.pump(0.5, cmd=("CMD_VELOCITY", {"linear": 0.3, "angular": 0.0}))
    assert w.hb["rx_errors"] == hb["rx_errors"]
    assert w.moved_since(k1) > 0.02, "the good frames drive the robot"


def test_e2e_check_rejects_repeated_counters_and_jumps(sim, bus):
    sim()
    w = Watch(bus)
    enable_checked(bus, w)
    n = w.heartbeats(1)["rx_errors"]
    cmd = {"linear": 0.0, "angular": 0.0}
    send(bus, "CMD_VELOCITY", e2e_counter=5, **cmd)      # first frame: any counter passes
    for _ in range(10):
        send(bus, "CMD_VELOCITY", e2e_counter=5, **cmd)  # repeated: a stuck sender
    n = rx_errors_reach(w, n + 10, "10 repeated counters")["rx_errors"]
    send(bus, "CMD_VELOCITY", e2e_counter=6, **cmd)      # +1: passes, E2E_ERROR drops
    assert w.pump(30, until=lambda h: not h["warnings"] & E2E_ERROR), "E2E_ERROR drops on counter 6"
    send(bus, "CMD_VELOCITY", e2e_counter=9, **cmd)      # +3 > e2e_max_delta 2: rejected
    hb = rx_errors_reach(w, n + 1, "a jump of 3")
    assert hb["warnings"] & E2E_ERROR
    # the jump is the new reference; 2 in-window frames resynchronise (AUTOSAR SyncCounter):
    send(bus, "CMD_VELOCITY", e2e_counter=10, **cmd)     # +1: in window, not yet obeyed
    send(bus, "CMD_VELOCITY", e2e_counter=12, **cmd)     # +2: the sequence stands, passes
    send(bus, "CMD_VELOCITY", e2e_counter=12, **cmd)     # repeated: rejected
    rx_errors_reach(w, n + 3, "10 resynchronises, 12 passes, 12 again rejected")
    # protection parameters are IDLE-only; DISABLE is safe-direction (any counter)
    assert param(bus, "WRITE", "e2e_mode", 0)["status"] == "NOT_IN_THIS_STATE"
    send(bus, "SET_STATE", request=0, e2e_counter=12)
    assert w.pump(30, until=lambda h: h["state"] == IDLE), "IDLE within 30 s"
    n = w.heartbeats(1)["rx_errors"]
    # OFF (the default, cansend's way): the same repeated frame is obeyed every time
    assert param(bus, "WRITE", "e2e_mode", 0)["status"] == "OK"
    send(bus, "SET_STATE", request=1)
    assert w.pump(30, until=lambda h: h["state"] == ACTIVE), "ACTIVE within 30 s"
    for _ in range(5):
        send(bus, "CMD_VELOCITY", e2e_counter=12, e2e_crc=0, **cmd)
    param(bus, "READ", "firmware_version")  # answered after the frames before it were handled
    assert w.heartbeats(2)["rx_errors"] == n


# ---------------------------------------------------------------- clearing with proof

def latch(w: Watch, bus, t_fault: float) -> dict:
    """Enable, drive until the ENCODER_LEFT fault latches, then let the robot come to rest
    (20 heartbeats: 2 s, ten times the wheels' time constant)."""
    send(bus, "SET_STATE", request=1)
    drive = ("CMD_WHEELS", {"left": 5.0, "right": 5.0})
    assert w.pump(30, until=lambda h: h["state"] == ACTIVE, cmd=drive), "ACTIVE within 30 s"
    hb = w.pump(60, until=lambda h: h["faults"] != 0, cmd=drive)
    assert hb is not None and hb["faults"] == ENCODER_LEFT and hb["state"] == FAULT, hb
    return w.heartbeats(20)


@pytest.mark.parametrize("kind", ["wheel-stall-left", "encoder-dead-left"])
def test_clear_faults_with_cause_present_keeps_fault_robot_moves_under_5mm(sim, bus, kind):
    sim("--fault", f"{kind}@1.0")
    w = Watch(bus)
    latch(w, bus, 1.0)
    k0 = len(w.truth) - 1
    send(bus, "CLEAR_FAULTS")
    hb = w.pump(30, until=lambda h: h["warnings"] & CLEAR_REFUSED)
    assert hb is not None, "CLEAR_REFUSED within 30 s"
    assert hb["faults"] == ENCODER_LEFT and hb["state"] == FAULT
    w.heartbeats(5)  # the pulse and its brake are over: the robot is at rest again
    moved = w.moved_since(k0)
    print(f"\n{kind}: CLEAR_FAULTS refused, robot moved {moved * 1e3:.2f} mm (SIM_TRUTH)")
    assert moved <= MOVE_MAX_M
    send(bus, "SET_STATE", request=1)  # refused: still FAULT
    hb = w.heartbeats(3)
    assert hb["faults"] == ENCODER_LEFT and hb["state"] == FAULT and hb["warnings"] & CLEAR_REFUSED


@pytest.mark.parametrize("kind", ["wheel-stall-left", "encoder-dead-left"])
def test_clear_faults_after_cause_gone_clears_and_drives(sim, bus, kind):
    sim("--fault", f"{kind}@1.0+1.5")
    w = Watch(bus)
    hb = latch(w, bus, 1.0)
    # heartbeat n goes out at simulated n x 100 ms (mod 256): wait past the end of the cause
    if hb["counter"] < 30:
        assert w.pump(60, until=lambda h: h["counter"] >= 30), "simulated 3 s"
    k0 = len(w.truth) - 1
    send(bus, "CLEAR_FAULTS")
    hb = w.pump(30, until=lambda h: h["faults"] == 0)
    assert hb is not None and hb["state"] == IDLE and not hb["warnings"] & CLEAR_REFUSED
    w.heartbeats(3)
    moved = w.moved_since(k0)
    print(f"\n{kind} gone: CLEAR_FAULTS cleared it, robot moved {moved * 1e3:.2f} mm (SIM_TRUTH)")
    assert moved <= MOVE_MAX_M
    send(bus, "SET_STATE", request=1)
    drive = ("CMD_WHEELS", {"left": 5.0, "right": 5.0})
    assert w.pump(30, until=lambda h: h["state"] == ACTIVE, cmd=drive)
    k1 = len(w.truth) - 1
    w.pump(1.0, cmd=drive)
    assert w.hb["faults"] == 0 and w.hb["state"] == ACTIVE
    assert w.moved_since(k1) > 0.05


# ---------------------------------------------------------------- bus-off

def test_bus_off_stops_motors_in_the_same_step_then_recovers_and_drives(spawn, bus, tmp_path):
    t_off, dur = 4.0, 0.5  # simulated s
    log, txlog = tmp_path / "run.csv", tmp_path / "tx.log"
    pr = spawn([SIM, "--channel", CHANNEL, "--truth", "--nvm", tmp_path / "nvm.bin", "--log", log, "--tx-log", txlog,
                "--fault", f"can-bus-off@{t_off}+{dur}"], "ddrive-sim")
    wait_for(bus, "HEARTBEAT", timeout=120)
    assert param(bus, "WRITE", "odom_period", 1)["status"] == "OK"  # a --log row per step
    w = Watch(bus)
    drive = ("CMD_WHEELS", {"left": 5.0, "right": 5.0})
    send(bus, "SET_STATE", request=1)
    assert w.pump(30, until=lambda h: h["state"] == ACTIVE, cmd=drive), "ACTIVE within 30 s"
    assert w.hb["counter"] * 0.1 < t_off - 1.0, "driving well before the bus-off (slow start?)"
    # drive through the bus-off until a heartbeat after it (IDLE); which heartbeats went out
    # and what they said is checked on the --tx-log below (this bus may drop frames under load)
    hb = w.pump(60, until=lambda h: h["counter"] * 0.1 > t_off, cmd=drive)
    assert hb is not None, "a heartbeat after the bus-off within 60 s"
    assert hb["state"] == IDLE, hb
    # driveable again
    send(bus, "SET_STATE", request=1)
    assert w.pump(30, until=lambda h: h["state"] == ACTIVE, cmd=drive), "ACTIVE again"
    k1 = len(w.truth) - 1
    w.pump(1.0, cmd=drive)
    assert w.hb["state"] == ACTIVE and w.moved_since(k1) > 0.05
    assert pr.stop() == 0
    with open(log) as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    before = [r for r in rows if t_off - 0.1 <= r["t"] < t_off - 1e-9]
    at = next(r for r in rows if r["t"] >= t_off - 1e-9)
    off = [r for r in rows if t_off - 1e-9 <= r["t"] < t_off + dur]
    assert before and all(r["state"] == ACTIVE and r["left_voltage"] != 0 for r in before)
    print(f"\nbus-off at {at['t']:.3f} s: state {int(at['state'])}, voltages "
          f"{at['left_voltage']:.2f} / {at['right_voltage']:.2f} V in that step")
    assert at["state"] == IDLE and at["left_voltage"] == 0 and at["right_voltage"] == 0
    assert all(r["left_voltage"] == 0 and r["right_voltage"] == 0 and r["state"] == IDLE for r in off)
    assert all(int(r["warnings"]) & CAN_ERROR for r in off)
    # every frame the bus-off controller refused is counted (telemetry: 1 ms odometry group)
    after = next(r for r in rows if r["t"] >= t_off + dur + 0.1)
    dropped = after["tx_dropped"] - before[-1]["tx_dropped"]
    print(f"frames refused while bus-off: {dropped:.0f}")
    assert dropped >= dur * 1000
    # heartbeats (simulated time stamps): none while bus-off; the first after it IDLE with
    # CAN_ERROR, the next without it
    beats = []
    for ln in txlog.read_text().splitlines():
        ts, _, fr = ln.split()
        fid, data = fr.split("#")
        if int(fid, 16) == msg_id("HEARTBEAT"):
            beats.append((float(ts[1:-1]), MSG["HEARTBEAT"].decode(bytes.fromhex(data), decode_choices=False)))
    assert not [t for t, _ in beats if t_off - 1e-9 <= t <= t_off + dur]
    after_off = [(t, b) for t, b in beats if t > t_off + dur]
    (t1, b1), (_t2, b2) = after_off[:2]
    print(f"first heartbeat after the bus-off at {t1:.3f} s: state {b1['state']}, warnings {b1['warnings']}")
    assert b1["state"] == IDLE and b1["warnings"] & CAN_ERROR
    assert not b2["warnings"] & CAN_ERROR, "CAN_ERROR drops once a heartbeat went out"
