"""``ddrive record FILE [--duration S]``: log the bus with python-can's writers."""

from __future__ import annotations

import argparse
import signal
import threading
import time
from pathlib import Path
from types import FrameType

from . import open_bus, progress
from ._args import Subparsers, add_command, positive_float
from .foxglove import mcap_logger

#: python-can writers this command offers, by extension (docs/host.md §2).
FORMATS = (".log", ".asc", ".blf", ".csv", ".mcap")  # .mcap: ddrive.mcap_log


def log_file(text: str) -> Path:
    """argparse type: a path whose extension names a log format."""
    path = Path(text)
    if path.suffix.lower() not in FORMATS:
        raise argparse.ArgumentTypeError(
            f"cannot tell the format of {text!r}: end it in {', '.join(FORMATS)}"
        )
    return path


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "record", _do_record)
    parser.add_argument("file", type=log_file, metavar="FILE")
    parser.add_argument(
        "-d", "--duration", type=positive_float, metavar="S", help="seconds (default: until Ctrl-C)"
    )
    parser.add_argument("--robot", type=Path, metavar="FILE", help="robot drawn in an .mcap")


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
    path.parent.mkdir(parents=True, exist_ok=True)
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
                total = args.duration if args.duration is not None else 0.0
                label = f"recording {path}"
                with progress(label, total or 1.0) as update:
                    while args.duration is None or time.monotonic() - t0 < args.duration:
                        time.sleep(0.1)
                        if trap.error is not None:
                            raise BusError(
                                f"receiving from {args.channel} failed: {trap.error}"
                            ) from trap.error
                        elapsed = time.monotonic() - t0
                        update(
                            elapsed if total else 0.0, f"{label}: {frames} frames, {elapsed:.1f} s"
                        )
            except (KeyboardInterrupt, _TerminatedError):
                pass
            finally:
                notifier.stop()  # stops the logger too: flushes and closes the file
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old)
    print(f"recorded {frames} frames in {time.monotonic() - t0:.1f} s to {path}")
    return 0
