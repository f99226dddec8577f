"""System tests of ddrive-sim on vcan0: firmware + plant + SocketCAN, seen through
python-can and cantools only (docs/protocol.md, docs/simulator.md)."""
from __future__ import annotations

import itertools
import math
import shutil
import signal
import subprocess
import time

import candump
import pytest
from conftest import BUILD, CHANNEL, ROOT
from simbus import DB, drain, msg_id, param, payload, send, send_raw, wait_for

SIM = BUILD / "ddrive-sim"


def enable(bus):
    send(bus, "SET_STATE", request=1)
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 2, fresh=True)


def drive(bus, seconds, linear=0.0, angular=0.0, rate=50):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        send(bus, "CMD_VELOCITY", linear=linear, angular=angular)
        time.sleep(1 / rate)
    drain(bus)


def test_heartbeat_period_and_counter(sim, bus):
    sim()
    beats = [wait_for(bus, "HEARTBEAT", fresh=(i == 0)) for i in range(11)]
    periods = [b["_t"] - a["_t"] for a, b in itertools.pairwise(beats)]
    assert abs(sum(periods) / len(periods) - 0.100) < 0.010
    counters = [b["counter"] for b in beats]
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(counters))
    assert beats[-1]["state"] == 1  # IDLE after boot


def at_rest(bus):
    """Command zero until a fresh ODOM_TWIST says the robot is at rest."""
    send(bus, "CMD_VELOCITY", linear=0.0, angular=0.0)
    wait_for(bus, "ODOM_TWIST", lambda s: abs(s["linear"]) < 0.002 and abs(s["angular"]) < 0.005,
             fresh=True)
    drain(bus)


def barrier(bus):
    """Return once the firmware has handled every frame sent before: it answers a parameter
    READ after the frames queued ahead of it."""
    param(bus, "READ", "firmware_version")


def test_velocity_command_reaches_odom_twist_within_2_percent(sim, bus):
    # a quarter of real time: the test answers each ODOM_TWIST with the next command,
    # and a starved host must not let the 250 ms watchdog fire (it did once in a loaded
    # guest); the firmware sees simulated time only, so the result is the same
    sim("--speed", "0.25")
    enable(bus)
    # counted in odometry periods (20 ms of the robot's time each), not the test's clock:
    # 2 s of commands, one per ODOM_TWIST, the last 0.5 s averaged
    twists = []
    for k in range(100):
        send(bus, "CMD_VELOCITY", linear=0.3, angular=0.5)
        t = wait_for(bus, "ODOM_TWIST", fresh=True)
        if k >= 75:
            twists.append(t)
    lin = sum(t["linear"] for t in twists) / len(twists)
    ang = sum(t["angular"] for t in twists) / len(twists)
    assert lin == pytest.approx(0.3, rel=0.02)
    assert ang == pytest.approx(0.5, rel=0.02)


def test_sim_truth_and_odom_pose_agree_after_a_drive(sim, bus):
    sim()
    enable(bus)
    drive(bus, 2.0, linear=0.4, angular=0.6)
    at_rest(bus)
    pose = wait_for(bus, "ODOM_POSE")
    truth = wait_for(bus, "SIM_TRUTH")
    moved = math.hypot(truth["x"], truth["y"])
    assert moved > 0.3
    assert math.hypot(pose["x"] - truth["x"], pose["y"] - truth["y"]) < 0.01
    assert abs(pose["theta"] - truth["theta"]) < 0.005


def test_watchdog_stops_robot_when_commands_cease(sim, bus):
    sim()
    enable(bus)
    drive(bus, 1.0, linear=0.5)
    stopped = wait_for(bus, "ODOM_TWIST", lambda s: abs(s["linear"]) < 0.002)
    hb = wait_for(bus, "HEARTBEAT")
    assert hb["warnings"] & 1  # CMD_TIMEOUT
    assert hb["state"] == 2   # still ACTIVE: STOP ramps to zero, it does not disable
    assert stopped


def test_broadcast_estop_zeroes_voltage_at_once(sim, bus):
    sim()
    enable(bus)
    drive(bus, 0.5, linear=0.5)
    send_raw(bus, 0x000, b"")
    hb = wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 4)
    ws = wait_for(bus, "WHEEL_STATE")
    assert ws["left_voltage"] == 0 and ws["right_voltage"] == 0
    send(bus, "CMD_VELOCITY", linear=0.5, angular=0.0)  # ignored in ESTOP
    barrier(bus)  # the command has been handled: what follows shows its (lack of) effect
    for _ in range(5):
        ws = wait_for(bus, "WHEEL_STATE")
        assert ws["left_voltage"] == 0 and ws["right_voltage"] == 0
    send(bus, "CLEAR_FAULTS")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 1)
    assert hb


def test_wrong_dlc_and_unknown_frames_count_rx_errors_and_change_nothing(sim, bus):
    sim()
    before = wait_for(bus, "HEARTBEAT", fresh=True)["rx_errors"]
    send_raw(bus, msg_id("SET_STATE"), b"\x01\x00")          # DLC 2, not 3
    send_raw(bus, msg_id("CMD_VELOCITY"), b"\x2c\x01")        # DLC 2, not 6
    send_raw(bus, (1 << 5) | 0x06, b"\x00")                   # msg 0x06: unknown
    send_raw(bus, (1 << 5) | 0x01, bytes(6))                  # HEARTBEAT is robot->host
    send_raw(bus, (2 << 5) | 0x02, b"\x01")                   # another node: ignored
    barrier(bus)  # all five handled; the next heartbeat counts them
    hb = wait_for(bus, "HEARTBEAT")
    assert (hb["rx_errors"] - before) % 65536 == 4
    assert hb["state"] == 1  # the bad SET_STATE did not enable


