"""Calibration (docs/calibration.md): from the default robot's motor constants on every
robot of robots/ (the commissioning case), and the runs it must refuse.

The commissioning runs are tools/bench/fig12_calibration.py's deterministic replays (the
bench reports the same figures); `ddrive calibrate` over vcan0 is tested in
tests/integration/test_calibration.py.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest
from conftest import ROOT

sys.path.insert(0, str(ROOT / "tools" / "bench"))
import fig11_robots as f11
import fig12_calibration as f12
from common import Ctx, param_write

OK, ABORTED, NO_TURN, BATTERY = 1, 2, 4, 5
CALIBRATION_FAILED = 32
IDLE = 1
DEFAULT = ROOT / "robots" / "default.ini"


@pytest.fixture
def ctx(tmp_path: Path) -> Ctx:
    return Ctx(tmp_path)


@pytest.mark.parametrize("robot", f11.IDEAL, ids=[p.stem for p in f11.IDEAL])
def test_calibration_from_default_constants_meets_the_robot_file(ctx: Ctx, robot: Path) -> None:
    wrong, true = f12.default_constants(), f12.truth(robot)
    cal = f12.calibrate(ctx, robot, wrong, f"cal-{robot.stem}")
    assert cal["result"] == OK, cal["status"][-3:]
    got = cal["values"]
    for k in ("motor_resistance", "motor_back_emf"):
        assert got[k] == pytest.approx(true[k], rel=0.03), (k, got, true)
    assert cal["state_end"] == IDLE and cal["faults"] == 0
    assert not cal["warnings_end"] & CALIBRATION_FAILED
    assert cal["wander_m"] <= 0.020, cal["wander_m"]
    pre = [param_write(k, v) for k, v in got.items()]
    tr = f11.tracking(ctx, robot, pre=pre, name=f"track-cal-{robot.stem}")
    assert tr["v"] == pytest.approx(0.4, rel=0.02)
    assert tr["omega"] == pytest.approx(1.0, rel=0.02)
    assert tr["faults"] == 0
    st = f12.step_with(ctx, robot, got, f"step-cal-{robot.stem}")
    assert st["rise_s"] <= 1.3 * st["bound_s"], st
    assert st["overshoot"] <= 0.05, st
    assert st["faults"] == 0


def _kept(cal: dict, start: dict[str, float]) -> None:
    for k, v in start.items():
        assert cal["values"][k] == pytest.approx(v, rel=1e-4), (k, cal["values"], start)


@pytest.mark.parametrize("fault", ["wheel-stall-left@0", "encoder-dead-left@0"])
def test_calibration_with_a_wheel_that_does_not_turn_fails_and_keeps_the_values(ctx: Ctx, fault: str) -> None:
    start = f12.truth(DEFAULT)
    cal = f12.calibrate(ctx, DEFAULT, None, f"cal-{fault.split('@')[0]}", extra=["--fault", fault])
    # either the calibration saw it (NO_TURN, CALIBRATION_FAILED) or the safety checks
    # did first (a fault: aborted)
    assert cal["result"] in (NO_TURN, ABORTED), cal["status"][-3:]
    if cal["result"] == NO_TURN:
        assert cal["warnings_end"] & CALIBRATION_FAILED
        assert cal["status"][-1]["side"] == 1  # left
    _kept(cal, start)


def test_calibration_on_a_sagging_battery_fails_and_keeps_the_values(ctx: Ctx) -> None:
    start = f12.truth(DEFAULT)
    # 9.8 V: above the 9 V undervoltage trip (no fault) but below 9/8 of it
    cal = f12.calibrate(ctx, DEFAULT, None, "cal-sag", extra=["--fault", "battery-sag@1.0:9.8"])
    assert cal["result"] == BATTERY, cal["status"][-3:]
    assert cal["warnings_end"] & CALIBRATION_FAILED
    assert cal["faults"] == 0 and cal["state_end"] == IDLE
    _kept(cal, start)


@pytest.mark.parametrize("how", ["estop", "disable"])
def test_calibration_aborted_midway_keeps_the_old_values(ctx: Ctx, how: str) -> None:
    wrong = f12.default_constants()
    heavy = ROOT / "robots" / "heavy.ini"
    kw = {"estop_at": 3.0} if how == "estop" else {"disable_at": 3.0}
    cal = f12.calibrate(ctx, heavy, wrong, f"cal-{how}", **kw)
    assert cal["result"] == ABORTED, cal["status"][-3:]
    assert cal["state_end"] == (4 if how == "estop" else IDLE)
    _kept(cal, wrong)
