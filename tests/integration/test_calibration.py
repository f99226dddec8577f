"""`ddrive calibrate` over vcan0 (docs/calibration.md): it prints the motor constants before
and after, saves them with --save, and is refused outside IDLE.

The commissioning runs on every robot, and the runs calibration must refuse, are bus-free
replays: tests/replay/test_calibration.py.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import CHANNEL, ROOT
from simbus import wait_for

sys.path.insert(0, str(ROOT / "tools" / "bench"))
import fig12_calibration as f12

IDLE = 1


def test_ddrive_calibrate_over_vcan_prints_before_and_after_and_saves(sim, bus, tmp_path: Path) -> None:
    nvm = tmp_path / "store.nvm"
    sim("--robot", str(ROOT / "robots" / "heavy.ini"), nvm=nvm)
    ddrive = str(ROOT / ".venv" / "bin" / "ddrive")

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([ddrive, "-c", CHANNEL, *args], capture_output=True, text=True,
                              timeout=300, cwd=ROOT, check=False)

    for k, v in f12.default_constants().items():
        assert run("param", "set", k, f"{v:g}").returncode == 0
    r = run("calibrate", "--save")
    assert r.returncode == 0, r.stderr
    true = f12.truth(ROOT / "robots" / "heavy.ini")
    lines = {ln.split()[0]: ln.split() for ln in r.stdout.splitlines() if ln.split()}
    for k in ("motor_resistance", "motor_back_emf"):
        assert float(lines[k][2]) == pytest.approx(true[k], rel=0.03), r.stdout
    assert "saved" in r.stdout
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == IDLE, fresh=True, timeout=120)
    # not from ACTIVE: refused with a message
    assert run("enable").returncode == 0
    r = run("calibrate")
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode != 0 and last.startswith("error:") and "only IDLE can calibrate" in last, r.stderr
    assert "Traceback" not in r.stderr
