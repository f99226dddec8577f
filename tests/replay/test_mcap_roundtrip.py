"""An MCAP written from a run replays to the same run (issue 27, docs/foxglove.md §3):
record a bus-free replay's frames (its input, rx, and its --tx-log, tx) to MCAP, convert
the MCAP back to a log of its rx frames, replay that: the --log CSV is byte-identical."""
from __future__ import annotations

import subprocess
from pathlib import Path

import can
from conftest import BUILD
from ddrive.cli import main
from ddrive.dbc import Protocol
from ddrive.mcap_log import read_frames, write_mcap

SIM = BUILD / "ddrive-sim"
P = Protocol.load()


def replay(log: Path, out: Path, tx: Path | None = None) -> bytes:
    argv = [SIM, "--replay", log, "--speed", "0", "--truth", "--log", out]
    if tx is not None:
        argv += ["--tx-log", tx]
    subprocess.run(argv, check=True, timeout=120)
    return out.read_bytes()


def drive_log(path: Path) -> None:
    """ENABLE, then 0.3 m/s and 0.5 rad/s every 20 ms for 1 s: a run that moves."""
    frames = [P.encode("SET_STATE", 1, {"request": 1})]
    frames[0].timestamp = 0.0
    for i in range(50):
        msg = P.encode("CMD_VELOCITY", 1, {"linear": 0.3, "angular": 0.5, "e2e_counter": i % 16})
        msg.timestamp = 0.1 + i * 0.02
        frames.append(msg)
    with can.Logger(path) as logger:
        for msg in frames:
            logger.on_message_received(msg)


def test_mcap_of_a_replay_replays_to_the_same_log(tmp_path: Path) -> None:
    src, tx = tmp_path / "in.log", tmp_path / "tx.log"
    drive_log(src)
    first = replay(src, tmp_path / "a.csv", tx)
    with can.LogReader(src) as a, can.LogReader(tx) as b:
        merged = sorted([*a, *b], key=lambda m: m.timestamp)  # stable: rx before tx
    assert any(P.decode(m) and P.decode(m).name == "SIM_TRUTH" for m in merged)  # type: ignore[union-attr]
    mcap = tmp_path / "run.mcap"
    assert write_mcap(iter(merged), mcap) == len(merged)
    assert len(list(read_frames(mcap, ("tx",)))) > 100
    back = tmp_path / "back.log"
    assert main(["convert", str(mcap), str(back), "--rx-only"]) == 0
    assert replay(back, tmp_path / "b.csv") == first
    rows = first.decode().splitlines()
    assert len(rows) > 50 and rows[-1] != rows[1]  # the run moved: not a trivial equality
