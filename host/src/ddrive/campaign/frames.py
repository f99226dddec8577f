"""A scripted scenario's frames as a ``candump -L`` log for ``ddrive-sim --replay``.

Every frame is encoded by cantools from the DBC through ``ddrive.dbc.Protocol`` (ids,
scales, layouts, the E2E counter and CRC of protected messages), and written by
python-can's ``CanutilsLogWriter``. Times are whole microseconds, so that the replay reads
them exactly (``docs/simulator.md`` §3).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

#: An arbitrary epoch for the log (a replay's times are relative to its first frame).
T0_US = 1_700_000_000 * 1_000_000
NODE = 1


def _number(proto: Any, msg: str, signal: str, value: Any) -> Any:
    """A choice name (``ENABLE``, ``ANY_HEADING|REVERSE_OK``) as its number."""
    if not isinstance(value, str):
        return value
    by_name = {v: k for k, v in proto.choices(msg, signal).items()}
    return sum(by_name[p.strip()] for p in value.split("|"))


#: (message, signals, E2E counter) -> (id, data): a scenario repeats its frames, and a
#: campaign its scenarios, so each distinct frame is encoded once per process
_CACHE: dict[tuple[Any, ...], tuple[int, bytes]] = {}
_CACHE_MAX = 100_000


def encode(
    proto: Any, msg: str, signals: dict[str, Any], counters: dict[str, int]
) -> tuple[int, bytes]:
    """``(id, data)`` of one frame: ``msg`` a DBC message or ``param:NAME`` (a PARAM_REQUEST
    WRITE); a protected message gets its next E2E counter (per log) and CRC."""
    counter = None
    if not msg.startswith("param:") and proto.is_protected(msg):
        counter = counters.get(msg, 0)
        counters[msg] = (counter + 1) & 0x0F
    key = (msg, tuple(sorted(signals.items())), counter)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    if msg.startswith("param:"):
        info = proto.param(msg[6:])
        value = signals["value"]
        value = info.parse(value) if isinstance(value, str) else value
        m = proto.encode(
            "PARAM_REQUEST",
            NODE,
            {
                "op": _number(proto, "PARAM_REQUEST", "op", "WRITE"),
                "index": info.index,
                info.signal: value,
            },
        )
    else:
        sig = {k: _number(proto, msg, k, v) for k, v in signals.items()}
        if counter is not None:
            sig["e2e_counter"] = counter
        m = proto.encode(msg, NODE, sig)
    if len(_CACHE) >= _CACHE_MAX:
        _CACHE.clear()
    _CACHE[key] = (m.arbitration_id, bytes(m.data))
    return _CACHE[key]


def write_log(
    path: Path, frames: list[tuple[float, str, dict[str, Any]]], proto: Any = None
) -> Path:
    """Write ``frames`` (t seconds from 0, message, signals) in time order (a stable sort:
    frames at one time keep their order)."""
    import can

    if proto is None:
        from ..dbc import Protocol

        proto = Protocol.load()
    counters: dict[str, int] = {}
    # a replay's times count from its first frame: a parameter READ at 0 anchors them
    anchor = proto.encode(
        "PARAM_REQUEST",
        NODE,
        {
            "op": _number(proto, "PARAM_REQUEST", "op", "READ"),
            "index": proto.param("firmware_version").index,
            "value_firmware_version": 0,
        },
    )
    rows = [(0.0, anchor.arbitration_id, bytes(anchor.data))]
    for t, msg, signals in sorted(frames, key=lambda f: f[0]):
        rows.append((t, *encode(proto, msg, signals, counters)))
    writer = can.CanutilsLogWriter(path, channel="vcan0")
    try:
        for t, fid, data in rows:
            writer.on_message_received(
                can.Message(
                    timestamp=(T0_US + round(t * 1e6)) / 1e6,
                    arbitration_id=fid,
                    data=data,
                    is_extended_id=False,
                    channel="vcan0",
                )
            )
    finally:
        writer.stop()
    return path
