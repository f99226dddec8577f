"""``ddrive calibrate [--save]``: the firmware measures its motors and tunes its speed loops."""

from __future__ import annotations

import argparse

from . import connect, progress
from ._args import Subparsers, add_command, add_timeout_option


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


def _do_calibrate(args: argparse.Namespace) -> int:
    """measure the motors and set motor_resistance, motor_back_emf and the speed gains

    SET_STATE CALIBRATE (the robot must be IDLE, with room to spin in place): the firmware
    measures each motor's resistance and back-EMF constant and the mechanical time constant,
    sets motor_resistance, motor_back_emf, speed_kp and speed_ki for control_bandwidth, and
    returns to IDLE (docs/calibration.md). Prints the values before and after; --save stores
    them in NVM. Exit 1 when the robot reports a result it cannot trust (the old values stay).
    """
    from ..errors import CalibrationError
    from ..telemetry import Calibration, CalibStatus

    with progress("calibrating", 100.0, unit="%") as update, connect(args) as robot:

        def show(st: CalibStatus) -> None:
            update(float(st.progress), f"calibrating: {st.step.lower()}")

        try:
            cal = robot.calibrate(timeout=args.timeout, progress=show, save=args.save)
        except CalibrationError as exc:
            failed = exc.calibration
            assert isinstance(failed, Calibration)
            print(_table(failed.before, failed.after))
            raise
        update(100.0, "calibrated")
    print(_table(cal.before, cal.after))
    print("saved to NVM" if args.save else "not saved: `ddrive param save` keeps them")
    return 0
