"""ESTOP through a receive FIFO of its own (docs/protocol.md, "ESTOP never waits"):
obeyed within the control step it reaches the firmware, even under a flood that overruns
the ordinary receive path, and on the new node id after SAVE and restart.

"Reaching the firmware" is what ddrive-sim's --estop-log records: the simulated time of
the step whose ESTOP interrupt got the frame. --log with odom_period 1 ms has one row per
step, written after that step's firmware run, so the row of the same time shows whether
the step obeyed it."""
from __future__ import annotations

import csv
import random
import shutil
import signal
import struct
import subprocess
import time
from pathlib import Path

import can
import pytest
from conftest import BUILD, CHANNEL
from simbus import decode, msg_id, param, send, send_raw, wait_for

SIM = BUILD / "ddrive-sim"
IDLE, ACTIVE, FAULT, ESTOP = 1, 2, 3, 4
ESTOPS = 20


def tx_packets(ifname: str) -> int:
    return int(Path(f"/sys/class/net/{ifname}/statistics/tx_packets").read_text())


def heartbeat(watch: can.BusABC, timeout: float, node: int = 1) -> dict | None:
    """The next heartbeat of node on a bus that only receives heartbeats, or None."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        m = watch.recv(timeout=left)
        d = decode(m, node) if m is not None else None
        if d and d[0] == "HEARTBEAT":
            return d[1]
    return None


def until_state(bus: can.BusABC, watch: can.BusABC, state: int, timeout: float, what: str,
                node: int = 1) -> None:
    """Repeat CLEAR_FAULTS / ENABLE (a flood may drop any one of them) until the heartbeat
    shows state; fail naming what was waited for."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        hb = heartbeat(watch, 1.0, node)
        if hb is None:
            continue
        if hb["state"] == state:
            return
        if hb["state"] in (FAULT, ESTOP):
            send(bus, "CLEAR_FAULTS", node)
        elif hb["state"] == IDLE and state == ACTIVE:
            send(bus, "SET_STATE", node, request=1)
    pytest.fail(f"no heartbeat with state {state} within {timeout} s: {what}")


def read_candump(path: Path) -> list[tuple[float, int]]:
    out = []
    for line in path.read_text().splitlines():
        t, _, frame = line.split()
        out.append((float(t.strip("()")), int(frame.split("#")[0], 16)))
    return out


def heartbeat_watch(node: int = 1) -> can.BusABC:
    # kernel filter: the flood never queues on this socket
    return can.Bus(interface="socketcan", channel=CHANNEL,
                   can_filters=[{"can_id": msg_id("HEARTBEAT", node), "can_mask": 0x7FF}])


@pytest.mark.skipif(shutil.which("cangen") is None, reason="can-utils not installed")
def test_estop_under_flood_obeyed_in_the_step_it_reaches_the_firmware(spawn, bus, tmp_path):
    log, elog = tmp_path / "run.csv", tmp_path / "estop.log"
    sim = spawn([SIM, "--channel", CHANNEL, "--nvm", tmp_path / "nvm.bin", "--log", log,
                 "--estop-log", elog], "ddrive-sim")
    wait_for(bus, "HEARTBEAT", timeout=10)
    assert param(bus, "WRITE", "odom_period", 1, timeout=5)["status"] == "OK"  # a --log row per step
    watch = heartbeat_watch()
    rng = random.Random(20250611)
    flood = None
    ids = []
    try:
        n0 = tx_packets(CHANNEL)
        # node 1's CMD_VELOCITY id with random payloads (random velocities, clamped by
        # the firmware) as fast as the socket takes them: issue 11's reproduction
        flood = subprocess.Popen(["nice", "-n", "19", "cangen", CHANNEL, "-g", "0", "-I",
                                  f"{msg_id('CMD_VELOCITY'):03X}", "-L", "6"])
        for k in range(ESTOPS):
            until_state(bus, watch, ACTIVE, 60, f"re-enable before ESTOP {k + 1}")
            time.sleep(rng.uniform(0.0, 0.4))  # a random moment of the flood, not a criterion
            ids.append(0x000 if k % 2 == 0 else msg_id("ESTOP"))  # broadcast and node 1's
            send_raw(bus, ids[-1], b"")
            deadline = time.monotonic() + 30
            while (hb := heartbeat(watch, 1.0)) is None or hb["state"] != ESTOP:
                assert time.monotonic() < deadline, f"ESTOP {k + 1} of {ESTOPS} not obeyed within 30 s"
        sent = tx_packets(CHANNEL) - n0
    finally:
        if flood is not None:
            flood.send_signal(signal.SIGINT)
            flood.wait(10)
        watch.shutdown()
    assert sim.stop() == 0
    delivered = read_candump(elog)
    assert [i for _, i in delivered] == ids, "each ESTOP reached the firmware once, none lost"
    rows = {round(float(r["t"]) * 1000): r for r in csv.DictReader(log.open())}
    for k, (t, _) in enumerate(delivered):
        step = round(t * 1000)
        now, before = rows[step], rows[step - 1]
        assert int(before["state"]) != ESTOP and int(now["state"]) == ESTOP, f"ESTOP {k + 1} at {t}"
        volts = [float(now[c]) for c in ("cmd_left_voltage", "cmd_right_voltage", "left_voltage",
                                         "right_voltage")]
        assert volts == [0.0] * 4, f"ESTOP {k + 1} at {t}: motors not off in that step"
    driving = sum(1 for t, _ in delivered if float(rows[round(t * 1000) - 1]["cmd_left_voltage"]) != 0)
    print(f"\nESTOP under a -g 0 flood ({sent} frames on {CHANNEL}): {len(delivered)}/{ESTOPS} "
          f"obeyed in the step they reached the firmware ({driving} while the motors were driven)")
    assert sent > 20000, "the flood did not flood"


