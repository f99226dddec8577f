"""ddrive-sim --socketcand: the protocol as linux-can/socketcand's doc/protocol.md says it
(rawmode), python-can's unmodified client, and a server that bad clients cannot stall."""
from __future__ import annotations

import re
import socket
import subprocess

import can
import pytest
from conftest import SIM, SIM_CLOCK, connect, grant_text, start

FRAME = re.compile(r"< frame [0-9A-F]{3} \d+\.\d{6} (?:[0-9A-F]{2})* >")
HEARTBEAT = 0x021


def test_handshake_commands_and_frames_as_socketcand_sends_them(sims, raws):
    sim = start(sims, "--lockstep")
    bad = connect(raws, sim.port)
    assert bad.msg() == "< hi >"
    bad.send("< open can7 >")
    assert bad.msg() == "< error could not open bus >"
    assert bad.msg() is None  # protocol.md: "the connection is terminated"

    c = connect(raws, sim.port)
    assert c.msg() == "< hi >"
    c.send("< open vcan0 >")
    assert c.msg() == "< ok >"
    c.send("< echo >")
    assert c.msg() == "< echo >"
    c.send("< subscribe 0 0 123 >")  # BCM mode's, not this server's
    assert c.msg() == "< error unknown command >"
    c.send("< rawmode >")
    assert c.msg() == "< ok >"
    c.send("< echo >")
    assert c.msg() == "< echo >"
    c.send(grant_text(100))
    frames = c.frames_until(1 << 5 | SIM_CLOCK)
    texts = [f[1] for f in frames]
    assert texts[-1] == "0.099000"  # SIM_CLOCK comes in the grant's last step: simulated time
    assert all(0.0 <= float(t) <= 0.099 for t in texts)
    assert texts == sorted(texts, key=float)
    assert any(f[0] == HEARTBEAT for f in frames)
    assert int.from_bytes(frames[-1][2], "little") == 100_000  # SIM_CLOCK: the next step
    assert sim.stop() == 0


def test_frame_text_matches_socketcand_byte_for_byte(sims, raws):
    sim = start(sims, "--lockstep")
    a, b = connect(raws, sim.port), connect(raws, sim.port)
    a.raw_mode()
    b.raw_mode()
    a.send("< send 7a 0 >")  # no data: two spaces before '>', as socketcand's sprintf gives
    a.send("< send 123 3 1 f1 22 >")
    a.send(grant_text(1))
    got = []
    while len(got) < 3:
        m = b.msg()
        assert m is not None
        got.append(m)
    assert got[:2] == ["< frame 07A 0.000000  >", "< frame 123 0.000000 01F122 >"]
    assert all(FRAME.fullmatch(m) for m in got)


def test_python_can_socketcand_client_unmodified(sims):
    sim = start(sims, "--speed", "1")
    with can.Bus(interface="socketcand", channel="vcan0", host="127.0.0.1", port=sim.port) as bus:
        beats = []
        while len(beats) < 3:
            m = bus.recv(timeout=30)
            assert m is not None
            if m.arbitration_id == HEARTBEAT:
                beats.append(m)
        # stamped with simulated time: whole control steps (1 ms), whatever the wall clock did
        assert all(round(m.timestamp * 1e6) % 1000 == 0 for m in beats)
        assert all(not m.is_extended_id and m.dlc == 6 for m in beats)


def test_garbage_overlong_lines_and_half_frames_change_nothing(sims, raws):
    sim = start(sims, "--lockstep")
    good = connect(raws, sim.port)
    good.raw_mode()
    bad = connect(raws, sim.port)
    bad.raw_mode()
    bad.send("no brackets at all \x00\xff")
    bad.send("< send zz 1 1 >")
    assert bad.msg() == "< error send: bad can_id >"
    bad.send("< send 123 2 1 >")
    assert bad.msg() == "< error send: fewer data bytes than can_dlc, or not hex >"
    bad.send("< send 123 1 1 2 >")
    assert bad.msg() == "< error send: more data bytes than can_dlc >"
    bad.send("< " + "x" * (1 << 20))  # 1 MiB without its '>'
    bad.send(" >")
    assert bad.msg() == "< error command too long >"
    bad.send("< bogus >")
    assert bad.msg() == "< error unknown command >"
    bad.send("< send 123 8 1 2")  # half a frame, then gone
    bad.close()
    raws.remove(bad)
    good.send(grant_text(10))
    frames = good.frames_until(1 << 5 | SIM_CLOCK)
    assert frames[-1][1] == "0.009000"
    assert all(f[0] != 0x123 for f in frames)  # no bad frame reached the bus
    assert sim.stop() == 0


