"""Bus semantics over socketcand: one order for every client and the firmware; two
simulators on one bus (the second joins the first) with a broadcast ESTOP."""
from __future__ import annotations

import struct
import threading

import can
import ddrive
from conftest import SIM_CLOCK, connect, grant_text, start

PARAM_REQUEST, PARAM_RESPONSE = 1 << 5 | 0x08, 1 << 5 | 0x09


def read_request(index: int) -> str:
    return f"< send {PARAM_REQUEST:03X} 8 0 {index:x} 0 0 0 0 0 0 >"


def test_two_clients_see_one_order_and_the_firmware_answers_in_it(sims, raws):
    sim = start(sims, "--lockstep")
    a, b, c = (connect(raws, sim.port) for _ in range(3))
    for r in (a, b, c):
        r.raw_mode()
    # a and b send at once, each from its own thread: the server decides the order
    jobs = [threading.Thread(target=lambda r=r, ks=ks: [r.send(read_request(k)) for k in ks])
            for r, ks in ((a, range(0, 16, 2)), (b, range(1, 16, 2)))]
    for j in jobs:
        j.start()
    for j in jobs:
        j.join()
    # the watcher c has seen all 16 before the grant goes: then the grant, after all of them
    seen_c = []
    while len([f for f in seen_c if f[0] == PARAM_REQUEST]) < 16:
        seen_c += c.frames_until(PARAM_REQUEST)
    a.send(grant_text(50))
    seen_c += c.frames_until(1 << 5 | SIM_CLOCK)
    seen_a = a.frames_until(1 << 5 | SIM_CLOCK)
    seen_b = b.frames_until(1 << 5 | SIM_CLOCK)
    key = [(f[0], f[2]) for f in seen_c]
    mine_a = {(PARAM_REQUEST, bytes([0, k, 0, 0, 0, 0, 0, 0])) for k in range(0, 16, 2)}
    mine_b = {(PARAM_REQUEST, bytes([0, k, 0, 0, 0, 0, 0, 0])) for k in range(1, 16, 2)}
    # each sender sees everything but its own frames, in the watcher's order
    assert [(f[0], f[2]) for f in seen_a] == [k for k in key if k not in mine_a and k[0] != 0x03D]
    assert [(f[0], f[2]) for f in seen_b] == [k for k in key if k not in mine_b]
    asked = [f[2][1] for f in seen_c if f[0] == PARAM_REQUEST]
    answered = [f[2][1] for f in seen_c if f[0] == PARAM_RESPONSE]
    assert sorted(asked) == list(range(16))
    assert answered == asked  # the firmware took them in the bus's order
    assert sim.stop() == 0


def test_two_simulators_on_one_bus_and_a_broadcast_estop_stops_both(sims):
    first = start(sims, "--node", "1", "--speed", "1")
    second = start(sims, "--node", "2", "--speed", "1", "--socketcand-join",
                   f"127.0.0.1:{first.port}", serve=False)
    def bus() -> can.BusABC:
        return can.Bus(interface="socketcand", channel="vcan0", host="127.0.0.1", port=first.port)

    with bus() as b1, bus() as b2, ddrive.Robot(b1, node_id=1) as r1, \
            ddrive.Robot(b2, node_id=2) as r2:
        assert r1.enable().state == "ACTIVE"  # each node answers on the one bus
        assert r2.enable().state == "ACTIVE"
        hb = r1.estop(broadcast=True)
        assert hb.state == "ESTOP"
        r2.wait_for(lambda r: r.heartbeat is not None and r.heartbeat.state == "ESTOP",
                    timeout=10, what="node 2 in ESTOP")
    assert second.stop() == 0
    assert first.stop() == 0


def test_two_lockstepped_simulators_one_grant_each_answers(sims, raws):
    first = start(sims, "--node", "1", "--lockstep")
    second = start(sims, "--node", "2", "--lockstep", "--socketcand-join",
                   f"127.0.0.1:{first.port}", serve=False)
    second.line("waiting for SIM_STEP")
    host = connect(raws, first.port)
    host.raw_mode()
    host.send(grant_text(40, node=0))  # node 0: every lockstepped simulator
    clocks: dict[int, int] = {}
    while len(clocks) < 2:
        m = host.msg()
        assert m is not None
        words = m[1:-1].split()
        if words[0] == "frame" and int(words[1], 16) & 0x1F == SIM_CLOCK:
            clocks[int(words[1], 16) >> 5] = struct.unpack("<Q", bytes.fromhex(words[3]))[0]
    assert clocks == {1: 40_000, 2: 40_000}
    assert second.stop() == 0
    assert first.stop() == 0


def test_a_joined_simulator_exits_when_its_server_goes(sims):
    first = start(sims, "--lockstep")
    second = start(sims, "--node", "2", "--lockstep", "--socketcand-join",
                   f"127.0.0.1:{first.port}", serve=False)
    second.line("waiting for SIM_STEP")  # joined: the handshake is done before this line
    assert first.stop() == 0
    assert second.p.wait(60) == 1
    assert second.stop() == 1
    assert "closed the connection" in second.err
