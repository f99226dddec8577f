"""The latest decoded telemetry, one small immutable dataclass per robot message.

Field names are the DBC's signal names; units are SI as the DBC gives them. ``timestamp``
is the bus timestamp of the frame, in seconds (python-can's ``Message.timestamp``).
"""

from __future__ import annotations

from dataclasses import dataclass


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


Telemetry = Heartbeat | Pose | Twist | Wheels | Power | ParamResponse | GoalStatus
