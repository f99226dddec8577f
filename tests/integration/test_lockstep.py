"""ddrive-sim --lockstep over vcan0 (docs/lockstep.md): grants, determinism, the watchdog
in simulated time, bad input, a host that goes away, several simulators on one bus."""
from __future__ import annotations

import os
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import ddrive
import pytest
from conftest import BUILD, CHANNEL, ROOT
from simbus import decode, drain, msg_id, send_raw, wait_for

SIM = BUILD / "ddrive-sim"
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)  # Linux; root in the guest
DDRIVE = Path(sys.executable).parent / "ddrive"


def start_lockstep(spawn, *extra, node: int | None = None):
    """A lockstepped simulator, once its socket is bound (its first stdout line)."""
    argv = [SIM, "--lockstep", "--channel", CHANNEL, *extra]
    if node is not None:
        argv += ["--node", str(node)]
    pr = spawn(argv, "ddrive-sim")
    pr.wait_line("waiting for SIM_STEP", timeout=10)
    return pr


def grant(bus: can.BusABC, steps: int, node: int = 1, seq: int = 0) -> None:
    send_raw(bus, node << 5 | 0x1D, struct.pack("<HB", steps, seq))


def wait_clock(bus: can.BusABC, node: int = 1, timeout: float = 10.0) -> tuple[int, list[can.Message]]:
    """Frames up to and including the next SIM_CLOCK of node: (its time_us, frames before it)."""
    seen: list[can.Message] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = bus.recv(timeout=0.2)
        if m is None:
            continue
        if m.arbitration_id == (node << 5 | 0x1E):
            return struct.unpack("<Q", bytes(m.data))[0], seen
        seen.append(m)
    pytest.fail(f"no SIM_CLOCK from node {node} within {timeout} s")


def stderr_line(pr, text: str, timeout: float) -> str:
    """Read pr's stderr until a line containing text (the test fails on timeout)."""
    deadline = time.monotonic() + timeout
    buf = ""
    fd = pr.p.stderr.fileno()
    while time.monotonic() < deadline:
        r, _, _ = select.select([fd], [], [], 0.2)
        if r:
            chunk = os.read(fd, 4096).decode()
            if not chunk:
                break
            buf += chunk
            for line in buf.splitlines():
                if text in line:
                    return line
    pytest.fail(f"{pr.name}: no stderr line with {text!r} within {timeout} s; got {buf!r}")


def test_lockstep_runs_only_granted_steps_then_sends_sim_clock(spawn, bus):
    start_lockstep(spawn)
    grant(bus, 1)
    t, frames = wait_clock(bus)
    assert t == 1000  # the step at 0 ran; the next starts at 1 ms
    assert "HEARTBEAT" in [decode(m)[0] for m in frames]  # the telemetry of the step at 0
    grant(bus, 100)
    t, frames = wait_clock(bus)
    assert t == 101_000
    names = [decode(m)[0] for m in frames]
    assert names.count("ODOM_POSE") == 5 and names.count("HEARTBEAT") == 1


def test_lockstep_world_freezes_without_grants(spawn, bus):
    """No grant, no time: nothing is sent, whatever the wall clock does."""
    start_lockstep(spawn, "--truth")
    grant(bus, 50)
    wait_clock(bus)
    # at --speed 1 this second would carry some 300 frames
    assert bus.recv(timeout=1.0) is None, "a lockstepped simulator sent a frame with no grant"
    grant(bus, 20)
    t, frames = wait_clock(bus)
    assert t == 70_000 and frames


def test_lockstep_frames_between_grants_reach_the_firmware_at_the_next_step(spawn, bus, tmp_path):
    """Frames sent before a SIM_STEP all reach the firmware at its first step, in order,
    none dropped: 100 PARAM_REQUEST reads (more than the firmware's 32-frame queue) are
    answered, in order, from the first steps of the grant."""
    tx = tmp_path / "tx.log"
    pr = start_lockstep(spawn, "--tx-log", tx)
    grant(bus, 1)
    wait_clock(bus)
    idx = ddrive.Protocol.load().param("odom_period").index
    for _ in range(100):
        send_raw(bus, msg_id("PARAM_REQUEST"), bytes([0, idx, 0, 0, 0, 0, 0, 0]))
    grant(bus, 10)
    _, frames = wait_clock(bus)
    replies = [m for m in frames if decode(m) and decode(m)[0] == "PARAM_RESPONSE"]
    assert len(replies) == 100
    assert pr.stop() == 0
    stamps = [line.split()[0] for line in tx.read_text().splitlines() if f"{msg_id('PARAM_RESPONSE'):03X}#" in line]
    # 32 a step (the firmware's queue): steps at 1, 2, 3 and 4 ms
    assert stamps[:32] == ["(0.001000)"] * 32 and stamps[-4:] == ["(0.004000)"] * 4


