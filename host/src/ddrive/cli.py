"""The ``ddrive`` command line: global options, one module per subcommand, error handling.

Each module in ``ddrive.commands`` (the CLI commands) has ``add_subparser(subparsers)`` (the
layout of cantools' ``subparsers/``). Only argparse loads before a subcommand runs, so
``ddrive --help`` stays fast; python-can, cantools, rich and matplotlib load inside the
subcommand that needs them.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import signal
import sys
import threading
import traceback
import typing
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType

from . import __version__
from .errors import DdriveError

#: Subcommand modules, in the order ``--help`` lists them.
SUBCOMMANDS = (
    "status",
    "calibrate",
    "monitor",
    "enable",
    "disable",
    "estop",
    "clear",
    "drive",
    "wheels",
    "square",
    "goto",
    "path",
    "umbmark",
    "configure",
    "param",
    "record",
    "plot",
    "convert",
    "foxglove",
    "campaign",
)


#: What argparse takes for a negative number rather than an option: also ``-inf``,
#: ``-nan`` and ``-1e9``, which a range check then refuses (``goto 0 0 -inf`` is not
#: ``-i nf``).
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)(e[+-]?\d+)?$|^-(inf|infinity|nan)$", re.I)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``ddrive goto: error: ...``; ``--help`` has the
    usage), and negative numbers that look like numbers (``NEGATIVE_NUMBER``)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = NEGATIVE_NUMBER

    def _parse_optional(self, arg_string: str) -> typing.Any:
        # argparse tries option prefixes (-i) before negative numbers: numbers first
        if NEGATIVE_NUMBER.match(arg_string) and not self._has_negative_number_optionals:
            return None
        return super()._parse_optional(arg_string)

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def node_id(text: str) -> int:
    """argparse type: a robot node id, 1..62."""
    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a node id (1..62)") from None
    if not 1 <= value <= 62:
        raise argparse.ArgumentTypeError(f"node id {value} is out of range: use 1..62")
    return value


def port_number(text: str) -> int:
    """A TCP port 1..65535 (``--port``)."""
    if not text.isdigit() or not 1 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port (1..65535)")
    return int(text)


def _add_global_options(parser: argparse.ArgumentParser, top: bool) -> None:
    """``-i -c --host --port -n --lockstep --debug``. Below the top level they default to
    "not given", so that they may also follow the command (``ddrive plot run.blf -o run.png
    -n 2``)."""

    def default(value: object) -> object:
        return value if top else argparse.SUPPRESS

    group = parser.add_argument_group("bus and robot") if not top else parser
    group.add_argument(
        "-i",
        "--interface",
        default=default("socketcan"),
        help="python-can interface (default: socketcan; 'virtual' for tests)",
    )
    group.add_argument(
        "-c", "--channel", default=default("vcan0"), help="CAN channel (default: vcan0)"
    )
    group.add_argument(
        "--host", default=default(None), help="-i socketcand: the server (default 127.0.0.1)"
    )
    group.add_argument(
        "--port", type=port_number, default=default(None), help="-i socketcand: the server's port"
    )
    group.add_argument(
        "-n", "--node", type=node_id, default=default(1), help="robot node id 1..62 (default: 1)"
    )
    group.add_argument(
        "--lockstep",
        action="store_true",
        default=default(False),
        help="the simulator runs with --lockstep: every sleep, period and timeout "
        "is simulated time, granted with SIM_STEP (docs/lockstep.md)",
    )
    group.add_argument(
        "--debug",
        action="store_true",
        default=default(False),
        help="debug logging, and a traceback on errors",
    )


def _subparsers_of(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """The parsers of ``parser``'s subcommands (argparse has no public way to walk them)."""
    found: list[argparse.ArgumentParser] = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                if sub not in found:
                    found.append(sub)
    return found


def build_parser() -> argparse.ArgumentParser:
    """The full ``ddrive`` argument parser."""
    parser = Parser(
        prog="ddrive",
        description="Talk to a ddrive robot base over CAN (python-can + cantools).",
        epilog="The DBC is read from $DDRIVE_DBC, the installed package or the "
        "repository's proto/ddrive.dbc.",
    )
    _add_global_options(parser, top=True)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in SUBCOMMANDS:
        module = importlib.import_module(f".commands.{name}", __package__)
        module.add_subparser(subparsers)
    todo = _subparsers_of(parser)
    while todo:
        sub = todo.pop()
        _add_global_options(sub, top=False)
        _show_ranges(sub)
        todo.extend(_subparsers_of(sub))
    return parser


