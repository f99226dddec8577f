"""``ddrive foxglove`` over the socketcand transport (issue 27, docs/foxglove.md §4): a
WebSocket client speaking the Foxglove protocol subscribes and receives decoded messages;
/ddrive/enable and /cmd_vel move the simulated robot (SIM_TRUTH); garbage is refused and
the server goes on; a client that vanishes leaves a robot that the watchdog stops."""
from __future__ import annotations

import signal
import subprocess
import sys
from typing import Any

from conftest import DDRIVE, ROOT, start

sys.path.insert(0, str(ROOT / "tests" / "support"))  # the Foxglove client the bench uses too
from foxglove_ws import Fox

CMD_TIMEOUT = 1  # HEARTBEAT warnings bit (proto/ddrive.dbc)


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