def test_lockstep_estop_between_grants_obeyed_at_the_next_grant_s_first_step(spawn, bus, tmp_path):
    """An ESTOP sent between grants (its own FIFO, docs/lockstep.md) reaches the firmware
    at the first step of the next grant, before motion, and no earlier or later: the
    --estop-log stamp is that step, and the grant's heartbeat says ESTOP."""
    elog = tmp_path / "estop.log"
    start_lockstep(spawn, "--estop-log", elog)
    grant(bus, 37)
    wait_clock(bus)
    send_raw(bus, msg_id("ESTOP"), b"")
    grant(bus, 200)
    t, frames = wait_clock(bus)
    assert t == 237_000
    states = [decode(m)[1]["state"] for m in frames if decode(m) and decode(m)[0] == "HEARTBEAT"]
    assert states and all(st in (4, "ESTOP") for st in states), states
    assert elog.read_text().split()[0] == "(0.037000)", "ESTOP not at the grant's first step"


def test_lockstep_watchdog_fires_at_exactly_cmd_timeout(spawn, bus, tmp_path):
    """A host that keeps granting but stops commanding: with COAST the voltages go to
    zero at the step where cmd_timeout of simulated time has passed since the command."""
    tx = tmp_path / "tx.log"
    pr = start_lockstep(spawn, "--tx-log", tx)
    with ddrive.SimClock(bus, max_grant=0.01) as clock, ddrive.Robot(bus, clock=clock) as robot:
        # 4 frames a step: small grants
        robot.param_set("timeout_action", "COAST")
        robot.param_set("odom_period", 1)
        timeout = robot.param_get("cmd_timeout")
        robot.enable()
        robot.set_velocity(0.2, 0.0)
        t_cmd = clock.now_us()  # the command reaches the firmware at this step
        clock.sleep(timeout + 0.1)
    assert pr.stop() == 0
    wheel_id = f"{msg_id('WHEEL_STATE'):03X}#"
    driving, zero_after = [], None
    for line in tx.read_text().splitlines():
        stamp, _, frame = line.split()
        if not frame.startswith(wheel_id):
            continue
        t_us = round(float(stamp.strip("()")) * 1e6)
        data = bytes.fromhex(frame.split("#")[1])
        left_v, right_v = struct.unpack_from("<hh", data, 4)
        if t_us > t_cmd and (left_v or right_v):
            driving.append(t_us)
        if t_us > t_cmd and driving and not (left_v or right_v) and zero_after is None:
            zero_after = t_us
    assert driving, "the robot never drove"
    assert zero_after is not None, "the watchdog never fired"
    assert zero_after - t_cmd == round(timeout * 1e6), (t_cmd, zero_after, timeout)


def test_lockstep_zero_steps_ignored_and_counted(spawn, bus):
    pr = start_lockstep(spawn)
    grant(bus, 0)
    stderr_line(pr, "SIM_STEP with 0 steps", timeout=10)
    assert bus.recv(timeout=0.5) is None  # no step ran: no SIM_CLOCK, no heartbeat
    grant(bus, 5)
    t, _ = wait_clock(bus)
    assert t == 5000
    pr.p.send_signal(signal.SIGTERM)
    stderr_line(pr, "1 with 0 steps", timeout=10)
    assert pr.stop() == 0


def test_sim_step_without_lockstep_ignored_and_never_reaches_firmware(sim, bus):
    pr = sim()
    for _ in range(3):
        grant(bus, 10)
    stderr_line(pr, "without --lockstep", timeout=10)
    drain(bus)
    hb = wait_for(bus, "HEARTBEAT", timeout=5)
    assert hb["rx_errors"] == 0  # not an unknown message to the firmware
    pr.p.send_signal(signal.SIGTERM)
    stderr_line(pr, "3 without --lockstep", timeout=10)
    assert pr.stop() == 0


