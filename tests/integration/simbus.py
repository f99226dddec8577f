"""Talking to the running ddrive-sim over vcan0 with python-can and cantools only
(not the ddrive package: these tests check the protocol as any CAN tool sees it)."""
from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import cantools

ROOT = Path(__file__).resolve().parents[2]
DB = cantools.database.load_file(str(ROOT / "proto" / "ddrive.dbc"))
MSG = {m.name: m for m in DB.messages}


def node_id_of(frame_id: int) -> int:
    return frame_id >> 5


def msg_id(name: str, node: int = 1) -> int:
    return (node << 5) | (MSG[name].frame_id & 0x1F)


def crc8_j1850(data: bytes) -> int:
    """CRC-8 SAE J1850 (docs/protocol.md, end-to-end protection): polynomial 0x1D, MSB first,
    initial value 0xFF, final XOR 0xFF. Written here again, not imported: these tests check
    the firmware against the document, not against the host tool."""
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def e2e_crc(frame_id: int, data: bytes) -> int:
    """The E2E CRC of a protected frame: over the id (2 bytes, little-endian) and every
    payload byte but the last (the CRC's own)."""
    return crc8_j1850(bytes((frame_id & 0xFF, frame_id >> 8)) + bytes(data[:-1]))


def is_protected(name: str) -> bool:
    """An E2E alive counter (CMD_GOTO: no CRC; docs/protocol.md section 9)."""
    return any(s.name == "e2e_counter" for s in MSG[name].signals)


E2E_COUNTERS: dict[int, int] = {}  # next alive counter per frame id (the sender's, as the host tool's)


def payload(name: str, node: int = 1, strict: bool = True, **signals: Any) -> bytes:
    """The data bytes of message `name`. A protected message gets the next alive counter
    of its id and its CRC, unless the caller gives e2e_counter or e2e_crc itself."""
    m = MSG[name]
    if not m.signals:
        return b""
    if not is_protected(name):
        return m.encode(signals, strict=strict)
    fid = msg_id(name, node)
    if "e2e_counter" not in signals:
        counter = E2E_COUNTERS.get(fid, 0)
        E2E_COUNTERS[fid] = (counter + 1) & 0x0F
        signals = {**signals, "e2e_counter": counter}
    if not any(s.name == "e2e_crc" for s in m.signals):
        return m.encode(signals, strict=strict)
    crc = signals.pop("e2e_crc", None)
    data = m.encode({**signals, "e2e_crc": 0}, strict=strict)
    return data[:-1] + bytes((e2e_crc(fid, data) if crc is None else crc,))


def send(bus: can.BusABC, name: str, node: int = 1, strict: bool = True, **signals: Any) -> None:
    data = payload(name, node, strict, **signals)
    bus.send(can.Message(arbitration_id=msg_id(name, node), data=data, is_extended_id=False))


def send_raw(bus: can.BusABC, frame_id: int, data: bytes) -> None:
    bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))


def decode(msg: can.Message, node: int = 1) -> tuple[str, dict[str, Any]] | None:
    """(name, signals) of a frame of this node, or None."""
    if msg.is_extended_id or node_id_of(msg.arbitration_id) != node:
        return None
    try:
        m = DB.get_message_by_frame_id(0x20 | (msg.arbitration_id & 0x1F))
    except KeyError:
        return None
    if len(msg.data) != m.length:
        return None
    return m.name, m.decode(bytes(msg.data), decode_choices=False)


#: More frames than any receive queue holds (a SocketCAN socket's buffer holds a few thousand,
#: socketcand's TCP stream some 10^4): drain() stops there on a bus that never falls silent.
DRAIN_MAX = 100_000


def drain(bus: can.BusABC) -> int:
    """Discard the frames already received (a bus queues everything since it opened).

    Bounded by DRAIN_MAX: a simulator sending faster than this loop reads (1 kHz telemetry
    on a loaded host) would otherwise keep it here for ever."""
    n = 0
    while n < DRAIN_MAX and bus.recv(timeout=0) is not None:
        n += 1
    return n


#: Seconds to wait for an event that is due at once: generous, for a loaded 2-core host.
PATIENCE = 30.0


def wait_for(bus: can.BusABC, name: str, pred: Callable[[dict[str, Any]], bool] | None = None,
             timeout: float = PATIENCE, node: int = 1, fresh: bool = False) -> dict[str, Any]:
    """The next frame `name` (whose signals satisfy pred) within timeout, else AssertionError.
    fresh: ignore what was received before the call."""
    if fresh:
        drain(bus)
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise AssertionError(f"no {name}{'' if pred is None else ' satisfying the condition'} "
                                 f"of node {node} within {timeout} s")
        msg = bus.recv(timeout=left)
        if msg is None:
            continue
        d = decode(msg, node)
        if d and d[0] == name and (pred is None or pred(d[1])):
            return d[1] | {"_t": msg.timestamp}


PARAM_OPS = {"READ": 0, "WRITE": 1, "SAVE": 2, "LOAD_DEFAULTS": 3}


def param_index(name: str) -> int:
    index = MSG["PARAM_REQUEST"].get_signal_by_name("index").choices
    return next(k for k, v in index.items() if str(v) == name)


def param_request(bus: can.BusABC, op: str, name: str, value: float = 0, node: int = 1) -> int:
    """Send one PARAM_REQUEST; return the parameter's index."""
    idx = param_index(name)
    # strict=False: the tests also send values the DBC's range forbids
    send(bus, "PARAM_REQUEST", node, strict=False, op=PARAM_OPS[op], index=idx,
         **{f"value_{name}": value})
    return idx


def param(bus: can.BusABC, op: str, name: str, value: float = 0, node: int = 1,
          timeout: float = PATIENCE) -> dict[str, Any]:
    """One PARAM_REQUEST and its PARAM_RESPONSE (decoded, choices as names)."""
    ops = PARAM_OPS
    idx = param_request(bus, op, name, value, node)
    r = wait_for(bus, "PARAM_RESPONSE", lambda s: s["index"] == idx and s["op"] == ops[op],
                 timeout, node)
    status = MSG["PARAM_RESPONSE"].get_signal_by_name("status").choices[r["status"]]
    return {"status": str(status), "value": r[f"value_{name}"]}