def test_estop_on_the_new_node_id_after_save_and_restart(spawn, bus, tmp_path):
    nvm = tmp_path / "nvm.bin"
    first = spawn([SIM, "--channel", CHANNEL, "--nvm", nvm], "ddrive-sim 1")
    wait_for(bus, "HEARTBEAT", timeout=10)
    assert param(bus, "WRITE", "node_id", 3)["status"] == "OK"
    assert param(bus, "SAVE", "node_id")["status"] == "OK"
    assert first.stop() == 0
    spawn([SIM, "--channel", CHANNEL, "--nvm", nvm], "ddrive-sim 3")
    watch = heartbeat_watch(node=3)
    try:
        until_state(bus, watch, ACTIVE, 20, "node 3 enabled", node=3)
        send_raw(bus, msg_id("ESTOP", 1), b"")  # the old node's ESTOP: not this robot's
        # the second heartbeat after it is sent >= 100 ms after the step that got it
        assert heartbeat(watch, 5, node=3) is not None
        assert heartbeat(watch, 5, node=3)["state"] == ACTIVE
        send_raw(bus, msg_id("ESTOP", 3), b"")
        deadline = time.monotonic() + 10
        while (hb := heartbeat(watch, 1.0, node=3)) is None or hb["state"] != ESTOP:
            assert time.monotonic() < deadline, "node 3's ESTOP (0x060) not obeyed within 10 s"
    finally:
        watch.shutdown()


def _lockstep_state_after(spawn, bus, frames: list[str]) -> int:
    """Under --lockstep, ESTOP the robot, then send frames (by name) between two grants,
    so they all reach one step; the state of the heartbeat after it."""
    pr = spawn([SIM, "--lockstep", "--channel", CHANNEL], "ddrive-sim")
    pr.wait_line("waiting for SIM_STEP", timeout=10)

    def run(steps: int) -> dict:
        send_raw(bus, 1 << 5 | 0x1D, struct.pack("<HB", steps, 0))
        hb = None
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            m = bus.recv(timeout=0.2)
            d = decode(m) if m is not None else None
            if d and d[0] == "HEARTBEAT":
                hb = d[1]
            if m is not None and m.arbitration_id == (1 << 5 | 0x1E):  # SIM_CLOCK: grant done
                assert hb is not None, "no heartbeat in the grant"
                return hb
        pytest.fail("no SIM_CLOCK within 10 s")

    run(10)
    send_raw(bus, msg_id("ESTOP"), b"")
    assert run(200)["state"] == ESTOP
    for name in frames:
        if name == "ESTOP":
            send_raw(bus, msg_id("ESTOP"), b"")
        else:
            send(bus, name)
    return run(200)["state"]


def test_lockstep_clear_faults_then_estop_in_one_step_stays_estopped(spawn, bus):
    """Issue 22 defect 10: frames reach the firmware in bus order; the ESTOP FIFO's
    priority covers only what arrived after the ESTOP."""
    assert _lockstep_state_after(spawn, bus, ["CLEAR_FAULTS", "ESTOP"]) == ESTOP


def test_lockstep_estop_then_clear_faults_in_one_step_ends_idle(spawn, bus):
    assert _lockstep_state_after(spawn, bus, ["ESTOP", "CLEAR_FAULTS"]) == IDLE


def test_live_clear_faults_then_estop_back_to_back_stays_estopped(spawn, bus, tmp_path):
    """The same live: CLEAR_FAULTS and ESTOP sent back to back (mostly in one step),
    10 times; the robot ends in ESTOP each time."""
    spawn([SIM, "--channel", CHANNEL, "--nvm", tmp_path / "nvm.bin"], "ddrive-sim")
    wait_for(bus, "HEARTBEAT", timeout=10)
    watch = heartbeat_watch()
    try:
        for k in range(10):
            send_raw(bus, msg_id("ESTOP"), b"")
            deadline = time.monotonic() + 10
            while (hb := heartbeat(watch, 1.0)) is None or hb["state"] != ESTOP:
                assert time.monotonic() < deadline, "ESTOP not obeyed within 10 s"
            send(bus, "CLEAR_FAULTS")
            send_raw(bus, msg_id("ESTOP"), b"")
            heartbeat(watch, 5.0)  # the first may have left before the pair was received
            hb = heartbeat(watch, 5.0)
            assert hb is not None and hb["state"] == ESTOP, f"round {k + 1}: {hb}"
    finally:
        watch.shutdown()