def test_lockstep_host_gone_waits_says_so_and_stops_on_sigterm(spawn, bus):
    pr = start_lockstep(spawn)
    grant(bus, 3)
    wait_clock(bus)
    # the one line after 10 s of wall time with no grant (the simulator's own threshold)
    line = stderr_line(pr, "no SIM_STEP for 10 s", timeout=40)
    assert "simulated time 0.003000 s" in line
    assert pr.p.poll() is None
    assert pr.stop(signal.SIGTERM) == 0


def test_lockstep_duration_ends_the_run_at_that_simulated_time(spawn, bus, tmp_path):
    tx = tmp_path / "tx.log"
    pr = start_lockstep(spawn, "--duration", "0.05", "--tx-log", tx)
    grant(bus, 1000)
    assert pr.p.wait(20) == 0
    last = tx.read_text().splitlines()[-1]
    assert float(last.split()[0].strip("()")) < 0.05


def test_lockstep_one_grant_at_node_0_runs_every_simulator(spawn, bus, tmp_path):
    start_lockstep(spawn, "--nvm", tmp_path / "a.bin", node=1)
    start_lockstep(spawn, "--nvm", tmp_path / "b.bin", node=2)
    with ddrive.SimClock(bus, nodes=(1, 2)) as clock:
        clock.sleep(0.05)
        assert clock.now_us() == 51_000
    grant(bus, 7, node=2)  # a grant to one node runs only that one
    t, frames = wait_clock(bus, node=2)
    assert t == 58_000
    assert all(m.arbitration_id >> 5 == 2 for m in frames)


class SimTimeRecorder(can.Listener):
    """candump -L lines stamped with the latest SIM_CLOCK time seen (simulated time):
    exact for the host's frames (they reach the firmware at that time), the start of
    the grant for the simulator's (their exact step is in its --tx-log)."""

    def __init__(self) -> None:
        self.t_us = 0
        self.lines: list[str] = []
        self.lock = threading.Lock()

    def on_message_received(self, msg: can.Message) -> None:
        with self.lock:
            if msg.arbitration_id & 0x1F == 0x1E:
                self.t_us = struct.unpack("<Q", bytes(msg.data))[0]
            t = self.t_us
            self.lines.append(f"({t // 1_000_000}.{t % 1_000_000:06d}) {CHANNEL} "
                              f"{msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()}")


def run_square_once(spawn, bus, tmp_path: Path, tag: str,
                    command: tuple[str, ...] | None = None) -> tuple[str, list[str], str]:
    """One lockstepped session of `ddrive --lockstep enable` and `command` (default: square 1,
    with --json; goto/path print their result, compared instead)."""
    tx = tmp_path / f"tx-{tag}.log"
    pr = start_lockstep(spawn, "--truth", "--nvm", tmp_path / f"nvm-{tag}.bin", "--tx-log", tx)
    rec = SimTimeRecorder()
    # two processes run flat out while this one records: room for every frame
    bus.socket.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, 16 << 20)
    notifier = can.Notifier(bus, [rec], timeout=0.1)
    try:
        argv = list(command) if command else ["square", "1", "--json",
                                              str(tmp_path / f"sq-{tag}.json")]
        for args in (["enable"], argv):
            r = subprocess.run([DDRIVE, "--lockstep", "-c", CHANNEL, *args], cwd=ROOT,
                               capture_output=True, text=True, timeout=600, check=False)
            assert r.returncode == 0, r.stderr
            # every --lockstep command ends with its speed (docs/lockstep.md "Speed")
            assert re.search(r"^lockstep: [0-9.]+ s of simulated time in [0-9.]+ s of wall time "
                             r"\([0-9.]+ x real time, [0-9]+ grants\)$", r.stderr, re.MULTILINE), r.stderr
        out = r.stdout
        # every frame the simulator sent is on the bus before its last SIM_CLOCK
        grant(bus, 1)
        # the recorder (a python-can Notifier thread) may lag far behind two processes
        # that run flat out on a loaded machine: a generous bound, not a criterion
        deadline = time.monotonic() + 120
        while not rec.lines or not rec.lines[-1].split()[2].startswith("03E#"):
            assert time.monotonic() < deadline, "no final SIM_CLOCK"
            time.sleep(0.05)
        assert pr.stop() == 0
        # a recorder that lags may have shown an earlier SIM_CLOCK last: wait for the
        # simulator's very last one (its --tx-log is complete once it has exited)
        clocks = [x.split()[2] for x in tx.read_text().splitlines() if x.split()[2][:4] == "03E#"]
        while clocks and rec.lines[-1].split()[2] != clocks[-1]:
            assert time.monotonic() < deadline, f"the recorder never got {clocks[-1]}"
            time.sleep(0.05)
    finally:
        notifier.stop()
    result = out if command else (tmp_path / f"sq-{tag}.json").read_text()
    return tx.read_text(), list(rec.lines), result


