"""``ddrive foxglove``: a live Foxglove WebSocket server on the bus, with teleop; and the
MCAP writer ``ddrive record FILE.mcap`` uses (docs/foxglove.md)."""

from __future__ import annotations

import argparse
import json
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import open_bus
from ._args import RECORD_S, Number, Subparsers, add_command, input_file

#: how long a /cmd_vel is repeated after it arrived
HOLD_S = Number("s", 0.0, 60.0, above=True)

if TYPE_CHECKING:
    from ..mcap_log import McapListener


def mcap_logger(path: Path, args: argparse.Namespace) -> McapListener:
    """The ``can.Listener`` of ``ddrive record FILE.mcap``."""
    from ..mcap_log import McapListener, load_geometry

    return McapListener(path, node=args.node, geometry=load_geometry(getattr(args, "robot", None)))


#: Topics a client may publish (docs/foxglove.md §4).
CMD_VEL, GOAL = "/cmd_vel", "/goal"
ACTIONS = {
    "/ddrive/estop": "estop",
    "/ddrive/enable": "enable",
    "/ddrive/disable": "disable",
    "/ddrive/clear_faults": "clear_faults",
}


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "foxglove", _do_foxglove)
    parser.add_argument(
        "--address",
        default="127.0.0.1",
        help="address to listen on (default 127.0.0.1; anything else lets others drive the robot)",
    )
    parser.add_argument(
        "--ws-port", type=ws_port, default=8765, metavar="PORT", help="default 8765; 0: any free"
    )
    parser.add_argument(
        "--robot", type=input_file, metavar="FILE", help="robot file drawn in the scene"
    )
    parser.add_argument(
        "--hold",
        type=HOLD_S,
        default=1.5,
        metavar="S",
        help="a /cmd_vel is repeated this long after it arrived (default 1.5 s)",
    )
    parser.add_argument(
        "-d", "--duration", type=RECORD_S, metavar="S", help="seconds (default: until Ctrl-C)"
    )


def ws_port(text: str) -> int:
    """argparse type: a TCP port 0..65535 (0: the system picks one)."""
    if not text.isdigit() or not 0 <= int(text) <= 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port (0..65535)")
    return int(text)


def yaw(q: dict[str, Any]) -> float:
    """The heading of a quaternion ``{x, y, z, w}``."""
    x, y, z, w = (float(q.get(k, 0.0)) for k in ("x", "y", "z", "w"))
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _number(obj: Any, *keys: str) -> float:
    for key in keys:
        if not isinstance(obj, dict) or key not in obj:
            raise ValueError(f"no {'.'.join(keys)}")
        obj = obj[key]
    if isinstance(obj, bool) or not isinstance(obj, int | float) or not math.isfinite(obj):
        raise ValueError(f"{'.'.join(keys)} is not a number")
    return float(obj)


def parse_twist(data: bytes) -> tuple[float, float]:
    """``(linear.x, angular.z)`` of a JSON Twist (geometry_msgs/Twist's shape)."""
    msg = json.loads(data)
    return _number(msg, "linear", "x"), _number(msg, "angular", "z")


def parse_goal(data: bytes) -> tuple[float, float, float]:
    """``(x, y, theta)`` of a JSON pose: a Pose, or anything with a ``pose`` (PoseStamped,
    foxglove.PoseInFrame)."""
    msg = json.loads(data)
    pose = msg.get("pose", msg) if isinstance(msg, dict) else msg
    x, y = _number(pose, "position", "x"), _number(pose, "position", "y")
    orientation = pose.get("orientation") if isinstance(pose, dict) else None
    if not isinstance(orientation, dict):
        raise ValueError("no orientation")
    return x, y, yaw(orientation)


