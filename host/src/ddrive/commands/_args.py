"""The command line's side of the commands: ``add_command``, argparse types, and the options
several commands have. Loads nothing but argparse (``ddrive --help`` stays fast).

Every numeric option and argument is a ``Number``: a finite number in a documented range
and unit. A range is written here once, or is the DBC's (a signal's or a parameter's range,
read only when the argument is given, so ``--help`` does not load cantools). ``--help``
shows each range (``cli.build_parser`` appends it) and ``docs/cli.md`` is generated from
the same objects (``ddrive.commands._reference``).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeAlias

from ..errors import DdriveError

#: What ``add_subparsers()`` returns (argparse does not export the type).
Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"
Handler = Callable[[argparse.Namespace], int]


def help_texts(func: Callable[..., object]) -> tuple[str, str]:
    """``(help, description)`` of a command, from the docstring of ``func``, which runs it.

    The docstring's first line, in argparse's style (lower case, no full stop), is the
    command's line in ``ddrive --help``; the rest is its description in ``ddrive NAME
    --help`` (argparse refills it, so the docstring's line breaks do not show). A one-line
    docstring is the description too, as a sentence. (``python -OO`` drops docstrings, and
    so these texts.)
    """
    summary, _, rest = (func.__doc__ or "").strip().partition("\n")
    summary = summary.strip()
    return summary, rest.strip() or (f"{capitalized(summary)}." if summary else "")


def capitalized(text: str) -> str:
    """``text`` with its first letter in upper case (the rest as it is)."""
    return text[:1].upper() + text[1:]


def add_command(
    subparsers: Subparsers,
    name: str,
    handler: Handler,
    help: str | None = None,
    description: str | None = None,
) -> argparse.ArgumentParser:
    """Add command ``name``, run by ``handler(args)``, and return its parser. Its texts are
    ``help_texts(handler)``, or ``help`` and ``description`` where given."""
    summary, text = help_texts(handler) if help is None else (help, None)
    parser = subparsers.add_parser(name, help=summary, description=description or text)
    parser.set_defaults(func=handler)
    return parser


def _fmt(value: float) -> str:
    return f"{value:g}"


@dataclass(frozen=True)
class Number:
    """argparse type: a finite number of ``unit`` in ``lo..hi`` (``lo`` excluded when
    ``above``), a whole number when ``whole``. With ``dbc`` (``("signal", MESSAGE,
    SIGNAL)`` or ``("param", NAME)``) the bounds are the DBC's, read when a value is given;
    ``lo``/``hi`` then narrow them (``above=True, dbc=param``: more than the DBC's 0)."""

    unit: str
    lo: float | None = None
    hi: float | None = None
    above: bool = False
    whole: bool = False
    dbc: tuple[str, ...] | None = None

    @property
    def __name__(self) -> str:  # argparse names a type in some of its messages
        return "whole number" if self.whole else "number"

    def bounds(self) -> tuple[float | None, float | None]:
        """``(lo, hi)``, the DBC's where it gives them (narrowed by ``lo``/``hi``)."""
        lo, hi = self.lo, self.hi
        if self.dbc is not None:
            dlo, dhi = _dbc_bounds(self.dbc)
            lo = dlo if lo is None or (dlo is not None and dlo > lo) else lo
            hi = dhi if hi is None or (dhi is not None and dhi < hi) else hi
        return lo, hi

    def range_text(self, resolve: bool = False) -> str:
        """``0 < S <= 3600 s``-style: ``> 0 .. 3600 s``; the DBC's range is named unless
        ``resolve`` (which reads the DBC)."""
        if self.dbc is not None and not resolve:
            where = ".".join(self.dbc[1:])
            text = f"the DBC's {where} range"
            return f"{text}, > 0" if self.above else text
        lo, hi = self.bounds()
        low = "" if lo is None else (f"> {_fmt(lo)}" if self.above else _fmt(lo))
        high = "" if hi is None else _fmt(hi)
        if low and high:
            text = f"{low} and <= {high}" if self.above else f"{low}..{high}"
        elif low:
            text = low if self.above else f">= {low}"
        else:
            text = f"<= {high}" if high else "any"
        return f"{text} {self.unit}".rstrip()

    def __call__(self, text: str) -> float:
        value = parse_number(text, self.whole)
        lo, hi = self.bounds()
        if (lo is not None and (value <= lo if self.above else value < lo)) or (
            hi is not None and value > hi
        ):
            raise argparse.ArgumentTypeError(
                f"{text} is out of range: give {self.range_text(resolve=True)}"
            )
        return int(value) if self.whole else value


def parse_number(text: str, whole: bool = False) -> float:
    """``text`` as a finite number (a whole one if ``whole``), else ``ArgumentTypeError``."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    if whole and value != int(value):
        raise argparse.ArgumentTypeError(f"{text} is not a whole number")
    return value


def _dbc_bounds(dbc: tuple[str, ...]) -> tuple[float | None, float | None]:
    from ..dbc import Protocol

    protocol = Protocol.load()
    if dbc[0] == "param":
        info = protocol.param(dbc[1])
        return info.minimum, info.maximum
    sig = protocol.message(dbc[1]).get_signal_by_name(dbc[2])
    return sig.minimum, sig.maximum


#: The ranges of the options several commands share (one place: docs/cli.md shows them).
SECONDS = Number("s", 0.0, 3600.0, above=True)  # timeouts
DURATION = Number("s", 0.0, 3600.0)  # drive, wheels: 0 sends one stop
RECORD_S = Number("s", 0.0, 86400.0, above=True)  # record, monitor
RATE_HZ = Number("Hz", 1.0, 100.0)
SIDE_M = Number("m", 0.05, 10.0)
HEADING_DEG = Number("deg", -180.0, 180.0)
SPEED = Number("m/s", 0.0, above=True, dbc=("param", "max_linear_speed"))
TURN_SPEED = Number("rad/s", 0.0, above=True, dbc=("param", "max_angular_speed"))
POSITION_M = Number("m", dbc=("signal", "CMD_GOTO", "x"))


def count_of(unit: str, most: int = 100) -> Number:
    """argparse type: a whole number 1..``most`` of ``unit``."""
    return Number(unit, 1, most, whole=True)


def add_timeout_option(
    parser: argparse.ArgumentParser, default: float, help: str, metavar: str | None = None
) -> None:
    """``--timeout`` in seconds (``SECONDS``)."""
    parser.add_argument("--timeout", type=SECONDS, default=default, metavar=metavar, help=help)


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """``--json FILE``: where to write the result as JSON too."""
    parser.add_argument(
        "--json", type=output_file(), metavar="FILE", help="also write the result as JSON to FILE"
    )


def output_file(suffixes: tuple[str, ...] = ()) -> Callable[[str], Path]:
    """argparse type: a file to write, in a directory that exists, not a directory itself,
    ending in one of ``suffixes`` (any if empty). Nothing is created here."""

    def check(text: str) -> Path:
        if not text:
            raise argparse.ArgumentTypeError("an empty file name")
        path = Path(text)
        if path.is_dir() or text.endswith(os.sep):
            raise argparse.ArgumentTypeError(f"{text} is a directory: name a file in it")
        if suffixes and path.suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(
                f"cannot tell the format of {text!r}: end it in {', '.join(suffixes)}"
            )
        parent = path.parent
        if not parent.is_dir():
            raise argparse.ArgumentTypeError(
                f"{text}: directory {parent} does not exist (create it first)"
            )
        return path

    return check


def input_file(text: str) -> Path:
    """argparse type: a regular file that exists and can be read."""
    path = Path(text)
    if not text:
        raise argparse.ArgumentTypeError("an empty file name")
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory, not a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f"{text}: cannot read it (permission denied)")
    return path


class BadInput(DdriveError):  # noqa: N818  (a name a user reads)
    """Input found bad once a command runs, before it sends anything (a robot file that
    does not fit the robot): one ``error:`` line and exit 2, as for a bad argument."""
