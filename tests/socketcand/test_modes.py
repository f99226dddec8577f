"""The simulator's other modes over socketcand: --fault, --replay (with a served bus),
--estop-log."""
from __future__ import annotations

from conftest import SIM_CLOCK, connect, grant_text, start

PARAM_REQUEST, PARAM_RESPONSE, ESTOP = 1 << 5 | 0x08, 1 << 5 | 0x09, 1 << 5 | 0x00
READ = f"< send {PARAM_REQUEST:03X} 8 0 1 0 0 0 0 0 0 >"


def test_fault_can_rx_drop_acts_on_what_clients_send(sims, raws):
    sim = start(sims, "--lockstep", "--fault", "can-rx-drop@0.05:100")
    host = connect(raws, sim.port)
    host.raw_mode()
    host.send(READ)
    host.send(grant_text(50))  # before the fault: answered
    assert PARAM_RESPONSE in [f[0] for f in host.frames_until(1 << 5 | SIM_CLOCK)]
    host.send(READ)
    host.send(grant_text(50))  # every received frame dropped from 0.05 s on
    assert PARAM_RESPONSE not in [f[0] for f in host.frames_until(1 << 5 | SIM_CLOCK)]
    assert sim.stop() == 0


def test_replay_serves_the_firmwares_answers(sims, raws, tmp_path):
    log = tmp_path / "session.log"
    # a READ every second for a minute: whenever the client is in, one is answered
    log.write_text("".join(f"({t}.000000) vcan0 {PARAM_REQUEST:03X}#0001000000000000\n"
                           for t in range(1, 61)))
    sim = start(sims, "--replay", log, "--speed", "1")
    client = connect(raws, sim.port)
    client.raw_mode()
    frames = client.frames_until(PARAM_RESPONSE, timeout=90)
    assert frames[-1][2][:2] == bytes([0, 1])  # READ of index 1, answered
    assert sim.stop() == 0


def test_estop_from_a_client_reaches_the_estop_fifo(sims, raws, tmp_path):
    elog = tmp_path / "estop.log"
    sim = start(sims, "--lockstep", "--estop-log", elog)
    host = connect(raws, sim.port)
    host.raw_mode()
    host.send(grant_text(10))
    host.frames_until(1 << 5 | SIM_CLOCK)
    host.send(f"< send {ESTOP:03X} 0 >")
    host.send(grant_text(300))
    frames = host.frames_until(1 << 5 | SIM_CLOCK)
    beats = [f for f in frames if f[0] == 0x021]
    assert sim.stop() == 0
    assert elog.read_text() == "(0.010000) vcan0 020#\n"  # obeyed at the grant's first step
    assert beats and all(b[2][0] == 4 for b in beats)  # HEARTBEAT state ESTOP
