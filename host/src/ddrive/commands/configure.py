"""``ddrive configure FILE [--dry-run]``: write a robot file's factory configuration."""

from __future__ import annotations

import argparse
from pathlib import Path

from . import connect
from ._args import Subparsers, add_command, add_timeout_option


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "configure", _do_configure)
    parser.add_argument("file", type=Path, metavar="FILE", help="robot file (INI)")
    parser.add_argument(
        "--dry-run", action="store_true", help="only print the differences; write nothing"
    )
    add_timeout_option(parser, 1.0, "seconds per PARAM_RESPONSE (default: 1)")


def _do_configure(args: argparse.Namespace) -> int:
    """write a robot file's factory configuration to the robot and save it

    Compute FILE's factory configuration of the firmware (geometry, encoder, motor constants,
    current limit, undervoltage trip, speed gains and limits: docs/robots.md; computed by
    `ddrive-sim --print-factory`), print what differs from the robot's parameters, write
    those and SAVE. The robot must be IDLE; all or nothing.
    """
    from ..configure import differences, factory_config

    wanted = factory_config(args.file)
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
        robot.configure({c.name: c.new for c in changes}, save=True, timeout=args.timeout)
        print(f"wrote {len(changes)} parameter(s) and saved them")
    return 0
