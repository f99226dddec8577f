"""The simulator's other modes over socketcand: --fault, --replay (with a served bus),
--estop-log."""
from __future__ import annotations

from conftest import SIM, SIM_CLOCK, connect, grant_text, start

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


def test_log_mcap_records_a_lockstep_session_that_replays_the_same(sims, raws, tmp_path):
    """--log FILE.mcap on a served bus (docs/foxglove.md §3): what a client sent is `rx` at
    the step that took it, the answers and SIM_CLOCK `tx`; a replay of the MCAP answers the
    same at the same simulated times, less the first frame's (a replay starts there)."""
    import json
    import subprocess

    from mcap.reader import make_reader

    live, again = tmp_path / "live.mcap", tmp_path / "again.mcap"
    sim = start(sims, "--lockstep", "--log", live)
    host = connect(raws, sim.port)
    host.raw_mode()
    for _ in range(3):
        host.send(grant_text(20))
        host.frames_until(1 << 5 | SIM_CLOCK)
        host.send(READ)
    host.send(grant_text(20))
    host.frames_until(1 << 5 | SIM_CLOCK)
    assert sim.stop() == 0

    def raw(path):
        with path.open("rb") as f:
            return [(m.log_time, json.loads(m.data)) for _s, c, m in
                    make_reader(f).iter_messages(topics=["/ddrive/can"], log_time_order=False)]

    frames = raw(live)
    rx = [(t, r["id"]) for t, r in frames if r["direction"] == "rx"]
    assert rx == [(t * 1_000_000, PARAM_REQUEST) for t in (20, 40, 60)]
    tx_ids = {r["id"] for _t, r in frames if r["direction"] == "tx"}
    assert {PARAM_RESPONSE, 1 << 5 | SIM_CLOCK} <= tx_ids
    subprocess.run([SIM, "--replay", live, "--speed", "0", "--duration", "0.06", "--log", again],
                   check=True, timeout=60)
    answers = [(t - rx[0][0], r["data"]) for t, r in frames if r["id"] == PARAM_RESPONSE]
    assert len(answers) == 3
    assert [(t, r["data"]) for t, r in raw(again) if r["id"] == PARAM_RESPONSE] == answers
