"""The latest decoded telemetry, one small immutable dataclass per robot message, and
``TelemetryDecoder``, which turns a decoded frame of a robot into one of them.

Field names are the DBC's signal names; units are SI as the DBC gives them. ``timestamp``
is the bus timestamp of the frame, in seconds (python-can's ``Message.timestamp``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .dbc import Frame, Protocol


def wrap(theta: float) -> float:
    """``theta`` wrapped to (-pi, pi] (the firmware's convention for headings)."""
    wrapped = math.atan2(math.sin(theta), math.cos(theta))
    return math.pi if wrapped == -math.pi else wrapped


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

    def decode(self, frame: Frame) -> Telemetry | None:
        """The telemetry value of ``frame``; ``None`` for a message that carries none."""
        s = frame.signals
        ts = frame.timestamp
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
                value=None if raw is None else float(raw),
                timestamp=ts,
            )
        return None
