"""``ddrive param list | get NAME | set NAME VALUE | save | defaults``, in physical units."""

from __future__ import annotations

import argparse

from . import connect
from ._args import Handler, Subparsers, add_command, add_timeout_option


def add_subparser(subparsers: Subparsers) -> None:
    parser = subparsers.add_parser(
        "param",
        help="read and write parameters by name, in physical units",
        description="Parameters by name (the DBC's index value table), in the units the "
        "DBC gives each one. The robot's refusals (OUT_OF_RANGE, READ_ONLY, ...) are errors.",
    )
    ops = parser.add_subparsers(title="operations", dest="op", metavar="OP")
    ops.required = True

    def op(name: str, func: Handler) -> argparse.ArgumentParser:
        sub = add_command(ops, name, func)
        add_timeout_option(
            sub, 1.0, "seconds to wait for each PARAM_RESPONSE (default: %(default)s)"
        )
        return sub

    op("list", _do_list)
    op("get", _do_get).add_argument("name", metavar="NAME")
    put = op("set", _do_set)
    put.add_argument("name", metavar="NAME")
    put.add_argument("value", metavar="VALUE", help="a number in the unit, or a name (COAST)")
    op("save", _do_save)
    op("defaults", _do_defaults)


def _format(name: str, value: float, fmt: str) -> str:
    if name == "firmware_version":  # docs/firmware.md §7: major << 16 | minor << 8 | patch
        raw = round(value)
        return f"{raw >> 16}.{(raw >> 8) & 0xFF}.{raw & 0xFF} (0x{raw:06x})"
    return fmt


def _do_list(args: argparse.Namespace) -> int:
    """read every parameter"""
    with connect(args) as robot:
        values = robot.param_list(args.timeout)
        infos = robot.params
    width = max(len(n) for n in values)
    for name, value in values.items():
        info = infos[name]
        print(f"{info.index:3d}  {name:<{width}}  {_format(name, value, info.format(value))}")
    return 0


def _do_get(args: argparse.Namespace) -> int:
    """read one parameter"""
    with connect(args) as robot:
        info = robot.protocol.param(args.name)
        value = robot.param_get(args.name, args.timeout)
    print(f"{info.name} = {_format(info.name, value, info.format(value))}")
    return 0


def _do_set(args: argparse.Namespace) -> int:
    """write one parameter (in force at once; `param save` keeps it)"""
    with connect(args) as robot:
        info = robot.protocol.param(args.name)
        value = robot.param_set(args.name, info.parse(args.value), args.timeout)
    print(f"{info.name} = {_format(info.name, value, info.format(value))}")
    return 0


def _do_save(args: argparse.Namespace) -> int:
    """store the parameters in NVM"""
    with connect(args) as robot:
        robot.param_save(args.timeout)
    print(f"node {args.node}: parameters saved to NVM")
    return 0


def _do_defaults(args: argparse.Namespace) -> int:
    """load the default parameters (not saved)"""
    with connect(args) as robot:
        robot.param_defaults(args.timeout)
    print(f"node {args.node}: defaults loaded (`ddrive param save` to keep them)")
    return 0
