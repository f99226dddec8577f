"""candump -L logs, written and read by python-can (can.CanutilsLogWriter/Reader).

The one place the tests and the developer tools (tools/soak.py, tools/bench/) make or
read such logs. A line is python-can's: ``(1700000000.020000) vcan0 021#01 R``, the time
with six decimals, an 11-bit identifier as three hex digits, the data in upper-case hex,
then python-can's direction mark. candump -L, canplayer and ddrive-sim --replay
(sim/replay.c: the data ends at the first blank) read it; --replay reads the time exactly,
as integer microseconds, so give times that are whole microseconds: a float of seconds
formats back to its exact microsecond up to about 2**31 s (tests/tools/test_candump.py).

Import it as ``import candump`` with tests/support on sys.path (tests/integration's
conftest.py, tests/tools/test_candump.py and the tools put it there).
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import TextIO

import can


def message(t_s: float, frame_id: int, data: bytes, channel: str = "vcan0") -> can.Message:
    """A classic 11-bit data frame at t_s seconds."""
    return can.Message(timestamp=t_s, arbitration_id=frame_id, is_extended_id=False,
                       data=data, channel=channel)


class Writer:
    """A candump -L file, one frame at a time; times must not go backwards (python-can
    would silently repeat the previous time, ddrive-sim --replay refuses the log)."""

    def __init__(self, file: str | Path | TextIO, channel: str = "vcan0") -> None:
        self._w = can.CanutilsLogWriter(file, channel=channel)
        self.channel = channel

    def add(self, t_s: float, frame_id: int, data: bytes) -> None:
        self._w.on_message_received(message(t_s, frame_id, data, self.channel))

    def close(self) -> None:
        self._w.stop()

    def __enter__(self) -> Writer:  # noqa: PYI034 (a final class)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def line(t_s: float, frame_id: int, data: bytes, channel: str = "vcan0") -> str:
    """One candump -L line (no newline)."""
    buf = io.StringIO()
    w = can.CanutilsLogWriter(buf, channel=channel)
    w.on_message_received(message(t_s, frame_id, data, channel))
    return buf.getvalue().rstrip("\n")


def write(path: Path, frames: list[tuple[float, int, bytes]], channel: str = "vcan0") -> Path:
    """Write (t_s, id, data) frames in the order given; returns path."""
    with Writer(path, channel) as w:
        for t, fid, data in frames:
            w.add(t, fid, data)
    return path


def read(path: str | Path) -> list[tuple[float, int, bytes]]:
    """(t_s, id, data) of each frame of a candump -L file (ddrive-sim's --tx-log too)."""
    with can.CanutilsLogReader(path) as reader:
        return [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in reader]
