"""The command line's side of the commands: ``add_command``, argparse types, and the options
several commands have. Loads nothing but argparse (``ddrive --help`` stays fast)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import TypeAlias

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


def add_timeout_option(
    parser: argparse.ArgumentParser, default: float, help: str, metavar: str | None = None
) -> None:
    """``--timeout`` in seconds (a number > 0)."""
    parser.add_argument(
        "--timeout", type=positive_float, default=default, metavar=metavar, help=help
    )


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """``--json FILE``: where to write the result as JSON too."""
    parser.add_argument(
        "--json", type=Path, metavar="FILE", help="also write the result as JSON to FILE"
    )


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text} is not > 0")
    return value


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is negative")
    return value


def count_of(unit: str) -> Callable[[str], int]:
    """argparse type: a whole number >= 1 of ``unit`` (``give at least 1 lap``)."""

    def count(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"give at least 1 {unit}")
        return value

    return count


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    return value
