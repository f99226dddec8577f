"""The MCAP / Foxglove view of the bus (docs/foxglove.md): one channel layout, shared by
``ddrive record FILE.mcap``, ``ddrive log-to-mcap`` and the live ``ddrive foxglove`` server.

``Relay`` turns CAN frames into messages on a ``foxglove.Context``'s channels: the raw frame
(``/ddrive/can``), each DBC message decoded in physical units (``/ddrive/<NAME>``, a JSON
schema built from the DBC), transforms, paths, the robot and its goals as a scene, and a log
of state changes, faults and warnings. Whatever sink is attached to the context (an MCAP
file, the WebSocket server) receives them. ``read_frames`` gives the raw frames of an MCAP
back as ``can.Message``s, byte for byte.
"""

from __future__ import annotations

import configparser
import json
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .dbc import BROADCAST_NODE, MSG_MASK, Protocol
from .errors import DdriveError

if TYPE_CHECKING:
    import can
    import foxglove
    from cantools.database.can import Message

RAW_TOPIC = "/ddrive/can"
TF_TOPIC = "/tf"
ODOM_PATH_TOPIC = "/ddrive/odom_path"
TRUTH_PATH_TOPIC = "/ddrive/truth_path"
ROBOT_TOPIC = "/ddrive/robot"
GOALS_TOPIC = "/ddrive/goals"
LOG_TOPIC = "/ddrive/log"

#: The raw channel's JSON schema (docs/foxglove.md §1).
RAW_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "ddrive.CanFrame",
    "properties": {
        "id": {"type": "integer", "minimum": 0, "maximum": 0x1FFFFFFF},
        "data": {"type": "string", "pattern": "^([0-9a-f]{2})*$"},
        "direction": {"type": "string", "enum": ["rx", "tx"]},
    },
    "required": ["id", "data", "direction"],
    "additionalProperties": False,
}

#: Paths: a pose is kept when the robot moved this far (m) or turned this much (rad) ...
PATH_STEP_M = 0.005
PATH_STEP_RAD = 0.02
#: ... at most this many poses (the oldest go), published at most every PATH_PERIOD_NS.
PATH_MAX = 20000
PATH_PERIOD_NS = 200_000_000
#: The robot's scene and world→odom are repeated at this period, so that a seek finds them.
SCENE_PERIOD_NS = 1_000_000_000
#: Frames held while the time base is unknown: lockstep is recognised by a SIM_STEP or
#: SIM_CLOCK within this much bus time of the first frame.
DETECT_NS = 1_000_000_000


def direction(protocol: Protocol, arbitration_id: int) -> str:
    """``rx`` for a frame the firmware receives (a DBC message the host sends to the robot,
    or a foreign id, which reaches its filter), ``tx`` for the firmware's and the
    simulator's frames (and SIM_STEP, which the simulator consumes)."""
    found = protocol.message_for(arbitration_id)
    if found is None:
        return "rx"
    message = found[1]
    if "Host" in message.senders and "Sim" not in message.receivers:
        return "rx"
    return "tx"


def message_schema(message: Message) -> dict[str, Any]:
    """A JSON schema of one decoded DBC message: every signal, its unit as description."""
    props: dict[str, Any] = {}
    for sig in message.signals:
        is_int = sig.scale == int(sig.scale) and sig.offset == int(sig.offset)
        props[sig.name] = {
            "type": "integer" if is_int else "number",
            "description": sig.unit or "",
        }
    props["node"] = {"type": "integer", "description": "node id of the frame"}
    required = [s.name for s in message.signals if s.multiplexer_ids is None]
    return {
        "type": "object",
        "title": f"ddrive.{message.name}",
        "properties": props,
        "required": [*required, "node"],
    }


@dataclass(frozen=True)
class Geometry:
    """What the scene draws of the robot: track and wheel radius (m)."""

    wheel_separation: float
    wheel_radius: float


def find_robot_file() -> Path | None:
    """``robots/default.ini`` in the nearest directory above the package, if any."""
    for parent in Path(__file__).resolve().parents:
        candidate = parent / "robots" / "default.ini"
        if candidate.is_file():
            return candidate
    return None


