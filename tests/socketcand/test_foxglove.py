"""``ddrive foxglove`` over the socketcand transport (issue 27, docs/foxglove.md §4): a
WebSocket client speaking the Foxglove protocol subscribes and receives decoded messages;
/ddrive/enable and /cmd_vel move the simulated robot (SIM_TRUTH); garbage is refused and
the server goes on; a client that vanishes leaves a robot that the watchdog stops."""
from __future__ import annotations

import json
import signal
import struct
import subprocess
import time
from typing import Any

from conftest import DDRIVE, ROOT, start
from websockets.sync.client import ClientConnection, connect

CMD_TIMEOUT = 1  # HEARTBEAT warnings bit (proto/ddrive.dbc)


class Fox:
    """A minimal Foxglove WebSocket client (subprotocol foxglove.sdk.v1)."""

    def __init__(self, url: str) -> None:
        self.ws: ClientConnection = connect(
            url, subprotocols=["foxglove.sdk.v1"], max_size=None
        ).__enter__()  # closed by the test (websockets warns of a bare connect())
        self.chans: dict[str, int] = {}
        self.subs: dict[int, str] = {}
        deadline = time.monotonic() + 30
        while "/ddrive/HEARTBEAT" not in self.chans:
            assert time.monotonic() < deadline, "no advertise of /ddrive/HEARTBEAT"
            self.recv(deadline)

    def recv(self, deadline: float) -> tuple[str, Any] | None:
        m = self.ws.recv(timeout=max(0.01, deadline - time.monotonic()))
        if isinstance(m, str):
            j = json.loads(m)
            if j["op"] == "advertise":
                self.chans.update({c["topic"]: c["id"] for c in j["channels"]})
            return None
        if m[0] == 1:
            sub = struct.unpack_from("<I", m, 1)[0]
            return self.subs[sub], json.loads(m[13:])
        return None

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


def twist(v: float) -> dict[str, Any]:
    return {"linear": {"x": v, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}


def serve(port: int) -> subprocess.Popen[str]:
    """``ddrive foxglove`` on the simulator's socketcand bus, any free WebSocket port."""
    return subprocess.Popen(
        [str(DDRIVE), "-i", "socketcand", "--port", str(port), "foxglove", "--ws-port", "0",
         "-d", "600"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_teleop_over_foxglove_websocket(sims: list) -> None:
    sim = start(sims, "--truth")
    server = serve(sim.port)
    try:
        assert server.stdout is not None
        line = server.stdout.readline()
        assert line.startswith("foxglove ws://127.0.0.1:"), line + server.stderr.read()
        url = line.split()[1]
        fox = Fox(url)
        fox.subscribe("/ddrive/HEARTBEAT", "/ddrive/SIM_TRUTH")
        assert fox.wait("/ddrive/HEARTBEAT")["state"] == 1  # IDLE, decoded
        fox.advertise(1, "/ddrive/enable")
        fox.advertise(2, "/cmd_vel", "geometry_msgs/Twist")
        fox.publish(1, {})
        fox.wait("/ddrive/HEARTBEAT", lambda m: m["state"] == 2)  # ACTIVE
        # garbage and malformed messages: refused, the server goes on
        fox.ws.send("{not json")
        fox.publish(99, b"\x00\x01")
        fox.publish(2, b"not json")
        fox.publish(2, {"linear": {"x": "fast"}, "angular": {"z": 0}})
        fox.wait("/ddrive/HEARTBEAT")
        start_x = fox.wait("/ddrive/SIM_TRUTH")["x"]
        sent = [0]

        def feed(topic: str, m: Any) -> None:  # a Teleop panel: /cmd_vel at 5 Hz of truth
            if topic == "/ddrive/SIM_TRUTH":
                sent[0] += 1
                if sent[0] % 10 == 1:
                    fox.publish(2, twist(0.3))

        fox.wait("/ddrive/SIM_TRUTH", lambda m: m["x"] > start_x + 0.2, each=feed)
        # the client vanishes: no goodbye, the TCP connection just ends
        fox.ws.socket.close()
        watcher = Fox(url)
        watcher.subscribe("/ddrive/HEARTBEAT", "/ddrive/SIM_TRUTH")
        watcher.wait("/ddrive/HEARTBEAT", lambda m: m["warnings"] & CMD_TIMEOUT)
        last = [watcher.wait("/ddrive/SIM_TRUTH")["x"]]

        def still(m: Any) -> bool:
            moved = abs(m["x"] - last[0]) > 1e-4
            last[0] = m["x"]
            return not moved

        watcher.wait("/ddrive/SIM_TRUTH", still)  # stopped: the watchdog's doing
        assert last[0] > start_x + 0.2
        watcher.ws.close()
    finally:
        server.send_signal(signal.SIGINT)
        out, err = server.communicate(timeout=60)
    assert server.returncode == 0, err
    refused = int(out.split("refused ")[1].split()[0])
    # bad JSON, a string for a number (the SDK itself drops data on a channel never advertised)
    assert refused == 2, out


def test_goal_published_on_goal_is_reached(sims: list) -> None:
    sim = start(sims, "--truth")
    server = serve(sim.port)
    try:
        assert server.stdout is not None
        fox = Fox(server.stdout.readline().split()[1])
        fox.subscribe("/ddrive/HEARTBEAT", "/ddrive/GOAL_STATUS", "/ddrive/SIM_TRUTH")
        fox.advertise(1, "/ddrive/enable")
        fox.advertise(2, "/goal", "foxglove.PoseInFrame")
        fox.publish(1, {})
        fox.wait("/ddrive/HEARTBEAT", lambda m: m["state"] == 2)
        # a PoseInFrame from the 3D panel's publish tool: 0.3 m ahead, heading 0
        pose = {"position": {"x": 0.3, "y": 0.0, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
        fox.publish(2, {"frame_id": "odom", "pose": pose})
        fox.wait("/ddrive/GOAL_STATUS", lambda m: m["status"] == 1)  # ACTIVE
        fox.wait("/ddrive/GOAL_STATUS", lambda m: m["status"] == 2, timeout=120)  # REACHED
        truth = fox.wait("/ddrive/SIM_TRUTH")
        assert abs(truth["x"] - 0.3) < 0.05 and abs(truth["y"]) < 0.05
        fox.ws.close()
    finally:
        server.send_signal(signal.SIGINT)
        _, err = server.communicate(timeout=60)
    assert server.returncode == 0, err
