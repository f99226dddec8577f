"""The host over socketcand: ddrive.Robot, the pytest fixture, the CLI (every kind of
command: request, drive, --lockstep, record, monitor), lockstep determinism, and a host
killed mid-drive."""
from __future__ import annotations

import json
import signal
import subprocess
import threading

import can
import ddrive
import pytest
from conftest import DDRIVE, ROOT, connect, start


def ddrive_cli(port: int, *args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    r = subprocess.run([str(DDRIVE), "-i", "socketcand", "--port", str(port), *args], cwd=ROOT,
                       capture_output=True, text=True, timeout=timeout, check=False)
    assert r.returncode == 0, f"ddrive {' '.join(args)}: {r.returncode}: {r.stderr}"
    return r


def test_fixture_robot_goto_in_simulated_time(ddrive_lockstep):
    robot, clock = ddrive_lockstep.robot, ddrive_lockstep.clock
    assert "socketcand" in robot.bus.channel_info
    robot.enable()
    t0 = clock.now()
    result = robot.goto(0.5, 0.2, None, timeout=30)
    assert clock.now() > t0
    assert robot.pose is not None and abs(robot.pose.x - 0.5) < 0.05 and abs(robot.pose.y - 0.2) < 0.05
    assert result is not None


class Recorder(threading.Thread):
    """Every message a raw client receives, verbatim, until the server closes."""

    def __init__(self, raw) -> None:
        super().__init__(daemon=True)
        self.raw = raw
        self.lines: list[str] = []

    def run(self) -> None:
        while (m := self.raw.msg(timeout=600)) is not None:
            self.lines.append(m)


def lockstep_square(sims, raws, tmp_path, tag: str) -> tuple[str, list[str], dict]:
    tx = tmp_path / f"tx-{tag}.log"
    sim = start(sims, "--lockstep", "--truth", "--tx-log", tx, "--nvm", tmp_path / f"nvm-{tag}.bin")
    rec_raw = connect(raws, sim.port)
    rec_raw.raw_mode()
    rec = Recorder(rec_raw)
    rec.start()
    ddrive_cli(sim.port, "--lockstep", "enable")
    out = tmp_path / f"sq-{tag}.json"
    r = ddrive_cli(sim.port, "--lockstep", "square", "1", "--json", str(out))
    assert "x real time" in r.stderr
    assert sim.stop() == 0
    rec.join(60)
    return tx.read_text(), rec.lines, json.loads(out.read_text())


def test_lockstep_square_twice_same_frames_same_stamps(sims, raws, tmp_path):
    tx1, bus1, sq1 = lockstep_square(sims, raws, tmp_path, "1")
    tx2, bus2, sq2 = lockstep_square(sims, raws, tmp_path, "2")
    assert len(bus1) > 1000
    assert tx1 == tx2  # the simulator's frames, stamped in simulated time
    assert bus1 == bus2  # the whole bus as a client saw it, host frames and stamps included
    assert sq1 == sq2


def test_cli_commands_record_and_monitor_on_a_live_bus(sims, tmp_path):
    sim = start(sims, "--speed", "1", "--truth")
    assert "ACTIVE" in ddrive_cli(sim.port, "enable").stdout
    status = ddrive_cli(sim.port, "status").stdout
    assert "on socketcand vcan0" in status and "ACTIVE" in status
    assert "cmd_timeout" in ddrive_cli(sim.port, "param", "list").stdout
    log = tmp_path / "bus.log"
    rec = subprocess.Popen([str(DDRIVE), "-i", "socketcand", "--port", str(sim.port), "record", str(log)],
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        ddrive_cli(sim.port, "drive", "0.2", "0", "--duration", "0.5")
    finally:
        rec.send_signal(signal.SIGTERM)
        assert rec.wait(60) == 0, rec.stderr.read() if rec.stderr else ""
        for f in (rec.stdout, rec.stderr):
            if f:
                f.close()
    text = log.read_text()
    assert " vcan0 024#" in text  # CMD_VELOCITY, from another client, on the recorder's bus
    assert " vcan0 021#" in text  # HEARTBEAT, from the firmware
    mon = ddrive_cli(sim.port, "monitor", "--duration", "1").stdout
    assert "HEARTBEAT" in mon
    assert sim.stop() == 0


def test_bad_host_options_one_error_line():
    r = subprocess.run([str(DDRIVE), "-i", "socketcand", "status"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60, check=False)
    assert r.returncode != 0
    assert r.stderr.strip().splitlines() == [
        ("error: -i socketcand needs --port PORT: the one `ddrive-sim --socketcand PORT` printed "
         "as `socketcand HOST:PORT`")]
    r = subprocess.run([str(DDRIVE), "--port", "5", "status"], cwd=ROOT, capture_output=True, text=True,
                       timeout=60, check=False)
    assert r.returncode != 0
    assert "--host/--port are for -i socketcand" in r.stderr


def test_a_host_killed_mid_drive_the_watchdog_stops_the_robot(sims):
    sim = start(sims, "--speed", "1")
    ddrive_cli(sim.port, "enable")
    host = subprocess.Popen([str(DDRIVE), "-i", "socketcand", "--port", str(sim.port), "drive", "0.3",
                             "0", "--duration", "600"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        # a watcher: the node's lock (docs/host.md) is the driving CLI's, so it takes none
        with can.Bus(interface="socketcand", channel="vcan0", host="127.0.0.1", port=sim.port) as bus, \
                ddrive.Robot(bus, lock=False) as robot:
            robot.wait_for(lambda r: r.twist is not None and r.twist.linear > 0.2, timeout=60,
                           what="the robot driving")
            host.kill()
            host.wait(30)
            robot.wait_for(lambda r: r.twist is not None and abs(r.twist.linear) < 0.01, timeout=60,
                           what="the watchdog stopping the robot")
    finally:
        if host.poll() is None:
            host.kill()
            host.wait()
    assert sim.stop() == 0


@pytest.fixture
def ddrive_sim_args() -> list[str]:
    return ["--truth"]
