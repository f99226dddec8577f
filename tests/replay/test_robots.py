"""Any robot: every robot file of robots/ configures plant and firmware through
`ddrive-sim --robot FILE` alone (docs/robots.md).

The runs are tools/bench/fig11_robots.py's deterministic replays (the bench
reports the same figures); here each robot must meet the bounds.
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import BUILD, ROOT

sys.path.insert(0, str(ROOT / "tools" / "bench"))
import fig11_robots as robots
from common import Ctx

SIM = BUILD / "ddrive-sim"


@pytest.fixture
def ctx(tmp_path: Path) -> Ctx:
    return Ctx(tmp_path)


@pytest.mark.parametrize("robot", robots.IDEAL, ids=[p.stem for p in robots.IDEAL])
def test_robot_tracks_velocity_within_2_percent(ctx: Ctx, robot: Path) -> None:
    tr = robots.tracking(ctx, robot)
    assert tr["v"] == pytest.approx(0.4, rel=0.02)
    assert tr["omega"] == pytest.approx(1.0, rel=0.02)
    assert tr["faults"] == 0


@pytest.mark.parametrize("robot", robots.IDEAL, ids=[p.stem for p in robots.IDEAL])
def test_robot_wheel_step_near_its_current_limit_bound(ctx: Ctx, robot: Path) -> None:
    st = robots.step(ctx, robot, robots.factory(robot))
    assert st["rise_s"] <= 1.3 * st["bound_s"], st
    assert st["overshoot"] <= 0.05, st
    assert st["mean_err"] <= 0.01, st
    assert st["faults"] == 0


@pytest.mark.parametrize("robot", robots.IDEAL, ids=[p.stem for p in robots.IDEAL])
def test_robot_square_odometry_against_truth(ctx: Ctx, robot: Path) -> None:
    sq = robots.square(ctx, robot)
    assert sq["pos_m"] <= 0.010, sq
    assert math.degrees(sq["heading_rad"]) <= 0.1, sq
    assert sq["faults"] == 0


def test_shipped_robots_differ_widely() -> None:
    figs = {p.stem: robots.factory(p) for p in robots.IDEAL}
    assert {"default", "heavy", "small"} <= set(figs)
    volts = {k: v["figures"]["stall_current_a"] * v["params"]["motor_resistance"] for k, v in figs.items()}
    assert volts["heavy"] > 20 and volts["small"] < 8  # 24 V and a 2-cell 7.4 V battery
    assert figs["small"]["params"]["encoder_cpr"] > 10 * figs["default"]["params"]["encoder_cpr"]


@pytest.mark.parametrize("text, where", [
    ("[encoder]\ncounts_per_motor_rev = 100000\n", ":2: [encoder] counts_per_motor_rev: "),
    ("[firmware]\ncurrent_limit_a = 9\n", ":2: [firmware] current_limit_a: 9 A is above the stall current"),
    ("[battery]\nvoltage_v = 24\n[firmware]\nundervoltage_trip_v = 30\n",
     ":4: [firmware] undervoltage_trip_v: 30 V is not below [battery] voltage_v"),
])
def test_impossible_firmware_values_rejected_with_file_line_key(tmp_path: Path, text: str, where: str) -> None:
    bad = tmp_path / "bad.ini"
    bad.write_text(text)
    r = subprocess.run([SIM, "--robot", bad, "--print-factory"], capture_output=True, text=True, timeout=60,
                       check=False)
    assert r.returncode == 2
    assert f"{bad}{where}" in r.stderr
