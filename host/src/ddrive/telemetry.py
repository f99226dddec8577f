"""The latest decoded telemetry, one small immutable dataclass per robot message, and
``TelemetryDecoder``, which turns a decoded frame of a robot into one of them.

Field names are the DBC's signal names; units are SI as the DBC gives them. ``timestamp``
is when the host received the frame, in seconds of the Robot's clock (``Robot.clock``: the
wall clock's ``time.monotonic``, or simulated time under lockstep), so that rates and
delays can be computed against ``robot.clock.now()``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

from .errors import OutOfRange

if TYPE_CHECKING:
    from .dbc import Frame, Protocol


def wrap(theta: float) -> float:
    """``theta`` wrapped to (-pi, pi] (the firmware's convention for headings)."""
    wrapped = math.atan2(math.sin(theta), math.cos(theta))
    return math.pi if wrapped == -math.pi else wrapped


def physical(raw: int, scale: float, offset: float = 0.0) -> float:
    """``raw`` x ``scale`` + ``offset`` as the decimal the DBC means (450 x 0.001 is 0.45,
    not 0.44999999999999996); an ``int`` when scale and offset are whole numbers."""
    if float(scale).is_integer() and float(offset).is_integer():
        return int(raw * int(scale) + int(offset))
    return float(Fraction(raw) * Fraction(str(scale)) + Fraction(str(offset)))


def check_heading(theta: float, what: str = "theta") -> float:
    """``theta`` (rad) if it lies in -pi..pi, else ``OutOfRange``: a heading given in
    degrees (90) must not be wrapped silently as radians."""
    if not (math.isfinite(theta) and abs(theta) <= math.pi + 1e-9):
        raise OutOfRange(
            f"{what} = {theta:g} rad is outside -pi..pi: give radians "
            f"(math.radians({theta:g}) for {theta:g} deg)"
        )
    return max(-math.pi, min(math.pi, theta))


@dataclass(frozen=True)
class Heartbeat:
    """``HEARTBEAT``: state, latched fault names, live warning names, counters."""

    state: str
    faults: tuple[str, ...]
    warnings: tuple[str, ...]
    rx_errors: int
    counter: int
    timestamp: float


@dataclass(frozen=True)
class Pose:
    """``ODOM_POSE`` or ``SIM_TRUTH``: axle midpoint position (m) and heading (rad)."""

    x: float
    y: float
    theta: float
    timestamp: float


@dataclass(frozen=True)
class Twist:
    """``ODOM_TWIST``: body velocity, linear (m/s) and angular (rad/s)."""

    linear: float
    angular: float
    timestamp: float


@dataclass(frozen=True)
class Wheels:
    """``WHEEL_STATE``: wheel speeds (rad/s) and motor voltages (V)."""

    left_speed: float
    right_speed: float
    left_voltage: float
    right_voltage: float
    timestamp: float


@dataclass(frozen=True)
class Power:
    """``POWER_STATE``: motor currents (A) and battery voltage (V)."""

    left_current: float
    right_current: float
    battery_voltage: float
    timestamp: float


@dataclass(frozen=True)
class ParamResponse:
    """``PARAM_RESPONSE``: operation, parameter name, status, value in force (physical)."""

    op: str
    name: str | None
    index: int
    status: str
    value: float | None
    timestamp: float


@dataclass(frozen=True)
class CalibStatus:
    """``CALIB_STATUS``: the calibration's step, the side a failure concerns, percent done,
    the last result (names from the DBC's value tables)."""

    step: str
    side: int
    progress: int
    result: str
    timestamp: float


@dataclass(frozen=True)
class Calibration:
    """What ``Robot.calibrate()`` found: the result name, and the motor constants and speed
    gains before and after (physical units; equal when the result is not ``OK``)."""

    result: str
    before: dict[str, float]
    after: dict[str, float]
    side: int = 0

    @property
    def ok(self) -> bool:
        """True when the result is ``OK`` (the new values are in force)."""
        return self.result == "OK"


@dataclass(frozen=True)
class GoalStatus:
    """``GOAL_STATUS``: the active (or last) goal, its status, why it last changed, goals
    waiting after it, distance (m) and heading error (rad) to it."""

    goal_id: int
    status: str
    reason: str
    queued: int
    distance: float
    heading_error: float
    timestamp: float


#: A goal: ``(x, y)`` (m, any heading) or ``(x, y, theta)`` (m, m, rad in -pi..pi;
#: ``theta`` ``None``: any heading), in the odometry frame.
Goal = Sequence[float | None]
#: ``progress(index, distance_m)``: 0-based index of the active goal, distance left to it.
GoalProgress = Callable[[int, float], None]


@dataclass(frozen=True)
class GoalResult:
    """The last goal, the pose at rest after reaching it (odometry, and ``SIM_TRUTH``
    when the simulator sends it), and the time taken.

    ``world_from_odom`` is where the odometry frame lay in the world (the simulator's
    truth frame) when the goal was sent, as ``(x, y, theta)``: the goal, given in the
    odometry frame, is compared with ``SIM_TRUTH`` through it (``Robot.world_from_odom``).
    """

    goal: tuple[float, float, float | None]
    seconds: float
    odom: Pose
    truth: Pose | None
    world_from_odom: tuple[float, float, float] | None = None

    def _error(
        self, pose: Pose, goal: tuple[float, float, float | None]
    ) -> tuple[float, float | None]:
        gx, gy, gth = goal
        dist = math.hypot(pose.x - gx, pose.y - gy)
        return dist, None if gth is None else wrap(pose.theta - gth)

    @property
    def odom_error(self) -> tuple[float, float | None]:
        """(distance m, heading rad or ``None`` for any heading) of the odometry pose."""
        return self._error(self.odom, self.goal)

    @property
    def goal_in_world(self) -> tuple[float, float, float | None] | None:
        """The goal in the truth frame (``None`` where the frame is unknown)."""
        if self.world_from_odom is None:
            return None
        x, y, theta = self.goal
        wx, wy, wth = compose(self.world_from_odom, (x, y, theta or 0.0))
        return wx, wy, None if theta is None else wth

    @property
    def truth_error(self) -> tuple[float, float | None] | None:
        """The same against ``SIM_TRUTH``, the goal taken to the truth frame;
        ``None`` without SIM_TRUTH or without the frame (the comparison is void)."""
        goal = self.goal_in_world
        return None if self.truth is None or goal is None else self._error(self.truth, goal)

    def lines(self) -> list[str]:
        """The final pose errors for people: odometry, then SIM_TRUTH (or why not)."""

        def fmt(label: str, err: tuple[float, float | None]) -> str:
            heading = "any heading" if err[1] is None else f"{math.degrees(abs(err[1])):7.3f} deg"
            return f"final pose error ({label}): {err[0] * 1000:8.2f} mm  {heading}"

        out = [fmt("ODOM_POSE", self.odom_error)]
        truth = self.truth_error
        if truth is not None:
            out.append(fmt("SIM_TRUTH", truth))
        elif self.truth is not None:
            out.append(
                "SIM_TRUTH comparison void: the odometry frame's place in the world is unknown"
            )
        else:
            out.append("no SIM_TRUTH on the bus")
        return out


Frame2D = tuple[float, float, float]


def compose(a: Frame2D, b: Frame2D) -> Frame2D:
    """The planar transform ``a`` then ``b`` (``b`` given in ``a``'s frame): ``a ∘ b``."""
    ax, ay, at = a
    bx, by, bt = b
    c, s = math.cos(at), math.sin(at)
    return ax + c * bx - s * by, ay + s * bx + c * by, wrap(at + bt)


def inverse(a: Frame2D) -> Frame2D:
    """The transform that undoes ``a``."""
    ax, ay, at = a
    c, s = math.cos(at), math.sin(at)
    return -c * ax - s * ay, s * ax - c * ay, wrap(-at)


Telemetry = Heartbeat | Pose | Twist | Wheels | Power | ParamResponse | CalibStatus | GoalStatus


class TelemetryDecoder:
    """A robot's (or the simulator's) frames, decoded by ``protocol``, as telemetry values;
    state, operation and status numbers become the DBC's value-table names."""

    def __init__(self, protocol: Protocol) -> None:
        self.protocol = protocol
        p = protocol
        self._states = p.choices("HEARTBEAT", "state")
        self._resp_ops = p.choices("PARAM_RESPONSE", "op")
        self._statuses = p.choices("PARAM_RESPONSE", "status")
        self._goal_statuses = p.choices("GOAL_STATUS", "status")
        self._goal_reasons = p.choices("GOAL_STATUS", "reason")
        #: The messages a robot or the simulator sends (the DBC's senders).
        self.rx_names = frozenset(
            m.name for m in p.db.messages if any(s in ("Robot", "Sim") for s in m.senders)
        )

    def decode(self, frame: Frame, timestamp: float | None = None) -> Telemetry | None:
        """The telemetry value of ``frame``, stamped ``timestamp`` (default the frame's);
        ``None`` for a message that carries none."""
        s = frame.signals
        ts = frame.timestamp if timestamp is None else timestamp
        name = frame.name
        if name == "HEARTBEAT":
            state = int(s["state"])
            return Heartbeat(
                state=self._states.get(state, f"UNKNOWN({state})"),
                faults=self.protocol.bit_names(name, "faults", int(s["faults"])),
                warnings=self.protocol.bit_names(name, "warnings", int(s["warnings"])),
                rx_errors=int(s["rx_errors"]),
                counter=int(s["counter"]),
                timestamp=ts,
            )
        if name in ("ODOM_POSE", "SIM_TRUTH"):
            return Pose(float(s["x"]), float(s["y"]), float(s["theta"]), ts)
        if name == "ODOM_TWIST":
            return Twist(float(s["linear"]), float(s["angular"]), ts)
        if name == "WHEEL_STATE":
            return Wheels(
                float(s["left_speed"]),
                float(s["right_speed"]),
                float(s["left_voltage"]),
                float(s["right_voltage"]),
                ts,
            )
        if name == "POWER_STATE":
            return Power(
                float(s["left_current"]),
                float(s["right_current"]),
                float(s["battery_voltage"]),
                ts,
            )
        if name == "CALIB_STATUS":
            steps = self.protocol.choices(name, "step")
            results = self.protocol.choices(name, "result")
            step, result = int(s["step"]), int(s["result"])
            return CalibStatus(
                step=steps.get(step, str(step)),
                side=int(s["side"]),
                progress=int(s["progress"]),
                result=results.get(result, str(result)),
                timestamp=ts,
            )
        if name == "GOAL_STATUS":
            status, reason = int(s["status"]), int(s["reason"])
            return GoalStatus(
                goal_id=int(s["goal_id"]),
                status=self._goal_statuses.get(status, str(status)),
                reason=self._goal_reasons.get(reason, str(reason)),
                queued=int(s["queued"]),
                distance=float(s["distance"]),
                heading_error=float(s["heading_error"]),
                timestamp=ts,
            )
        if name == "PARAM_RESPONSE":
            index = int(s["index"])
            info = self.protocol.param_by_index(index)
            raw = s.get(info.signal) if info else None
            op, status = int(s["op"]), int(s["status"])
            return ParamResponse(
                op=self._resp_ops.get(op, str(op)),
                name=info.name if info else None,
                index=index,
                status=self._statuses.get(status, str(status)),
                value=None if raw is None or info is None
                else physical(round(float(raw) / info.scale), info.scale),
                timestamp=ts,
            )
        return None
