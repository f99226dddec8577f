"""The ddrive CLI against the real ddrive-sim on vcan0: every command once, the square
against SIM_TRUTH, record + plot, and a killed `ddrive drive` stopped by the watchdog."""
from __future__ import annotations

import json
import math
import signal
import subprocess
import time

import can
import pytest
from conftest import CHANNEL, ROOT
from simbus import drain, wait_for

DDRIVE = str(ROOT / ".venv" / "bin" / "ddrive")

#: A generous bound for one event on a loaded 2-core host: a `ddrive` call alone takes
#: 1.8-7 s of wall time inside the guest, most of it Python start-up.
SLOW = 120.0


def ddrive(*args: str, timeout: float = SLOW, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run([DDRIVE, "-c", CHANNEL, *args], capture_output=True, text=True, check=False,
                       timeout=timeout, cwd=ROOT)
    if check and r.returncode != 0:
        pytest.fail(f"ddrive {' '.join(args)} exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    return r


def test_state_commands_and_status(sim, bus):
    sim()
    out = ddrive("status").stdout
    assert "IDLE" in out
    ddrive("enable")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 2, fresh=True, timeout=SLOW)
    ddrive("disable")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 1, fresh=True, timeout=SLOW)
    ddrive("estop")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 4, fresh=True, timeout=SLOW)
    r = ddrive("enable", check=False)           # not from ESTOP: says why, exits non-zero
    assert r.returncode != 0 and r.stderr.startswith("error:") and "Traceback" not in r.stderr
    ddrive("clear")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 1, fresh=True, timeout=SLOW)


def test_drive_and_wheels_move_the_robot_and_stop(sim, bus):
    sim()
    ddrive("enable")
    out = ddrive("drive", "0.3", "0.5", "--duration", "1.5").stdout
    assert "x" in out.lower()  # prints the final pose
    pose = wait_for(bus, "ODOM_POSE", fresh=True, timeout=SLOW)
    assert math.hypot(pose["x"], pose["y"]) > 0.2
    ddrive("wheels", "4", "-4", "--duration", "1.0")
    # and comes to rest after the stream (a zero command on exit)
    wait_for(bus, "ODOM_TWIST", lambda s: abs(s["linear"]) < 0.01 and abs(s["angular"]) < 0.05,
             timeout=SLOW)


def test_param_commands(sim, bus):
    sim()
    listing = ddrive("param", "list").stdout
    for name in ("node_id", "speed_kp", "cmd_timeout", "firmware_version"):
        assert name in listing
    assert "0.25" in ddrive("param", "get", "cmd_timeout").stdout
    ddrive("param", "set", "cmd_timeout", "0.5")
    assert "0.5" in ddrive("param", "get", "cmd_timeout").stdout
    r = ddrive("param", "set", "cmd_timeout", "999", check=False)
    assert r.returncode != 0 and "out of range" in r.stderr.lower() and "0.5" in r.stderr
    ddrive("param", "save")
    ddrive("param", "defaults")
    assert "0.25" in ddrive("param", "get", "cmd_timeout").stdout
    r = ddrive("param", "get", "no_such_param", check=False)
    assert r.returncode != 0 and r.stderr.startswith("error:")


def test_square_closes_within_spec_against_sim_truth(sim, bus, tmp_path):
    sim()
    ddrive("enable")
    result = tmp_path / "square.json"
    ddrive("square", "1", "--speed", "0.5", "--json", str(result), timeout=120)
    r = json.loads(result.read_text())
    # SPEC section 6: odometry within 10 mm and 0.1 degree of the plant
    assert r["odom_vs_truth_mm"] <= 10.0
    assert r["odom_vs_truth_deg"] <= 0.1
    # and the square closed on odometry feedback
    assert r["odom_closing_mm"] < 30.0


