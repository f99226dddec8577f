"""Discovery: which ddrive nodes answer on a bus (odrive's ``find_any``, moteus' discovery)."""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import can

from .clock import Clock
from .errors import BusError

__all__ = ["NodeInfo", "scan"]


@dataclass(frozen=True)
class NodeInfo:
    """A node that answered: its id, its state (latest heartbeat) and firmware version
    (``firmware_version`` read over ``PARAM_REQUEST``; ``None`` if it did not answer)."""

    node: int
    state: str
    firmware_version: float | None


def scan(bus: can.BusABC, timeout: float = 0.5, clock: Clock | None = None) -> list[NodeInfo]:
    """The nodes whose heartbeat comes on ``bus`` within ``timeout`` s (of ``clock``: the
    wall clock, or a ``SimClock`` on the same bus for lockstepped simulators), each asked
    for its firmware version; sorted by node id. No node is locked, nothing is moved."""
    import can

    from .dbc import Protocol, split_id
    from .goals import check_timeout
    from .telemetry import Heartbeat, ParamResponse, TelemetryDecoder

    check_timeout(timeout)
    clock = clock if clock is not None else Clock()
    protocol = Protocol.load()
    decoder = TelemetryDecoder(protocol)
    states: dict[int, str] = {}
    versions: dict[int, float | None] = {}
    lock = threading.Lock()
    version = protocol.param("firmware_version")

    class Listener(can.Listener):
        def on_message_received(self, msg: can.Message) -> None:
            self.on_messages_received((msg,))

        def on_messages_received(self, msgs: Sequence[can.Message]) -> None:
            for msg in msgs:
                try:
                    frame = protocol.decode(msg)
                except Exception:
                    continue
                if frame is None or frame.name not in ("HEARTBEAT", "PARAM_RESPONSE"):
                    continue
                value = decoder.decode(frame)
                with lock:
                    if isinstance(value, Heartbeat):
                        states[split_id(msg.arbitration_id)[0]] = value.state
                    elif isinstance(value, ParamResponse) and value.index == version.index:
                        versions[frame.node] = value.value

    listener = Listener()
    notifier = clock.feed(bus, listener)
    try:
        clock.sleep(timeout)
        with lock:
            found = sorted(states)
        for node in found:
            msg = protocol.encode(
                "PARAM_REQUEST", node, {"op": 0, "index": version.index, version.signal: 0}
            )
            try:
                bus.send(msg)
            except (can.CanError, OSError, ValueError) as exc:
                raise BusError(f"cannot send PARAM_REQUEST on {bus.channel_info}: {exc}") from exc
        if found:
            clock.sleep(timeout)
    finally:
        clock.unfeed(listener)
        if notifier is not None:
            notifier.stop()
    with lock:
        return [NodeInfo(n, states[n], versions.get(n)) for n in found]
