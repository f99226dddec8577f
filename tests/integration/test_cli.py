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


def ddrive(*args: str, timeout: float = 60, check: bool = True) -> subprocess.CompletedProcess:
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
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 2, fresh=True)
    ddrive("disable")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 1, fresh=True)
    ddrive("estop")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 4, fresh=True)
    r = ddrive("enable", check=False)           # not from ESTOP: says why, exits non-zero
    assert r.returncode != 0 and r.stderr.startswith("error:") and "Traceback" not in r.stderr
    ddrive("clear")
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == 1, fresh=True)


def test_drive_and_wheels_move_the_robot_and_stop(sim, bus):
    sim()
    ddrive("enable")
    out = ddrive("drive", "0.3", "0.5", "--duration", "1.5").stdout
    assert "x" in out.lower()  # prints the final pose
    pose = wait_for(bus, "ODOM_POSE", fresh=True)
    assert math.hypot(pose["x"], pose["y"]) > 0.2
    ddrive("wheels", "4", "-4", "--duration", "1.0")
    time.sleep(0.5)
    tw = wait_for(bus, "ODOM_TWIST", fresh=True)
    assert abs(tw["linear"]) < 0.01 and abs(tw["angular"]) < 0.05  # stopped after the stream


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
    # docs/targets.md figure 7: odometry within 10 mm and 0.1 degree of the plant
    assert r["odom_vs_truth_mm"] <= 10.0
    assert r["odom_vs_truth_deg"] <= 0.1
    # and the square closed on odometry feedback
    assert r["odom_closing_mm"] < 30.0


@pytest.mark.parametrize("ext", [".log", ".blf"])
def test_record_then_plot(sim, bus, tmp_path, spawn, ext):
    sim()
    rec = tmp_path / f"session{ext}"
    recorder = spawn([DDRIVE, "-c", CHANNEL, "record", str(rec), "--duration", "30"], "ddrive record")
    for _ in range(50):
        if rec.exists():
            break
        time.sleep(0.1)
    ddrive("enable")
    ddrive("drive", "0.3", "0.8", "--duration", "1.0")
    time.sleep(0.3)
    assert recorder.stop(signal.SIGTERM) == 0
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
    sim()
    ddrive("enable")
    drv = spawn([DDRIVE, "-c", CHANNEL, "drive", "0.5", "0.0", "--duration", "20"], "ddrive drive")
    wait_for(bus, "ODOM_TWIST", lambda s: s["linear"] > 0.3, timeout=5, fresh=True)
    drv.p.send_signal(signal.SIGKILL)
    drv.p.wait(5)
    killed = time.monotonic()
    # the firmware's watchdog (cmd_timeout 0.25 s) ramps the robot to rest
    wait_for(bus, "ODOM_TWIST", lambda s: abs(s["linear"]) < 0.005, timeout=3.0)
    assert time.monotonic() - killed < 3.0
    hb = wait_for(bus, "HEARTBEAT", fresh=True)
    assert hb["warnings"] & 1  # CMD_TIMEOUT
    drain(bus)


def test_no_interface_gives_one_line_error():
    r = subprocess.run([DDRIVE, "-c", "nosuchcan0", "status"], capture_output=True, text=True, check=False,
                       timeout=30)
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "nosuchcan0" in lines[0]
