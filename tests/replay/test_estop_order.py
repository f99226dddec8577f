"""Frames of one step reach the firmware in bus order, ESTOPs among them (issue 22,
defect 10; docs/simulator.md §1): a replayed CLEAR_FAULTS then ESTOP within one step
ends in ESTOP, ESTOP then CLEAR_FAULTS in IDLE. (The replay path kept bus order
before the fix too; the live and lockstep paths did not: tests/integration/test_estop.py.)"""
from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import pytest
from conftest import BUILD

SIM = BUILD / "ddrive-sim"
IDLE, ESTOP = 1, 4
NODE = 1
ESTOP_ID, CLEAR_ID = NODE << 5 | 0x00, NODE << 5 | 0x03


def run(tmp_path: Path, pair: list[int]) -> dict[int, int]:
    """A broadcast ESTOP at 0 s (the log's time origin) and node 1's at 0.1 s, then the
    pair at 0.5 s (one timestamp: one step); the state by ms of each --log row."""
    log = tmp_path / "in.log"
    lines = ["(0.000000) vcan0 000#", "(0.100000) vcan0 %03X#" % ESTOP_ID]
    lines += ["(0.500000) vcan0 %03X#" % i for i in pair]
    log.write_text("\n".join(lines) + "\n")
    out = tmp_path / "run.csv"
    subprocess.run([SIM, "--replay", log, "--speed", "0", "--duration", "0.6", "--log", out],
                   check=True, timeout=60)
    rows = list(csv.DictReader(out.open()))
    return {round(float(r["t"]) * 1000): int(r["state"]) for r in rows}


@pytest.mark.parametrize(("pair", "state"), [([CLEAR_ID, ESTOP_ID], ESTOP), ([ESTOP_ID, CLEAR_ID], IDLE)],
                         ids=["clear-then-estop", "estop-then-clear"])
def test_replay_pair_in_one_step_obeyed_in_bus_order(tmp_path: Path, pair: list[int], state: int) -> None:
    states = run(tmp_path, pair)
    last = max(states)
    assert states[400] == ESTOP
    assert states[last] == state