def test_every_parameter_reads_writes_rejects_saves_and_survives_restart(sim, bus, spawn, tmp_path):
    nvm = tmp_path / "params.bin"
    pr = sim(nvm=nvm)
    index = DB.get_message_by_name("PARAM_REQUEST").get_signal_by_name("index").choices
    names = [str(v) for _, v in sorted(index.items())]
    declared = [s for s in DB.get_message_by_name("PARAM_RESPONSE").signals
                if s.name.startswith("value_") and s.name != "value_unknown"]
    assert len(names) == len(declared)  # every declared parameter has an index name
    new = {}
    for name in names:
        sig = DB.get_message_by_name("PARAM_REQUEST").get_signal_by_name(f"value_{name}")
        r = param(bus, "READ", name)
        assert r["status"] == "OK", name
        if name == "firmware_version":
            assert param(bus, "WRITE", name, r["value"])["status"] == "READ_ONLY"
            continue
        over = sig.maximum + (sig.scale if sig.scale else 1) * 10
        rej = param(bus, "WRITE", name, over)
        assert rej["status"] == "OUT_OF_RANGE", name
        assert rej["value"] == pytest.approx(r["value"]), name
        lo, hi = sig.minimum, sig.maximum
        # a quarter into the range; discrete ones and the undervoltage trip (kept below
        # the 12 V battery, or the robot faults and refuses the IDLE-only writes) by hand
        special = {"node_id": 2, "timeout_action": 1, "e2e_mode": 0, "undervoltage_trip": 6.0}
        target = special.get(name, lo + (hi - lo) * 0.25)
        target = round(target / sig.scale) * sig.scale
        w = param(bus, "WRITE", name, target)
        assert w["status"] == "OK", name
        assert w["value"] == pytest.approx(target, abs=sig.scale), name
        new[name] = w["value"]
    assert param(bus, "SAVE", "node_id")["status"] == "OK"
    pr.stop()
    # after SAVE and restart the new node id is in force: talk to node 2
    spawn([SIM, "--channel", CHANNEL, "--nvm", nvm], "ddrive-sim 2")
    hb = wait_for(bus, "HEARTBEAT", node=2, timeout=120)
    assert not hb["warnings"] & 2  # not NVM_DEFAULTS
    for name, v in new.items():
        assert param(bus, "READ", name, node=2)["value"] == pytest.approx(v), name


def test_parameter_write_in_wrong_state_is_refused(sim, bus):
    sim()
    enable(bus)
    r = param(bus, "WRITE", "wheel_radius", 0.06)
    assert r["status"] == "NOT_IN_THIS_STATE"
    assert r["value"] == pytest.approx(0.05)


@pytest.mark.skipif(shutil.which("candump") is None, reason="can-utils not installed")
def test_candump_log_of_a_session_decodes_completely(sim, bus, tmp_path, spawn):
    sim()
    log = tmp_path / "session.log"
    with open(log, "w") as f:
        dump = subprocess.Popen(["candump", "-L", CHANNEL], stdout=f)
        try:
            # candump is up once it logs the telemetry that never stops (in 4 KiB blocks)
            deadline = time.monotonic() + 120
            while log.stat().st_size == 0:
                assert dump.poll() is None, "candump exited"
                assert time.monotonic() < deadline, "candump logged nothing within 120 s"
                time.sleep(0.05)
            enable(bus)
            drive(bus, 1.0, linear=0.2, angular=0.3)
            param(bus, "READ", "speed_kp")
        finally:
            dump.send_signal(signal.SIGINT)
            dump.wait(5)
    lines = log.read_text().splitlines()
    assert len(lines) > 100
    out = subprocess.run([str(ROOT / ".venv" / "bin" / "cantools"), "decode", "--single-line",
                          str(ROOT / "proto" / "ddrive.dbc")], input="\n".join(lines) + "\n",
                         capture_output=True, text=True, check=True).stdout.splitlines()
    assert len(out) == len(lines)
    undecoded = [line for line in out if "::" not in line and "(" not in line.split(")", 1)[-1]]
    unknown = [line for line in out if "Unknown frame id" in line or "undecoded" in line.lower()]
    assert not unknown, unknown[:5]
    assert not undecoded, undecoded[:5]


def test_replay_at_speed_0_is_deterministic(tmp_path):
    # a recorded session: enable, drive with changing commands, a parameter write
    t0 = 1700000000.0
    lines = [candump.line(t0, msg_id("SET_STATE"), payload("SET_STATE", request=1))]
    for k in range(150):
        t = t0 + 0.05 + k * 0.02
        data = payload("CMD_VELOCITY", linear=0.4 * math.sin(k / 30), angular=0.8 * math.cos(k / 20))
        lines.append(candump.line(t, msg_id("CMD_VELOCITY"), data))
    log = tmp_path / "session.log"
    log.write_text("\n".join(lines) + "\n")
    outs = []
    for run in range(2):
        out = tmp_path / f"run{run}.csv"
        subprocess.run([SIM, "--replay", log, "--speed", "0", "--duration", "4", "--log", out],
                       check=True, timeout=60)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    rows = outs[0].decode().splitlines()
    assert len(rows) == 1 + 200  # header + one row per 20 ms odometry period over 4 s
    assert float(rows[-1].split(",")[1]) != 0.0  # it moved