def _show_ranges(parser: argparse.ArgumentParser) -> None:
    """Each numeric option's help ends with its range (``_args.Number``)."""
    from .commands._args import Number

    for action in parser._actions:
        if isinstance(action.type, Number) and action.help is not argparse.SUPPRESS:
            rng = f"range {action.type.range_text()}".replace("%", "%%")
            action.help = f"{action.help}; {rng}" if action.help else rng


#: The signals a terminal (or a supervisor) sends to end a program. Each one gets the
#: clean-up of Ctrl-C: the robot stopped, goals and calibration ended, temporary
#: parameters restored (docs/host.md "Interrupting a command"); exit 128 + the signal.
END_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(KeyboardInterrupt):
    """A SIGTERM or SIGHUP, raised like Ctrl-C's KeyboardInterrupt so that the same
    ``finally`` blocks clean up; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def _signals_interrupt() -> Iterator[list[int]]:
    """Turn SIGINT, SIGTERM and SIGHUP into ``Interrupted`` in the main thread; yields the
    list of signals received. A second signal during the clean-up of the first is noted
    and ignored, so that the clean-up finishes (a stopped robot, restored parameters)."""
    got: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield got
        return

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        got.append(signum)
        if len(got) == 1:
            raise Interrupted(signum)

    old = {}
    for sig in END_SIGNALS:
        try:
            old[sig] = signal.signal(sig, on_signal)
        except (OSError, ValueError):  # a signal this platform does not have
            continue
    try:
        yield got
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def describe(exc: BaseException) -> str:
    """One line saying what went wrong."""
    if isinstance(exc, DdriveError):
        return str(exc)
    if isinstance(exc, OSError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror}"
    return str(exc) or type(exc).__name__


def _refusal(exc: BaseException) -> bool:
    """A request refused before anything was sent: bad input found late (a robot file
    against the robot), another command holding the node (exit 2, as bad arguments)."""
    from .commands._args import BadInput
    from .errors import NodeBusy

    return isinstance(exc, (BadInput, NodeBusy))


def _reportable(exc: BaseException) -> bool:
    """Errors of the world (bus, files, the robot), as opposed to bugs in ddrive."""
    if isinstance(exc, DdriveError | OSError):
        return True
    can = sys.modules.get("can")
    return can is not None and isinstance(exc, can.CanError)


#: Exit status after the reader of stdout went away (``ddrive status | head -1``): what a
#: shell reports for a C tool killed by SIGPIPE.
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE


def _stdout_gone() -> int:
    """The reader of stdout has gone: exit quietly, as Unix tools do.

    Whatever is still buffered for stdout is dropped (stdout now points at /dev/null), so
    that the interpreter's own flush at exit does not complain about the pipe again.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # stdout is not a file (tests, embedding)
        pass
    return EXIT_BROKEN_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI with ``argv`` (default ``sys.argv[1:]``); return the exit status.

    0 on success, 1 with one ``error: ...`` line for a ddrive, CAN or OS error (and a
    traceback before it with ``--debug``), 2 for bad arguments, 130 on Ctrl-C, and 141
    (128 + SIGPIPE) without a word when the reader of stdout goes away.
    """
    try:
        return _main(argv)
    except BrokenPipeError:
        return _stdout_gone()


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help, --version (0) or a usage error (2)
        sys.stdout.flush()  # a closed pipe shows here, while BrokenPipeError can be caught
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)

    if args.debug:
        logging.basicConfig(level=logging.DEBUG, format="%(name)s: %(message)s")
    else:
        # python-can logs what it then raises; the one-line `error:` below says it
        logging.getLogger("can").setLevel(logging.CRITICAL)
    got: list[int] = []
    try:
        with _signals_interrupt() as got:
            status = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, while BrokenPipeError can be caught
        return status
    except BrokenPipeError:
        raise  # not an error of the world: main() exits quietly
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", got[0] if got else signal.SIGINT)
        name = signal.Signals(signum).name
        print(f"interrupted ({name}): the robot was stopped", file=sys.stderr)
        return 128 + signum
    except Exception as exc:
        if not _reportable(exc):
            raise
        if args.debug:
            traceback.print_exc()
        print(f"error: {describe(exc)}", file=sys.stderr)
        return 2 if _refusal(exc) else 1