def load_geometry(path: Path | None) -> Geometry | None:
    """The geometry of a robot file (docs/robots.md); keys it lacks come from the default
    robot file. ``None`` when neither is found (the scene then waits for the parameters)."""
    cp = configparser.ConfigParser(inline_comment_prefixes=(";", "#"), comment_prefixes=(";", "#"))
    default = find_robot_file()
    try:
        if default is not None:
            cp.read(default)
        if path is not None:
            if not path.is_file():
                raise DdriveError(f"no robot file {path}: give one of robots/*.ini")
            cp.read(path)
        if not cp.has_section("body") or not cp.has_section("wheel"):
            return None
        return Geometry(cp.getfloat("body", "wheel_separation_m"), cp.getfloat("wheel", "radius_m"))
    except (configparser.Error, ValueError) as exc:
        raise DdriveError(f"cannot read the robot file {path or default}: {exc}") from exc


def _quat(theta: float) -> foxglove.messages.Quaternion:
    from foxglove.messages import Quaternion

    return Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def _stamp(ns: int) -> Any:
    from foxglove import messages

    return messages.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


class Relay:
    """Frames in, Foxglove messages out, on the channels of ``context`` (docs/foxglove.md).

    ``frame(msg)`` takes each frame in bus order. Timestamps are simulated time under
    lockstep (the SIM_CLOCK that ends a frame's grant) and bus time (``msg.timestamp``)
    otherwise; ``close()`` writes what is still held.
    """

    def __init__(
        self,
        context: foxglove.Context,
        protocol: Protocol | None = None,
        node: int = 1,
        geometry: Geometry | None = None,
    ) -> None:
        import foxglove
        from foxglove import channels

        self.protocol = protocol or Protocol.load()
        self.node = node
        self.geometry = geometry
        self.frames = 0
        self._ctx = context
        self.raw = foxglove.Channel(RAW_TOPIC, schema=RAW_SCHEMA, context=context)
        self.decoded: dict[str, foxglove.Channel] = {
            m.name: foxglove.Channel(f"/ddrive/{m.name}", schema=message_schema(m), context=context)
            for m in self.protocol.db.messages
        }
        self.tf = channels.FrameTransformChannel(TF_TOPIC, context=context)
        self.odom_path = channels.PosesInFrameChannel(ODOM_PATH_TOPIC, context=context)
        self.truth_path = channels.PosesInFrameChannel(TRUTH_PATH_TOPIC, context=context)
        self.robot = channels.SceneUpdateChannel(ROBOT_TOPIC, context=context)
        self.goals = channels.SceneUpdateChannel(GOALS_TOPIC, context=context)
        self.log = channels.LogChannel(LOG_TOPIC, context=context)
        self._sim_bits = {
            self.protocol.message(n).frame_id & MSG_MASK for n in ("SIM_STEP", "SIM_CLOCK")
        }
        self._clock_id = self.protocol.frame_id("SIM_CLOCK", node)
        self._lockstep: bool | None = None
        self._held: list[can.Message] = []
        self._first_ns: int | None = None
        self._sim_ns: int | None = None
        #: per frame, the path's (x, y, theta) and its Pose, built once (a path is published whole)
        self._paths: dict[str, list[tuple[float, float, float, Any]]] = {"odom": [], "world": []}
        self._path_sent: dict[str, int] = {}
        self._scene_sent: int | None = None
        self._state: int | None = None
        self._faults = 0
        self._warnings = 0
        self._targets: dict[int, tuple[float, float, float]] = {}
        self._goal_status: dict[int, str] = {}

    # ------------------------------------------------------------------ time base
    def frame(self, msg: can.Message) -> None:
        """Take one frame (bus order); error and remote frames are not CAN data: skipped."""
        if msg.is_error_frame or msg.is_remote_frame:
            return
        bus_ns = round(msg.timestamp * 1e9)
        if self._first_ns is None:
            self._first_ns = bus_ns
        # a SIM_STEP at 0x01D (node 0) grants every simulator: no DBC name, the msg bits say
        bits = msg.arbitration_id & MSG_MASK
        if bits in self._sim_bits:
            self._lockstep = True
        if self._lockstep is None:
            self._held.append(msg)
            if bus_ns - self._first_ns >= DETECT_NS:
                self._lockstep = False
                self._release(None)
            return
        if not self._lockstep:
            self._emit(msg, bus_ns)
            return
        self._held.append(msg)
        if msg.arbitration_id == self._clock_id:
            decoded = self.protocol.decode(msg)
            if decoded is not None:
                self._sim_ns = int(decoded.signals["time_us"]) * 1000
            self._release(self._sim_ns)

    def close(self) -> None:
        """Write the frames still held (stamped as well as can be known)."""
        self._release(self._sim_ns if self._lockstep else None)

    def _release(self, ns: int | None) -> None:
        held, self._held = self._held, []
        for msg in held:
            self._emit(msg, ns if ns is not None else round(msg.timestamp * 1e9))

    # ------------------------------------------------------------------ channels
    def _emit(self, msg: can.Message, ns: int) -> None:
        from cantools.database.errors import DecodeError

        self.frames += 1
        data = bytes(msg.data)
        self.raw.log(
            {
                "id": msg.arbitration_id,
                "data": data.hex(),
                "direction": direction(self.protocol, msg.arbitration_id),
            },
            log_time=ns,
        )
        try:
            frame = self.protocol.decode(msg)
        except (DecodeError, ValueError, KeyError):
            return
        if frame is None:
            return
        signals = dict(frame.signals)
        self.decoded[frame.name].log({**signals, "node": frame.node}, log_time=ns)
        if frame.node not in (self.node, BROADCAST_NODE):
            return
        handler = getattr(self, f"_on_{frame.name.lower()}", None)
        if handler is not None:
            handler(signals, ns)
        if self._scene_sent is None or ns - self._scene_sent >= SCENE_PERIOD_NS:
            self._scene(ns)

    def _scene(self, ns: int) -> None:
        from foxglove.messages import FrameTransform, Vector3

        self._scene_sent = ns
        # odometry starts where the plant does: odom is world until SET_POSE says otherwise
        self.tf.log(
            FrameTransform(
                timestamp=_stamp(ns),
                parent_frame_id="world",
                child_frame_id="odom",
                translation=Vector3(),
                rotation=_quat(0.0),
            ),
            log_time=ns,
        )
        if self.geometry is not None:
            self.robot.log(self._robot_scene(ns), log_time=ns)

    def _robot_scene(self, ns: int) -> Any:
        from foxglove.messages import (
            Color,
            CubePrimitive,
            CylinderPrimitive,
            Pose,
            SceneEntity,
            SceneUpdate,
            Vector3,
        )

        assert self.geometry is not None
        track, r = self.geometry.wheel_separation, self.geometry.wheel_radius
        # the robot file has no body outline: a plate as long as the track is wide,
        # inside the wheels, at wheel-centre height
        body = CubePrimitive(
            pose=Pose(position=Vector3(x=0.0, y=0.0, z=r), orientation=_quat(0.0)),
            size=Vector3(x=track, y=track - 2 * 0.02, z=0.02),
            color=Color(r=0.2, g=0.4, b=0.8, a=0.8),
        )
        from foxglove.messages import Quaternion

        wheel_axis = Quaternion(x=math.sqrt(0.5), y=0.0, z=0.0, w=math.sqrt(0.5))
        wheels = [
            CylinderPrimitive(
                pose=Pose(position=Vector3(x=0.0, y=side * track / 2, z=r), orientation=wheel_axis),
                size=Vector3(x=2 * r, y=2 * r, z=0.02),
                bottom_scale=1.0,
                top_scale=1.0,
                color=Color(r=0.1, g=0.1, b=0.1, a=1.0),
            )
            for side in (1, -1)
        ]
        return SceneUpdate(
            entities=[
                SceneEntity(
                    timestamp=_stamp(ns),
                    frame_id="base_link",
                    id="robot",
                    frame_locked=True,
                    cubes=[body],
                    cylinders=wheels,
                )
            ]
        )

    def _pose(self, frame: str, child: str, topic: Any, s: dict[str, Any], ns: int) -> None:
        from foxglove.messages import FrameTransform, Pose, PosesInFrame, Vector3

        x, y, th = float(s["x"]), float(s["y"]), float(s["theta"])
        self.tf.log(
            FrameTransform(
                timestamp=_stamp(ns),
                parent_frame_id=frame,
                child_frame_id=child,
                translation=Vector3(x=x, y=y, z=0.0),
                rotation=_quat(th),
            ),
            log_time=ns,
        )
        path = self._paths[frame]
        if path:
            px, py, pth, _ = path[-1]
            if math.hypot(x - px, y - py) < PATH_STEP_M and abs(th - pth) < PATH_STEP_RAD:
                return
        path.append((x, y, th, Pose(position=Vector3(x=x, y=y, z=0.0), orientation=_quat(th))))
        del path[:-PATH_MAX]
        sent = self._path_sent.get(frame)
        if sent is not None and ns - sent < PATH_PERIOD_NS:
            return
        self._path_sent[frame] = ns
        poses = [p[3] for p in path]
        topic.log(PosesInFrame(timestamp=_stamp(ns), frame_id=frame, poses=poses), log_time=ns)

    def _on_odom_pose(self, s: dict[str, Any], ns: int) -> None:
        self._pose("odom", "base_link", self.odom_path, s, ns)

    def _on_sim_truth(self, s: dict[str, Any], ns: int) -> None:
        self._pose("world", "truth", self.truth_path, s, ns)

    def _on_param_response(self, s: dict[str, Any], _ns: int) -> None:
        """The robot's own geometry, when its parameters go by, replaces the file's."""
        info = self.protocol.param_by_index(int(s["index"]))
        if info is None or info.name not in ("wheel_radius", "wheel_separation"):
            return
        value = float(s[info.signal])
        g = self.geometry or Geometry(value, value)
        self.geometry = (
            Geometry(g.wheel_separation, value)
            if info.name == "wheel_radius"
            else Geometry(value, g.wheel_radius)
        )
        self._scene_sent = None

    def _on_heartbeat(self, s: dict[str, Any], ns: int) -> None:
        from foxglove.messages import LogLevel

        state, faults, warnings = int(s["state"]), int(s["faults"]), int(s["warnings"])
        states = self.protocol.choices("HEARTBEAT", "state")
        if state != self._state:
            was = "" if self._state is None else f" (was {states.get(self._state, self._state)})"
            level = LogLevel.Error if states.get(state) in ("FAULT", "ESTOP") else LogLevel.Info
            self._log(level, f"state {states.get(state, state)}{was}", ns)
            self._state = state
        new = faults & ~self._faults
        if new:
            names = ", ".join(self.protocol.bit_names("HEARTBEAT", "faults", new))
            self._log(LogLevel.Error, f"fault {names}", ns)
        self._faults = faults
        for bits, verb in ((warnings & ~self._warnings, "on"), (self._warnings & ~warnings, "off")):
            if bits:
                names = ", ".join(self.protocol.bit_names("HEARTBEAT", "warnings", bits))
                self._log(LogLevel.Warning, f"warning {names} {verb}", ns)
        self._warnings = warnings

    def _log(self, level: Any, text: str, ns: int) -> None:
        from foxglove.messages import Log

        self.log.log(
            Log(timestamp=_stamp(ns), level=level, message=text, name=f"node {self.node}"),
            log_time=ns,
        )

    def _on_cmd_goto(self, s: dict[str, Any], _ns: int) -> None:
        self._targets[int(s["goal_id"])] = (float(s["x"]), float(s["y"]), float(s["theta"]))

    def _on_goal_status(self, s: dict[str, Any], ns: int) -> None:
        from foxglove.messages import (
            ArrowPrimitive,
            Color,
            LogLevel,
            Pose,
            SceneEntity,
            SceneUpdate,
            TextPrimitive,
            Vector3,
        )

        goal = int(s["goal_id"])
        status = self.protocol.choices("GOAL_STATUS", "status").get(int(s["status"]), "?")
        if goal == 0 or self._goal_status.get(goal) == status:
            return
        self._goal_status[goal] = status
        reason = self.protocol.choices("GOAL_STATUS", "reason").get(int(s["reason"]), "")
        why = f" ({reason})" if reason not in ("", "NONE") else ""
        self._log(LogLevel.Info, f"goal {goal} {status}{why}", ns)
        target = self._targets.get(goal)
        if target is None:
            return
        x, y, th = target
        color = {
            "ACTIVE": Color(r=1.0, g=0.8, b=0.0, a=1.0),
            "REACHED": Color(r=0.1, g=0.8, b=0.1, a=1.0),
        }.get(status, Color(r=0.9, g=0.1, b=0.1, a=1.0))
        pose = Pose(position=Vector3(x=x, y=y, z=0.0), orientation=_quat(th))
        entity = SceneEntity(
            timestamp=_stamp(ns),
            frame_id="odom",
            id=f"goal-{goal}",
            arrows=[
                ArrowPrimitive(
                    pose=pose,
                    shaft_length=0.15,
                    shaft_diameter=0.02,
                    head_length=0.05,
                    head_diameter=0.05,
                    color=color,
                )
            ],
            texts=[
                TextPrimitive(
                    pose=Pose(position=Vector3(x=x, y=y, z=0.1), orientation=_quat(0.0)),
                    billboard=True,
                    font_size=14.0,
                    scale_invariant=True,
                    color=color,
                    text=f"goal {goal}: {status}",
                )
            ],
        )
        self.goals.log(SceneUpdate(entities=[entity]), log_time=ns)


