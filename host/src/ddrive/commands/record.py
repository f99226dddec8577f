"""``ddrive record FILE [--duration S]``: log the bus with python-can's writers."""

from __future__ import annotations

import argparse
import signal
import threading
import time
from pathlib import Path
from types import FrameType

from . import open_bus, progress
from ._args import RECORD_S, Subparsers, add_command, output_file
from ._args import input_file as _input_file
from .foxglove import mcap_logger

#: python-can writers this command offers, by extension (docs/host.md §2).
FORMATS = (".log", ".asc", ".blf", ".csv", ".mcap")  # .mcap: ddrive.mcap_log


def log_file(text: str) -> Path:
    """argparse type: a recording to read, whose extension names a log format."""
    path = input_file(text)
    if path.suffix.lower() not in FORMATS:
        raise argparse.ArgumentTypeError(
            f"cannot tell the format of {text!r}: end it in {', '.join(FORMATS)}"
        )
    return path


def input_file(text: str) -> Path:
    """``_args.input_file``, with the way to get a recording."""
    try:
        return _input_file(text)
    except argparse.ArgumentTypeError as exc:
        if Path(text).exists():
            raise
        raise argparse.ArgumentTypeError(
            f"no recording {text}: record one with `ddrive record {text}`"
        ) from exc


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "record", _do_record)
    parser.add_argument("file", type=output_file(FORMATS), metavar="FILE")
    parser.add_argument(
        "-d", "--duration", type=RECORD_S, metavar="S", help="seconds (default: until Ctrl-C)"
    )
    parser.add_argument("--robot", type=_input_file, metavar="FILE", help="robot drawn in an .mcap")


class _TerminatedError(Exception):
    """SIGTERM, turned into an orderly end of the recording."""


def _on_sigterm(_signum: int, _frame: FrameType | None) -> None:
    raise _TerminatedError


def _do_record(args: argparse.Namespace) -> int:
    """log every frame on the bus to FILE (.log .asc .blf .csv)

    Record every frame on the bus with python-can's can.Logger; the format follows the
    extension: .log (candump), .asc, .blf, .csv. Runs for --duration seconds, or until
    Ctrl-C or SIGTERM (the file is closed properly).
    """
    import can

    from ..errors import BusError
    from ..robot import ErrorTrap

    path: Path = args.file
    frames = 0

    def count(_msg: can.Message) -> None:
        nonlocal frames
        frames += 1

    in_main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _on_sigterm) if in_main else None
    t0 = time.monotonic()
    try:
        with open_bus(args) as bus:
            # SIGTERM waits while the file is being opened, so that it always finds the
            # recording in the `try` below, which closes the file properly
            if in_main:
                signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
            logger = mcap_logger(path, args) if path.suffix.lower() == ".mcap" else can.Logger(path)
            trap = ErrorTrap()
            notifier = can.Notifier(bus, [logger, count, trap], timeout=0.1)
            try:
                if in_main:
                    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
                total = args.duration
                label = f"recording {path}"
                with progress(label, total) as update:
                    while args.duration is None or time.monotonic() - t0 < args.duration:
                        time.sleep(0.1)
                        if trap.error is not None:
                            raise BusError(
                                f"receiving from {args.channel} failed: {trap.error}"
                            ) from trap.error
                        elapsed = time.monotonic() - t0
                        update(elapsed, f"{label}: {frames} frames")
            except (KeyboardInterrupt, _TerminatedError):
                pass
            finally:
                notifier.stop()  # stops the logger too: flushes and closes the file
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old)
    print(f"recorded {frames} frames in {time.monotonic() - t0:.1f} s to {path}")
    return 0
