"""``ddrive calibrate [--save]``: the firmware measures its motors and tunes its speed loops."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from . import connect, progress
from ._args import Subparsers, add_command, add_timeout_option

if TYPE_CHECKING:
    from ..robot import Robot

#: A wheel slower than this (rad/s) in ``STILL_FRAMES`` WHEEL_STATEs in a row is still. The
#: firmware refuses only above 0.3 rad/s (NOT_STILL, docs/calibration.md §4); a robot
#: still coasting below that (the end of a calibration, a goto) spoils the measurement.
STILL_RAD_S = 0.05
STILL_FRAMES = 5
#: Seconds a robot has to come to rest before the calibration is refused.
STILL_TIMEOUT_S = 5.0


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "calibrate", _do_calibrate)
    parser.add_argument("--save", action="store_true", help="SAVE the new values to NVM")
    add_timeout_option(parser, 60.0, "seconds to wait (default: %(default)s)")


def _table(before: dict[str, float], after: dict[str, float]) -> str:
    rows = [f"{'parameter':<18} {'before':>12} {'after':>12} {'change':>9}"]
    for k, b in before.items():
        a = after[k]
        change = f"{(a / b - 1) * 100:+.1f} %" if b else "-"
        rows.append(f"{k:<18} {b:>12.6g} {a:>12.6g} {change:>9}")
    return "\n".join(rows)


def wait_still(robot: Robot, timeout: float = STILL_TIMEOUT_S) -> None:
    """Return once both wheels have been still (``STILL_RAD_S``) for ``STILL_FRAMES``
    fresh WHEEL_STATEs; ``StateError`` (nothing sent) if they are not within ``timeout``."""
    from ..errors import NoResponse, StateError
    from ..telemetry import Wheels

    run = 0

    def count(_name: str, value: object) -> None:
        nonlocal run
        if isinstance(value, Wheels):
            still = max(abs(value.left_speed), abs(value.right_speed)) < STILL_RAD_S
            run = run + 1 if still else 0

    robot.add_listener(count)
    try:
        robot.wait_for(lambda _r: run >= STILL_FRAMES, timeout, "the wheels to be still")
    except NoResponse:
        w = robot.wheels
        speeds = "no WHEEL_STATE" if w is None else (
            f"wheels at {w.left_speed:.2f} and {w.right_speed:.2f} rad/s"
        )
        raise StateError(
            f"node {robot.node_id} is not still after {timeout:g} s ({speeds}): a calibration "
            "needs the robot at rest (NOT_STILL); nothing was sent"
        ) from None
    finally:
        robot.remove_listener(count)


def abort(robot: Robot, before: dict[str, float]) -> None:
    """End a calibration that is running (DISABLE aborts it: docs/calibration.md §1) and
    put back any of ``before`` the robot no longer has."""
    import contextlib

    from ..errors import DdriveError

    with contextlib.suppress(DdriveError):
        hb = robot.heartbeat
        if hb is not None and hb.state == "CALIBRATING":
            robot.disable()
    for name, value in before.items():
        with contextlib.suppress(DdriveError):
            if robot.param_get(name) != value:
                robot.param_set(name, value)


def _do_calibrate(args: argparse.Namespace) -> int:
    """measure the motors and set motor_resistance, motor_back_emf and the speed gains

    Wait until the robot is still (else refuse: NOT_STILL), then SET_STATE CALIBRATE (the
    robot must be IDLE, with room to spin in place): the firmware measures each motor's
    resistance and back-EMF constant and the mechanical time constant, sets
    motor_resistance, motor_back_emf, speed_kp and speed_ki for control_bandwidth, and
    returns to IDLE (docs/calibration.md). Prints the values before and after; --save
    stores them in NVM. Exit 1 when the robot reports a result it cannot trust (the old
    values stay). Interrupted (Ctrl-C, SIGTERM, SIGHUP), it aborts the run with DISABLE
    and keeps the old values.
    """
    from ..errors import CalibrationError
    from ..robot import CALIBRATED
    from ..telemetry import Calibration, CalibStatus

    with progress("calibrating", 100.0, unit="%") as update, connect(args) as robot:

        def show(st: CalibStatus) -> None:
            update(float(st.progress), f"calibrating: {st.step.lower()}")

        wait_still(robot)
        before = {k: robot.param_get(k) for k in CALIBRATED}
        try:
            cal = robot.calibrate(timeout=args.timeout, progress=show, save=args.save)
        except CalibrationError as exc:
            failed = exc.calibration
            assert isinstance(failed, Calibration)
            print(_table(failed.before, failed.after))
            raise
        except BaseException:
            abort(robot, before)
            raise
        update(100.0, "calibrated")
    print(_table(cal.before, cal.after))
    print("saved to NVM" if args.save else "not saved: `ddrive param save` keeps them")
    return 0