@pytest.mark.parametrize("ext", [".log", ".blf"])
def test_record_then_plot(sim, bus, tmp_path, spawn, ext):
    sim()
    rec = tmp_path / f"session{ext}"
    recorder = spawn([DDRIVE, "-c", CHANNEL, "record", str(rec), "--duration", "600"],
                     "ddrive record")
    # the recorder is up once its file holds the heartbeats it sees (telemetry never stops)
    deadline = time.monotonic() + SLOW
    while not (rec.exists() and rec.stat().st_size > 0):
        assert recorder.p.poll() is None, "ddrive record exited before recording"
        assert time.monotonic() < deadline, f"{rec} still empty after {SLOW} s of ddrive record"
        time.sleep(0.05)
    ddrive("enable")
    ddrive("drive", "0.3", "0.8", "--duration", "1.0")
    assert recorder.stop(signal.SIGTERM, timeout=SLOW) == 0
    frames = list(can.LogReader(str(rec)))
    assert len(frames) > 200
    png = tmp_path / "plot.png"
    ddrive("plot", str(rec), "-o", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 20000


def test_monitor_runs_and_refreshes(sim):
    sim()
    r = ddrive("monitor", "--duration", "1.0")
    assert "HEARTBEAT" in r.stdout or "heartbeat" in r.stdout.lower()


def test_killed_drive_leaves_robot_stopped_by_watchdog(sim, bus, spawn):
    """The exact timing of the watchdog is test_reliability's (simulated time); here: a real
    `ddrive drive` killed while driving leaves the robot to the firmware's watchdog."""
    sim()
    ddrive("enable")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 2, fresh=True, timeout=SLOW)
    drv = spawn([DDRIVE, "-c", CHANNEL, "drive", "0.5", "0.0", "--duration", "600"], "ddrive drive")
    # the events this needs, in order: its first command on the bus (start-up takes seconds
    # here), then the motion it commands
    wait_for(bus, "CMD_VELOCITY", fresh=True, timeout=SLOW)
    wait_for(bus, "ODOM_TWIST", lambda s: s["linear"] > 0.3, timeout=SLOW)
    assert drv.p.poll() is None, "ddrive drive ended on its own"
    drv.p.send_signal(signal.SIGKILL)
    drv.p.wait(SLOW)
    # no zero command from the dead process: the watchdog (cmd_timeout 0.25 s) flags
    # CMD_TIMEOUT and ramps the robot to rest, still ACTIVE
    wait_for(bus, "ODOM_TWIST", lambda s: abs(s["linear"]) < 0.005, timeout=SLOW)
    hb = wait_for(bus, "HEARTBEAT", timeout=SLOW)
    assert hb["warnings"] & 1, "CMD_TIMEOUT"
    assert hb["state"] == 2
    drain(bus)


@pytest.mark.parametrize(("channel", "says"), [
    ("nosuchcan0", f"the CAN interfaces here are {CHANNEL}: is -c nosuchcan0 a typo?"),
    ("vcan7", "bring it up with `sudo ip link add dev vcan7 type vcan"),
])
def test_no_interface_gives_one_line_error_telling_a_typo_from_a_missing_vcan(channel, says):
    r = subprocess.run([DDRIVE, "-c", channel, "status"], capture_output=True, text=True, check=False,
                       timeout=120)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: no CAN interface {channel} "), r.stderr
    assert says in lines[0]
    assert "make vcan" not in lines[0]  # vcan0 is up here: `make vcan` would change nothing


def test_configure_writes_a_robot_file_and_refuses_when_active(sim, bus, tmp_path):
    """`ddrive configure` turns the default robot's firmware into robots/small.ini's, saved;
    ACTIVE refuses with nothing written (docs/robots.md). (heavy.ini's 21 V undervoltage
    trip would fault on the simulated default robot's 12 V battery, as it should.)"""
    sim(nvm=tmp_path / "p.bin")
    dry = ddrive("configure", "robots/small.ini", "--dry-run")
    assert "wheel_radius" in dry.stdout and "nothing written" in dry.stdout
    assert ddrive("param", "get", "wheel_radius").stdout.strip() == "wheel_radius = 0.05 m"
    ddrive("configure", "robots/small.ini")
    assert ddrive("param", "get", "wheel_radius").stdout.strip() == "wheel_radius = 0.016 m"
    assert ddrive("param", "get", "undervoltage_trip").stdout.strip() == "undervoltage_trip = 6 V"
    ddrive("configure", "robots/default.ini")
    ddrive("enable")
    r = ddrive("configure", "robots/small.ini", check=False)
    assert r.returncode == 1
    assert "ACTIVE: configure needs IDLE" in r.stderr and "nothing was written" in r.stderr
    assert ddrive("param", "get", "wheel_radius").stdout.strip() == "wheel_radius = 0.05 m"
