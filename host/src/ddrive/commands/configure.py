"""``ddrive configure FILE [--dry-run]``: write a robot file's factory configuration."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from . import connect
from ._args import BadInput, Subparsers, add_command, add_timeout_option, input_file

if TYPE_CHECKING:
    from ..robot import Robot

#: The undervoltage fault clears this far above its trip (docs/robots.md §3): a trip
#: closer than this below the battery the robot measures would fault at once, for good.
TRIP_MARGIN_V = 0.5


def robot_file(text: str) -> Path:
    """argparse type: a robot file (INI text) that exists and can be read."""
    path = input_file(text)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text}: {exc.strerror}") from None
    try:
        if b"\0" in data:
            raise UnicodeError
        data.decode("utf-8")
    except UnicodeError:
        raise argparse.ArgumentTypeError(
            f"{text}: a binary file, not a robot file (INI text: docs/robots.md)"
        ) from None
    return path


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "configure", _do_configure)
    parser.add_argument("file", type=robot_file, metavar="FILE", help="robot file (INI)")
    parser.add_argument(
        "--dry-run", action="store_true", help="only print the differences; write nothing"
    )
    add_timeout_option(parser, 1.0, "seconds per PARAM_RESPONSE (default: %(default)s)")


def check_fits(robot: Robot, file: Path, wanted: dict[str, float], timeout: float) -> None:
    """Refuse (nothing written) what the robot cannot take: any state but IDLE (saying the
    way out, which works from that state), or an undervoltage trip at or above what its
    battery measures less ``TRIP_MARGIN_V`` (the robot would fault at once)."""
    from ..errors import StateError

    hb = robot.wait_heartbeat(timeout)  # a fresh one: the state now
    if hb.state == "FAULT" and "UNDERVOLTAGE" in hb.faults:
        raise StateError(
            f"node {robot.node_id} is in FAULT (UNDERVOLTAGE): configure needs IDLE; lower the "
            "trip below the battery first (`ddrive param set undervoltage_trip V`), then "
            "`ddrive clear`; nothing was written",
            hb.state,
            hb.faults,
        )
    if hb.state != "IDLE":
        hint = "`ddrive disable`" if hb.state == "ACTIVE" else "`ddrive clear`"
        raise StateError(
            f"node {robot.node_id} is {hb.state}: configure needs IDLE ({hint} first); "
            "nothing was written",
            hb.state,
            hb.faults,
        )
    trip = wanted.get("undervoltage_trip")
    if trip is not None:
        robot.wait_for(lambda r: r.power is not None, timeout, "POWER_STATE (the battery)")
        power = robot.power
        assert power is not None
        battery = power.battery_voltage
        if trip > battery - TRIP_MARGIN_V:
            raise BadInput(
                f"{file} sets undervoltage_trip {trip:g} V, but node {robot.node_id}'s battery "
                f"measures {battery:.2f} V: the robot would fault at once (the trip must be "
                f"at least {TRIP_MARGIN_V:g} V below it); is this the robot's file? nothing "
                "was written"
            )


def write_checked(
    robot: Robot, values: dict[str, float], timeout: float
) -> None:
    """Write ``values``, read every one back right before SAVE, and SAVE only if all are
    as written; else put the previous values back (another command wrote meanwhile) and
    raise, nothing saved."""
    from ..errors import DdriveError

    infos = robot.params
    old = robot.configure(values, save=False, timeout=timeout)
    back = {name: robot.param_get(name, timeout) for name in values}
    changed = [
        name
        for name, value in values.items()
        if round(back[name] / infos[name].scale) != round(value / infos[name].scale)
    ]
    if changed:
        robot.configure(old, save=False, timeout=timeout)
        first = changed[0]
        raise DdriveError(
            f"{first} reads back {infos[first].format(back[first])}, not the "
            f"{infos[first].format(values[first])} written: another command is writing to "
            f"node {robot.node_id}; the previous values are back, nothing was saved"
        )
    robot.param_save(timeout)


def _do_configure(args: argparse.Namespace) -> int:
    """write a robot file's factory configuration to the robot and save it

    Compute FILE's factory configuration of the firmware (geometry, encoder, motor constants,
    current limit, undervoltage trip, speed gains and limits: docs/robots.md; computed by
    `ddrive-sim --print-factory`), print what differs from the robot's parameters, check it
    against the robot (IDLE; an undervoltage trip below the battery it measures), write
    those, read them back and SAVE. All or nothing: a refusal writes nothing, a read-back
    that differs puts the previous values back.
    """
    from ..configure import RobotFileError, differences, factory_config

    try:
        wanted = factory_config(args.file)
    except RobotFileError as exc:
        raise BadInput(str(exc)) from exc
    with connect(args) as robot:
        infos = robot.params
        current = {name: robot.param_get(name, args.timeout) for name in wanted}
        changes = differences(current, wanted, {n: infos[n].scale for n in wanted})
        if not changes:
            print(f"{args.file}: the robot already has this configuration")
            return 0
        width = max(len(c.name) for c in changes)
        print(f"{'parameter':<{width}}  {'robot':>12}  {'file':>12}")
        for c in changes:
            info = infos[c.name]
            print(f"{c.name:<{width}}  {info.format(c.now):>12}  {info.format(c.new):>12}")
        if args.dry_run:
            print(f"dry run: {len(changes)} parameter(s) would change; nothing written")
            return 0
        check_fits(robot, args.file, wanted, max(args.timeout, 1.0))
        write_checked(robot, {c.name: c.new for c in changes}, args.timeout)
        print(f"wrote {len(changes)} parameter(s), read them back and saved them")
    return 0