class McapListener:
    """A ``can.Listener`` writing the Relay's channels to an MCAP file (``ddrive record``)."""

    def __init__(self, path: Path, node: int = 1, geometry: Geometry | None = None) -> None:
        import foxglove

        self._ctx = foxglove.Context()
        try:
            self._writer = foxglove.open_mcap(path, allow_overwrite=True, context=self._ctx)
        except Exception as exc:  # the SDK raises its own error for an unwritable path
            raise DdriveError(f"cannot write {path}: {exc}") from exc
        self.relay = Relay(self._ctx, node=node, geometry=geometry)
        self._closed = False

    def __call__(self, msg: can.Message) -> None:
        self.on_message_received(msg)

    def on_message_received(self, msg: can.Message) -> None:
        self.relay.frame(msg)

    def on_error(self, exc: Exception) -> None:
        raise exc

    def stop(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.relay.close()
        self._writer.close()


def write_mcap(frames: Iterator[can.Message], path: Path, **kwargs: Any) -> int:
    """Write ``frames`` to an MCAP at ``path``; the number written."""
    listener = McapListener(path, **kwargs)
    try:
        for msg in frames:
            listener.on_message_received(msg)
    finally:
        listener.stop()
    return listener.relay.frames


def read_frames(path: Path, directions: tuple[str, ...] = ("rx", "tx")) -> Iterator[can.Message]:
    """The raw frames of a ddrive MCAP, in bus (file) order, as ``can.Message``s stamped with
    their log time; only those of ``directions``. One clear ``DdriveError`` for a file that
    is missing, damaged or not a ddrive recording."""
    import can
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    if not path.is_file():
        raise DdriveError(f"no recording {path}: record one with `ddrive record {path}`")
    try:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None or not any(c.topic == RAW_TOPIC for c in summary.channels.values()):
                raise DdriveError(
                    f"{path} has no {RAW_TOPIC} channel: not a ddrive recording "
                    "(write one with `ddrive record FILE.mcap`)"
                )
            for _schema, _channel, message in reader.iter_messages(
                topics=[RAW_TOPIC], log_time_order=False
            ):
                raw = json.loads(message.data)
                if raw["direction"] not in directions:
                    continue
                data = bytes.fromhex(raw["data"])
                yield can.Message(
                    timestamp=message.log_time / 1e9,
                    arbitration_id=int(raw["id"]),
                    is_extended_id=int(raw["id"]) > 0x7FF,
                    data=data,
                    dlc=len(data),
                    channel=None,
                )
    except DdriveError:
        raise
    except (McapError, OSError, ValueError, KeyError, TypeError, EOFError) as exc:
        raise DdriveError(
            f"cannot read {path} as an MCAP recording ({type(exc).__name__}: {exc})"
        ) from exc


@contextmanager
def open_log(path: Path) -> Iterator[Any]:
    """``can.LogReader(path)``, or the raw frames of an .mcap (``ddrive plot``)."""
    import can

    if path.suffix.lower() == ".mcap":
        yield read_frames(path)
        return
    with can.LogReader(path) as reader:
        yield reader
