"""tests/support/candump.py: python-can's candump -L lines, read back exactly by python-can
and by ddrive-sim --replay (sim/replay.c), times to the microsecond."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "build" / "rel" / "ddrive-sim"
sys.path.insert(0, str(ROOT / "tests" / "support"))

import candump

LINE = re.compile(r"^\(\d+\.\d{6}\) vcan0 [0-9A-F]{3}#(?:[0-9A-F]{2})* R$")
T0_US = 1_700_000_000 * 1_000_000


def test_a_line_is_candump_L_with_upper_case_hex():
    assert candump.line(1.5, 0x22, b"\x01\xab") == "(1.500000) vcan0 022#01AB R"
    assert candump.line(0.0, 0x7FF, b"") == "(0.000000) vcan0 7FF# R"


def test_whole_microseconds_at_an_epoch_time_write_and_read_back_exactly(tmp_path):
    # every microsecond offset in a window, at the epoch the tests and benchmarks use
    us = [T0_US + k for k in range(0, 2_000_000, 997)] + [T0_US + 999_999, (1 << 31) * 1_000_000 - 1]
    frames = [(u / 1e6, 0x24, bytes([k % 256])) for k, u in enumerate(us)]
    log = candump.write(tmp_path / "t.log", frames)
    text = log.read_text().splitlines()
    assert all(LINE.match(s) for s in text), text[:3]
    assert [s[1:s.index(")")] for s in text] == [f"{u // 1_000_000}.{u % 1_000_000:06d}" for u in us]
    back = candump.read(log)
    assert [(round(t * 1e6), i, d) for t, i, d in back] == [(u, i, d) for u, (_, i, d) in zip(us, frames)]


def test_ddrive_sim_replays_the_helpers_log_as_a_hand_written_candump_log(tmp_path):
    """The helper's lines (with python-can's ' R') and candump's own (without) drive the
    simulator identically: the same --log CSV and --tx-log, byte for byte."""
    # SET_STATE ENABLE and CMD_VELOCITY with their E2E bytes zero (e2e_mode OFF, the default)
    frames = [(1700000000.0, 0x22, b"\x01\x00\x00")]
    frames += [(1700000000.05 + k * 0.02, 0x24, bytes([0xF4, 0x01, k % 256, 0x00, 0x00, 0x00]))
               for k in range(100)]
    ours = candump.write(tmp_path / "ours.log", frames)
    plain = tmp_path / "plain.log"
    plain.write_text("".join(f"({t:.6f}) vcan0 {i:03X}#{d.hex().upper()}\n" for t, i, d in frames))
    out = {}
    for log in (ours, plain):
        csv, tx = tmp_path / f"{log.stem}.csv", tmp_path / f"{log.stem}.tx"
        subprocess.run([SIM, "--replay", log, "--speed", "0", "--duration", "2.5", "--log", csv,
                        "--tx-log", tx], check=True, timeout=120, capture_output=True)
        out[log.stem] = (csv.read_bytes(), tx.read_bytes())
    assert out["ours"] == out["plain"]
    rows = out["ours"][0].decode().splitlines()
    assert len(rows) > 100 and float(rows[-1].split(",")[1]) != 0.0  # it ran, and it moved
    assert candump.read(tmp_path / "ours.tx")  # the simulator's own log reads back