def test_lockstep_square_twice_gives_identical_logs(spawn, bus, tmp_path):
    """`ddrive --lockstep square 1`, twice: the same frames at the same simulated times,
    on the simulator's side (--tx-log) and on the bus (host frames included)."""
    tx_a, bus_a, json_a = run_square_once(spawn, bus, tmp_path, "a")
    tx_b, bus_b, json_b = run_square_once(spawn, bus, tmp_path, "b")
    assert len(bus_a) > 3000  # it drove: the square's ~9 s of telemetry and commands
    assert tx_a == tx_b
    assert bus_a == bus_b
    assert json_a == json_b


@pytest.mark.parametrize("kind", ["goto", "path"])
def test_lockstep_goto_and_path_twice_give_identical_logs(spawn, bus, tmp_path, kind):
    """`ddrive --lockstep goto 1 0.5 90` (degrees; and a 5-goal path), twice: the same frames at
    the same simulated times on both sides, CMD_GOTO repeats and GOAL_STATUS included, and
    the same printed result (docs/goto.md)."""
    if kind == "goto":
        command: tuple[str, ...] = ("goto", "1", "0.5", "90")
    else:
        csv = tmp_path / "path.csv"
        csv.write_text("x,y,theta\n0.5,0\n1,0.5\n0.5,1\n0,0.5\n0,0,0\n")
        command = ("path", str(csv))
    tx_a, bus_a, out_a = run_square_once(spawn, bus, tmp_path, "a", command)
    tx_b, bus_b, out_b = run_square_once(spawn, bus, tmp_path, "b", command)
    goto_id = f"{msg_id('CMD_GOTO'):03X}#"
    status_id = f"{msg_id('GOAL_STATUS'):03X}#"
    assert sum(goto_id in line for line in bus_a) > 20  # the repeats are in the record
    assert any(status_id in line for line in bus_a)
    assert "final pose error (SIM_TRUTH)" in out_a
    assert tx_a == tx_b  # every frame the simulator sent, at its simulated time
    # the host's frames on the bus (the simulator's own are in tx; the recorder may start
    # after the simulator's first frames under load)
    host = {f"{msg_id(m):03X}#" for m in ("SET_STATE", "CMD_GOTO", "CMD_VELOCITY", "PARAM_REQUEST")}
    assert [x for x in bus_a if x.split()[2][:4] in host] == \
        [x for x in bus_b if x.split()[2][:4] in host]
    assert out_a == out_b


def test_plain_python_can_example_runs_unchanged_and_repeats(spawn, tmp_path):
    """host/examples/lockstep_recv.py (SimClock.sleep and bus.recv only), twice."""
    outs = []
    for tag in ("a", "b"):
        pr = start_lockstep(spawn, "--nvm", tmp_path / f"nvm-{tag}.bin")
        r = subprocess.run([sys.executable, ROOT / "host" / "examples" / "lockstep_recv.py",
                            "-c", CHANNEL, "--lockstep", "--seconds", "2"],
                           capture_output=True, text=True, timeout=300, check=False)
        assert r.returncode == 0, r.stderr
        assert pr.stop() == 0
        outs.append(r.stdout)
    lines = outs[0].splitlines()
    assert len(lines) == 4 and lines[-1].startswith("t  2.00 s")
    assert float(lines[-1].split()[4]) > 0.2  # it drove: x past 0.2 m at 0.2 m/s, 0.5 rad/s
    assert outs[0] == outs[1]


def test_pytest_plugin_fixture_drives_in_simulated_time(ddrive_lockstep):
    """The package's pytest plugin: a Robot on a SimClock of a lockstepped simulator."""
    robot, clock = ddrive_lockstep.robot, ddrive_lockstep.clock
    robot.enable()
    t0 = clock.now()
    robot.drive(0.3, 0.0, duration=2.0)
    assert clock.now() - t0 == pytest.approx(2.0, abs=0.001)
    robot.wait_for(lambda r: r.pose is not None and r.pose.x > 0.5, 1.0, "x > 0.5 m")
