"""The command matrix (issue 23): every CLI command that moves or configures the robot, with
e2e_mode OFF and CHECK, in lockstep, each judged by what the robot did: SIM_TRUTH, the
heartbeat, CALIB_STATUS, a parameter read back; never by the command's own report. The
live runs are the interrupt matrix's (test_cli_interrupts.py)."""
from __future__ import annotations

import math
import re

import pytest
from cli_session import Session


def _both_modes(lockstep: bool):
    """Parametrize ``session`` with e2e_mode OFF and CHECK (each CLI process joins the E2E
    profile as a new sender: docs/protocol.md §9)."""
    clock = "lockstep" if lockstep else "live"
    return pytest.mark.parametrize(
        "session",
        [
            pytest.param((lockstep, "OFF"), id=f"{clock}-e2e-off"),
            pytest.param((lockstep, "CHECK"), id=f"{clock}-e2e-check"),
        ],
        indirect=True,
    )


@pytest.fixture
def session(spawn, bus, tmp_path, request):
    lockstep, e2e = request.param
    s = Session(spawn, bus, tmp_path, lockstep=lockstep, e2e=e2e)
    yield s
    s.close()


def _motion(s: Session) -> None:
    """enable, drive, wheels, goto, path, square, disable: each one's effect on SIM_TRUTH."""
    s.ok("enable")
    assert s.state() == "ACTIVE"
    x0, y0, _ = s.truth()
    s.ok("drive", "0.3", "0", "-d", "1")
    x1, y1, _ = s.truth()
    assert math.hypot(x1 - x0, y1 - y0) > 0.15, "drive did not move the robot"
    assert s.at_rest()
    _, _, th1 = s.truth()
    s.ok("wheels", "4", "-4", "-d", "0.5")
    assert s.at_rest()
    _, _, th2 = s.truth()
    assert abs(math.remainder(th2 - th1, math.tau)) > 0.3, "wheels did not turn the robot"
    # goals are in the odometry frame, which is the world's here (no SET_POSE)
    s.ok("goto", "0.5", "0.3", "90")
    x, y, th = s.truth()
    assert math.hypot(x - 0.5, y - 0.3) < 0.02 and abs(math.degrees(th) - 90) < 2.0
    rows = s.tmp / "path.csv"
    rows.write_text("x,y,theta\n0.8,0.3\n0.8,0.6\n0.6,0.6,180\n")
    s.ok("path", str(rows))
    x, y, th = s.truth()
    assert math.hypot(x - 0.6, y - 0.6) < 0.02 and abs(abs(math.degrees(th)) - 180) < 2.0
    limits = s.params(("max_linear_speed", "max_angular_speed"))
    with s.rec.cond:
        s.rec.extent = [x, x, y, y]
    s.ok("square", "0.3")
    s.observe()  # every frame of the square recorded
    e = s.rec.extent
    assert e[1] - e[0] > 0.2 and e[3] - e[2] > 0.2, f"square: SIM_TRUTH spans only {e}"
    assert s.params(("max_linear_speed", "max_angular_speed")) == limits
    s.ok("disable")
    assert s.state() == "IDLE"


def _configuration(s: Session) -> None:
    """param set, configure, calibrate, each read back."""
    s.ok("param", "set", "cmd_timeout", "0.5")
    assert s.params(("cmd_timeout",)) == {"cmd_timeout": pytest.approx(0.5)}
    s.ok("configure", "robots/small.ini")
    assert s.params(("wheel_radius",)) == {"wheel_radius": pytest.approx(0.016)}
    s.ok("configure", "robots/default.ini")
    assert s.params(("wheel_radius",)) == {"wheel_radius": pytest.approx(0.05)}
    before = s.params(("motor_resistance",))
    calibs = len(s.rec.calib_results)
    s.ok("calibrate")
    assert s.state() == "IDLE"  # (observed: the recorder has every frame before it)
    assert s.rec.calib_results[calibs:] == [1], "CALIB_STATUS did not end OK"
    first = s.params(("motor_resistance",))
    assert first != before
    # defect 4: back to back, the second measured a robot still coasting (R -24.6 %, OK)
    s.ok("calibrate")
    assert s.state() == "IDLE"
    assert s.rec.calib_results[calibs:] == [1, 1]
    second = s.params(("motor_resistance",))
    assert abs(second["motor_resistance"] / first["motor_resistance"] - 1) < 0.03


@_both_modes(lockstep=True)
def test_lockstep_every_command(session):
    """One lockstepped session per e2e_mode: the configuration commands, the motion
    commands, then umbmark --apply (which leaves the robot IDLE)."""
    s = session
    _configuration(s)
    _motion(s)
    # defect 4: after goto then disable, calibrate ended DISAGREE
    calibs = len(s.rec.calib_results)
    s.ok("calibrate")
    assert s.state() == "IDLE"
    assert s.rec.calib_results[calibs:] == [1], "calibrate after goto + disable: not OK"
    s.ok("enable")
    r = s.ok("umbmark", "0.3", "--runs", "1", "--apply")
    assert s.state() == "IDLE"
    # the robot holds the track umbmark says it set (on this near-ideal robot E_b may round to
    # 1, so the value itself need not change)
    m = re.search(r"set wheel_separation = ([0-9.]+) m \(was ([0-9.]+) m", r.stdout)
    assert m, r.stdout
    assert s.params(("wheel_separation",))["wheel_separation"] == pytest.approx(float(m[1]), abs=2e-6)