def test_a_client_that_never_reads_is_dropped_and_the_run_goes_on(sims, raws):
    sim = start(sims, "--lockstep", "--truth")
    stuck = connect(raws, sim.port, rcvbuf=4096)
    stuck.raw_mode()  # ... and never reads again
    host = connect(raws, sim.port)
    host.raw_mode()
    dropped = False
    t_us = 0
    for seq in range(2000):  # up to 1000 s of simulated time; it is dropped long before
        host.send(grant_text(500, seq=seq & 0xFF))
        frames = host.frames_until(1 << 5 | SIM_CLOCK)
        t_us = int.from_bytes(frames[-1][2], "little")
        if "dropped" in sim.err or _stderr_has(sim, "dropped"):
            dropped = True
            break
    assert dropped, "the client that never reads was never dropped"
    assert "does not read" in sim.err
    host.send(grant_text(500))
    frames = host.frames_until(1 << 5 | SIM_CLOCK)
    assert int.from_bytes(frames[-1][2], "little") == t_us + 500_000
    assert sim.stop() == 0


def _stderr_has(sim, text: str) -> bool:
    import select

    assert sim.p.stderr is not None
    while select.select([sim.p.stderr], [], [], 0)[0]:
        line = sim.p.stderr.readline()
        if not line:
            break
        sim.err += line
    return text in sim.err


def test_a_hundred_clients_at_once_each_see_every_frame(sims, raws):
    sim = start(sims, "--lockstep")
    clients = [connect(raws, sim.port) for _ in range(100)]
    for c in clients:
        c.raw_mode()
    clients[0].send(grant_text(20))
    want = None
    for c in clients[1:]:
        got = c.frames_until(1 << 5 | SIM_CLOCK)
        assert got[0][0] == 1 << 5 | 0x1D  # the grant, as the others see it, first
        want = want or got
        assert got == want
    assert sim.stop() == 0


def test_non_loopback_needs_its_option_and_then_warns(sims):
    r = subprocess.run([str(SIM), "--socketcand", "0.0.0.0:0"], capture_output=True, text=True,
                       timeout=30, check=False)
    assert r.returncode == 2
    assert r.stderr.startswith("ddrive-sim: --socketcand: not a loopback address")
    assert r.stdout == ""
    sim = start(sims, "--duration", "0.01", serve=False)  # a plain run for the argv shape
    sim.stop()
    r = subprocess.run([str(SIM), "--socketcand", "0.0.0.0:0", "--socketcand-remote", "--duration",
                        "0.01", "--speed", "0"], capture_output=True, text=True, timeout=30, check=False)
    assert r.returncode == 0
    assert "no authentication" in r.stderr
    assert re.fullmatch(r"socketcand 0\.0\.0\.0:\d+\n", r.stdout)


@pytest.mark.parametrize("args, why", [
    (["--socketcand", "x"], "--socketcand: expected [ADDR:]PORT"),
    (["--socketcand", "70000"], "--socketcand: expected [ADDR:]PORT"),
    (["--socketcand-join", "4000"], "--socketcand-join: expected HOST:PORT"),
    (["--socketcand", "0", "--socketcand-join", "127.0.0.1:1"], "one, once"),
    (["--socketcand-remote"], "--socketcand-remote: only with --socketcand"),
    (["--socketcand", "localhost:0"], "not an IPv4 address"),
])
def test_bad_arguments_one_line_exit_2(args, why):
    r = subprocess.run([str(SIM), *args], capture_output=True, text=True, timeout=30, check=False)
    assert r.returncode == 2
    assert why in r.stderr.splitlines()[0]


def test_port_in_use_is_one_error_line(sims):
    sim = start(sims, "--lockstep")
    r = subprocess.run([str(SIM), "--socketcand", str(sim.port), "--lockstep"], capture_output=True,
                       text=True, timeout=30, check=False)
    assert r.returncode == 1
    assert "Address already in use" in r.stderr
    with socket.create_connection(("127.0.0.1", sim.port)) as s:  # the first one still serves
        assert s.recv(16) == b"< hi >"
