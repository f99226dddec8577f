"""A minimal Foxglove WebSocket client (subprotocol foxglove.sdk.v1), shared by
tests/socketcand/test_foxglove.py and the bench's figure 18 (tools/bench/fig18_mcap.py)."""
from __future__ import annotations

import json
import struct
import time
from typing import Any, NamedTuple

from websockets.sync.client import ClientConnection, connect


class Received(NamedTuple):
    """One message on a subscription: its topic, the server's log time (ns), when it
    arrived here (``time.monotonic()``, read as ``recv`` returned) and its decoded JSON."""

    topic: str
    log_time_ns: int
    arrived: float
    msg: Any


class Fox:
    """A Foxglove WebSocket client: channels as advertised, subscriptions, client publish."""

    def __init__(self, url: str) -> None:
        self.ws: ClientConnection = connect(
            url, subprotocols=["foxglove.sdk.v1"], max_size=None
        ).__enter__()  # closed by the caller (websockets warns of a bare connect())
        self.chans: dict[str, int] = {}
        self.subs: dict[int, str] = {}
        deadline = time.monotonic() + 30
        while "/ddrive/HEARTBEAT" not in self.chans:
            assert time.monotonic() < deadline, "no advertise of /ddrive/HEARTBEAT"
            self.recv(deadline)

    def received(self, deadline: float) -> Received | None:
        """The next message on a subscription, stamped; None for anything else (an
        advertise is taken note of). TimeoutError at the deadline."""
        m = self.ws.recv(timeout=max(0.01, deadline - time.monotonic()))
        arrived = time.monotonic()
        if isinstance(m, str):
            j = json.loads(m)
            if j["op"] == "advertise":
                self.chans.update({c["topic"]: c["id"] for c in j["channels"]})
            return None
        if m[0] == 1:  # MessageData: subscription id u32, log time u64 ns, payload
            sub, log_time = struct.unpack_from("<IQ", m, 1)
            return Received(self.subs[sub], log_time, arrived, json.loads(m[13:]))
        return None

    def recv(self, deadline: float) -> tuple[str, Any] | None:
        """(topic, decoded message) of the next message on a subscription, else None."""
        got = self.received(deadline)
        return None if got is None else (got.topic, got.msg)

    def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            sid = len(self.subs) + 1
            self.subs[sid] = topic
            subs.append({"id": sid, "channelId": self.chans[topic]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def advertise(self, cid: int, topic: str, schema: str = "") -> None:
        chan = {"id": cid, "topic": topic, "encoding": "json", "schemaName": schema}
        self.ws.send(json.dumps({"op": "advertise", "channels": [chan]}))

    def publish(self, cid: int, msg: Any) -> None:
        payload = msg if isinstance(msg, bytes) else json.dumps(msg).encode()
        self.ws.send(b"\x01" + struct.pack("<I", cid) + payload)

    def wait(self, topic: str, pred: Any = lambda m: True, timeout: float = 60.0,
             each: Any = None) -> Any:
        """The next decoded message on ``topic`` that ``pred`` accepts; ``each(topic, m)``
        for every message meanwhile."""
        deadline = time.monotonic() + timeout
        while True:
            assert time.monotonic() < deadline, f"no {topic} message as wanted in {timeout} s"
            try:
                got = self.recv(deadline)
            except TimeoutError:
                continue
            if got is None:
                continue
            if each is not None:
                each(*got)
            if got[0] == topic and pred(got[1]):
                return got[1]
