"""``ddrive monitor``: every decoded message on the bus, refreshed in place, until Ctrl-C."""

from __future__ import annotations

import argparse
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from . import open_bus
from ._args import RECORD_S, Number, Subparsers, add_command

if TYPE_CHECKING:
    import can
    from rich.table import Table

    from ..dbc import Protocol


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "monitor", _do_monitor)
    parser.add_argument(
        "-d",
        "--duration",
        type=RECORD_S,
        metavar="S",
        help="stop after S seconds (default: until Ctrl-C)",
    )
    parser.add_argument(
        "--refresh",
        type=Number("Hz", 0.1, 50.0),
        default=10.0,
        metavar="HZ",
        help="screen refreshes per second (default: %(default)s)",
    )


@dataclass
class _Row:
    node: int
    name: str
    text: str
    count: int = 0
    first: float = 0.0
    last: float = 0.0
    rate_hz: float = 0.0
    stamps: list[float] = field(default_factory=list)


class _Table:
    """The latest decoded frame per id (thread-safe: written by the notifier)."""

    def __init__(self, protocol: Protocol, node: int) -> None:
        self.protocol = protocol
        self.node = node
        self.rows: dict[int, _Row] = {}
        self.other = 0
        self.bad = 0
        self.lock = threading.Lock()

    def __call__(self, msg: can.Message) -> None:
        from cantools.database.errors import DecodeError

        try:
            frame = self.protocol.decode(msg)
        except (DecodeError, ValueError, KeyError):
            with self.lock:
                self.bad += 1
            return
        now = time.monotonic()
        with self.lock:
            if frame is None:
                self.other += 1
                return
            row = self.rows.get(msg.arbitration_id)
            text = self._text(frame.name, frame.signals)
            if row is None:
                row = self.rows[msg.arbitration_id] = _Row(frame.node, frame.name, text, first=now)
            row.text = text
            row.count += 1
            row.last = now
            row.stamps = [*row.stamps[-19:], now]
            if len(row.stamps) > 1 and row.stamps[-1] > row.stamps[0]:
                row.rate_hz = (len(row.stamps) - 1) / (row.stamps[-1] - row.stamps[0])

    def _text(self, message: str, signals: dict[str, float | int | str]) -> str:
        from ..dbc import format_number

        parts = []
        msg = self.protocol.message(message)
        for name, value in signals.items():
            sig = msg.get_signal_by_name(name)
            choices = {int(k): str(v) for k, v in (sig.choices or {}).items()}
            number = int(value) if isinstance(value, int) else None
            if number is not None and number in choices:
                shown = choices[number]
            elif (
                number is not None and choices and all(k > 0 and k & (k - 1) == 0 for k in choices)
            ):
                shown = "|".join(self.protocol.bit_names(message, name, number)) or "none"
            elif isinstance(value, float | int):
                shown = format_number(float(value), float(sig.scale), strip=False)
                shown += f" {sig.unit}" if sig.unit else ""
            else:
                shown = str(value)
            parts.append(f"{name}={shown}")
        return "  ".join(parts)

    def render(self) -> Table:
        from rich.table import Table

        table = Table(title="ddrive monitor (Ctrl-C to quit)", expand=True)
        for heading, kwargs in (
            ("node", {"justify": "right"}),
            ("id", {"justify": "right"}),
            ("message", {}),
            ("count", {"justify": "right"}),
            ("Hz", {"justify": "right"}),
            ("age s", {"justify": "right"}),
            ("signals", {"ratio": 1}),
        ):
            table.add_column(heading, **kwargs)
        now = time.monotonic()
        with self.lock:
            for frame_id, row in sorted(self.rows.items()):
                style = "bold" if row.node == self.node else "dim"
                table.add_row(
                    str(row.node),
                    f"0x{frame_id:03X}",
                    row.name,
                    str(row.count),
                    f"{row.rate_hz:.1f}",
                    f"{now - row.last:.1f}",
                    row.text,
                    style=style,
                )
            table.caption = f"other frames: {self.other}   undecodable: {self.bad}"
        return table


def _do_monitor(args: argparse.Namespace) -> int:
    """live view of every decoded message, until Ctrl-C

    Decode every frame on the bus with the DBC (all nodes; -n is highlighted) and show the
    latest of each message, refreshed in place.
    """
    import can
    from rich.console import Console
    from rich.live import Live

    from ..dbc import Protocol
    from ..errors import BusError
    from ..robot import ErrorTrap

    view = _Table(Protocol.load(), args.node)
    t0 = time.monotonic()
    with open_bus(args) as bus:
        trap = ErrorTrap()
        notifier = can.Notifier(bus, [view, trap], timeout=0.1)
        try:
            with Live(view.render(), console=Console(), refresh_per_second=args.refresh) as live:
                while args.duration is None or time.monotonic() - t0 < args.duration:
                    time.sleep(1.0 / args.refresh)
                    if trap.error is not None:
                        raise BusError(
                            f"receiving from {args.channel} failed: {trap.error}"
                        ) from trap.error
                    live.update(view.render())
        except KeyboardInterrupt:
            pass
        finally:
            notifier.stop()
    return 0