@dataclass
class Teleop:
    """What the clients asked for, written by the server's callbacks, read by the loop."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    channels: dict[tuple[int, int], str] = field(default_factory=dict)
    cmd: tuple[float, float] | None = None
    cmd_at: float = 0.0
    cmd_client: int | None = None
    goal: tuple[float, float, float] | None = None
    goal_client: int | None = None
    actions: list[str] = field(default_factory=list)
    refused: int = 0
    last_refusal: str = ""


def make_listener(teleop: Teleop) -> Any:
    """The server's ``ServerListener`` (its other callbacks: the SDK's defaults)."""
    from foxglove.websocket import ServerListener

    class _Listener(Listener, ServerListener):
        pass

    return _Listener(teleop)


class Listener:
    """Client channels and messages into a ``Teleop``."""

    def __init__(self, teleop: Teleop) -> None:
        self.t = teleop

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        with self.t.lock:
            self.t.channels[(client.id, channel.id)] = channel.topic

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        with self.t.lock:
            topic = self.t.channels.pop((client.id, client_channel_id), None)
            self._drop(client.id, topic)

    def _drop(self, client: int, topic: str | None) -> None:
        if topic == CMD_VEL and self.t.cmd_client == client:
            self.t.cmd, self.t.cmd_client = None, None
        if topic == GOAL and self.t.goal_client == client:
            self.t.goal, self.t.goal_client = None, None

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        with self.t.lock:
            topic = self.t.channels.get((client.id, client_channel_id))
            try:
                if topic == CMD_VEL:
                    self.t.cmd, self.t.cmd_client = parse_twist(data), client.id
                    self.t.cmd_at = time.monotonic()
                elif topic == GOAL:
                    self.t.goal, self.t.goal_client = parse_goal(data), client.id
                elif topic in ACTIONS:
                    self.t.actions.append(ACTIONS[topic])
                else:
                    raise ValueError(f"nothing listens on {topic}")
            except (ValueError, TypeError, AttributeError, UnicodeDecodeError) as exc:
                self.t.refused += 1
                self.t.last_refusal = f"refused a message on {topic}: {exc}"


def _do_foxglove(args: argparse.Namespace) -> int:
    """serve the bus to the Foxglove app, with teleop (/cmd_vel, /goal)

    A Foxglove WebSocket server (the foxglove-sdk's) relaying every frame on the channels
    of `ddrive record FILE.mcap` (docs/foxglove.md). Clients may publish: a Twist on
    /cmd_vel is sent as CMD_VELOCITY at the watchdog's rate for --hold seconds after each
    message, then no more (the firmware's watchdog stops the robot); a pose on /goal
    becomes CMD_GOTO, repeated while the goal is active and its client connected; any
    message on /ddrive/estop, /ddrive/enable, /ddrive/disable, /ddrive/clear_faults
    requests that. Listens on 127.0.0.1 unless --address says otherwise. Wall clock only
    (not with a --lockstep simulator).
    """
    import can
    import foxglove
    from foxglove.websocket import Capability

    from ..errors import BusError, DdriveError
    from ..mcap_log import Relay, load_geometry
    from ..robot import ErrorTrap, Robot

    geometry = load_geometry(args.robot)
    teleop = Teleop()
    ctx = foxglove.Context()
    relay = Relay(ctx, node=args.node, geometry=geometry)
    with open_bus(args) as relay_bus, open_bus(args) as cmd_bus:
        trap = ErrorTrap()
        notifier = can.Notifier(relay_bus, [relay.frame, trap], timeout=0.1)
        try:
            server = foxglove.start_server(
                name="ddrive",
                host=args.address,
                port=args.ws_port,
                capabilities=[Capability.ClientPublish],
                supported_encodings=["json"],
                server_listener=make_listener(teleop),
                context=ctx,
            )
        except Exception as exc:  # the SDK's own error: address in use, not local...
            notifier.stop()
            raise DdriveError(f"cannot serve on {args.address}:{args.ws_port}: {exc}") from exc
        print(f"foxglove ws://{args.address}:{server.port}", flush=True)
        try:
            with Robot(cmd_bus, node_id=args.node) as robot:
                _serve(args, robot, teleop, server, trap)
        except KeyboardInterrupt:
            pass
        finally:
            server.stop()
            notifier.stop()
            relay.close()
        if trap.error is not None:
            raise BusError(f"receiving from {args.channel} failed: {trap.error}")
    print(f"served {relay.frames} frames; refused {teleop.refused} client messages")
    return 0


def _serve(args: argparse.Namespace, robot: Any, teleop: Teleop, server: Any, trap: Any) -> None:
    from foxglove import StatusLevel

    from ..errors import DdriveError

    try:
        watchdog = robot.param_get("cmd_timeout")
    except DdriveError as exc:
        raise DdriveError(f"no robot answers on node {args.node}: {exc}") from exc
    period = robot.clock.repeat_period(watchdog)
    t0 = time.monotonic()
    refused = 0
    goal_id: int | None = None
    goal: tuple[float, float, float] | None = None
    while args.duration is None or time.monotonic() - t0 < args.duration:
        if trap.error is not None:
            return
        with teleop.lock:
            fresh = teleop.cmd is not None and time.monotonic() - teleop.cmd_at < args.hold
            cmd = teleop.cmd if fresh else None
            if goal != teleop.goal:
                goal = teleop.goal
                goal_id = robot.new_goal_id() if goal is not None else None
            actions, teleop.actions = teleop.actions, []
            if teleop.refused != refused:
                refused = teleop.refused
                server.publish_status(teleop.last_refusal, StatusLevel.Warning, id="refused")
        for action in actions:
            try:
                getattr(robot, action)()
            except DdriveError as exc:
                server.publish_status(f"{action}: {exc}", StatusLevel.Error, id=action)
        try:
            if cmd is not None:
                robot.set_velocity(*cmd)
            elif goal is not None and goal_id is not None:
                status = robot.goal_status
                if status is None or status.goal_id != goal_id or status.status == "ACTIVE":
                    robot.send_goal(*goal, goal_id=goal_id)
        except DdriveError as exc:  # a value out of range: said, not sent
            server.publish_status(str(exc), StatusLevel.Error, id="command")
            with teleop.lock:
                teleop.cmd = teleop.goal = None
        robot.clock.sleep(period)
