"""``Robot``: one ddrive base on an open CAN bus.

A ``can.Notifier`` (or, in lockstep, the ``SimClock`` while it sleeps) feeds every
frame from the bus to a listener that keeps the latest decoded telemetry of this node.
Requests are sent as single frames; every wait has a timeout and raises a ``ddrive``
error rather than hang.
"""

from __future__ import annotations

import enum
import logging
import math
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from types import TracebackType
from typing import Any, Final, Generic, NoReturn, TypeVar, overload

import can
from cantools.database.errors import DecodeError

from .clock import POLL_S, Clock, held_signals
from .dbc import BROADCAST_NODE, Frame, Protocol, SignalValue, check_node, split_id
from .errors import (
    BusError,
    CalibrationError,
    DdriveError,
    NodeBusy,
    NoResponse,
    OutOfRange,
    RobotClosed,
    StateError,
)
from .goals import GoalHandle, check_timeout, follow, start_follow
from .lock import NodeLock
from .params import ParamsMixin
from .telemetry import (
    Calibration,
    CalibStatus,
    Frame2D,
    Goal,
    GoalProgress,
    GoalResult,
    GoalStatus,
    Heartbeat,
    ParamResponse,
    Pose,
    Power,
    Telemetry,
    TelemetryDecoder,
    Twist,
    Wheels,
    check_heading,
    compose,
    inverse,
)

__all__ = ["Robot"]

log = logging.getLogger(__name__)

T = TypeVar("T")
Callback = Callable[[str, Telemetry], None]

#: DBC message name -> attribute of Robot holding its latest value.
TELEMETRY: Final = {
    "HEARTBEAT": "heartbeat",
    "ODOM_POSE": "pose",
    "ODOM_TWIST": "twist",
    "WHEEL_STATE": "wheels",
    "POWER_STATE": "power",
    "SIM_TRUTH": "truth",
    "CALIB_STATUS": "calib",
    "GOAL_STATUS": "goal_status",
}
#: What a calibration sets (docs/calibration.md).
CALIBRATED: Final = ("motor_resistance", "motor_back_emf", "speed_kp", "speed_ki")
#: Heartbeats after a state request that may still show the old state (one can be in
#: flight while the request is processed); past these the request was refused.
STATE_HEARTBEATS: Final = 3
#: How often blocked waits wake to look for a failed bus.
_POLL_S: Final = POLL_S


class ErrorTrap(can.Listener):
    """Keeps a ``can.Notifier`` alive through bus errors.

    It remembers the latest receive error (``error``, cleared by the next frame) and
    backs off ``backoff_s`` so that a bus that keeps failing does not spin the thread;
    a bus that recovers is read again.
    """

    def __init__(self, backoff_s: float = _POLL_S) -> None:
        self.error: Exception | None = None
        self.backoff_s = backoff_s

    def on_message_received(self, msg: can.Message) -> None:  # noqa: ARG002
        self.error = None

    def on_error(self, exc: Exception) -> None:
        self.error = exc
        log.debug("bus receive failed: %s", exc)
        time.sleep(self.backoff_s)


class _Listener(ErrorTrap):
    """Hands every received frame to its Robot (runs in the notifier's thread)."""

    def __init__(self, robot: Robot) -> None:
        super().__init__()
        self._robot = robot

    def on_message_received(self, msg: can.Message) -> None:
        super().on_message_received(msg)
        self._robot._on_message(msg)

    def on_messages_received(self, msgs: Sequence[can.Message]) -> None:
        """A batch in arrival order (``SimClock``: a grant's frames)."""
        if msgs:
            super().on_message_received(msgs[-1])
            self._robot._on_messages(msgs)

    def on_error(self, exc: Exception) -> None:
        super().on_error(exc)
        with self._robot._cond:
            self._robot._cond.notify_all()


class _Latest(Generic[T]):
    """A read-only attribute of ``Robot``: the latest value of one telemetry message
    (``TELEMETRY`` says which message is which attribute), or None before the first."""

    def __init__(self, kind: type[T], doc: str) -> None:
        self.kind = kind
        self.__doc__ = doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, robot: None, owner: type) -> _Latest[T]: ...
    @overload
    def __get__(self, robot: Robot, owner: type) -> T | None: ...
    def __get__(self, robot: Robot | None, owner: type) -> _Latest[T] | T | None:
        if robot is None:
            return self
        value = robot._latest.get(self.name)
        return value if isinstance(value, self.kind) else None

    def __set__(self, robot: Robot, value: object) -> NoReturn:
        raise AttributeError(f"Robot.{self.name} is read-only: the robot's telemetry sets it")


class Robot(ParamsMixin):
    """A ddrive robot base with node id ``node_id`` on ``bus``, an open ``can.BusABC``.

    The Robot never opens or shuts down the bus: its owner does. It starts a
    ``can.Notifier`` on the bus (a bus can feed only one notifier at a time; none with a
    ``SimClock``, which reads the bus itself while it sleeps) and stops it
    on ``close()`` or on leaving a ``with`` block, which also sends a zero velocity if this
    Robot commanded any motion.

    Times are seconds of ``clock`` (default the wall clock; a ``SimClock`` on the same bus
    for a simulator run with ``--lockstep``).

    Latest telemetry, ``None`` until seen: ``heartbeat``, ``pose``, ``twist``, ``wheels``,
    ``power``, ``truth`` (``SIM_TRUTH``, only from a simulator run with ``--truth``).
    """

    def __init__(
        self,
        bus: can.BusABC,
        node_id: int = 1,
        *,
        response_timeout: float = 1.0,
        protocol: Protocol | None = None,
        clock: Clock | None = None,
        disable_on_close: bool = True,
        take_over: bool = False,
        lock: bool = True,
        history_size: int = 10_000,
    ) -> None:
        self.bus = bus
        #: Every sleep, period and timeout of this Robot runs on this clock: the wall
        #: clock by default, simulated time with a ``SimClock`` (docs/lockstep.md).
        self.clock = clock if clock is not None else Clock()
        self.node_id = check_node(node_id)
        self.protocol = protocol if protocol is not None else Protocol.load()
        #: Default seconds to wait for a heartbeat or a parameter response.
        self.response_timeout = response_timeout
        #: Frames with a ddrive id for this node that would not decode (wrong length...).
        self.decode_errors = 0

        p = self.protocol
        #: frames -> telemetry values (telemetry.py)
        self._decoder = TelemetryDecoder(p)
        self._req_ops = {v: k for k, v in p.choices("PARAM_REQUEST", "op").items()}
        self._requests = {v: k for k, v in p.choices("SET_STATE", "request").items()}

        self._cond = threading.Condition()
        #: The E2E alive counter of the next frame, per protected message (docs/protocol.md).
        self._e2e_counters: dict[str, int] = {}
        #: Protected messages this Robot has sent; until then, each one's counter joins the
        #: robot's sequence from ALIVE_COUNTERS (docs/protocol.md section 9).
        self._e2e_sent: set[str] = set()
        self._latest: dict[str, Any] = {}
        self._heartbeats = 0
        #: Bus timestamps of the latest heartbeats (to tell those sent after a request).
        self._heartbeat_times: deque[float] = deque(maxlen=64)
        self._param_count = 0
        self._calib_count = 0
        # The first goal id comes from the clock (new_goal_id): another process's, or an
        # aborted goal's repeat would only feed the watchdog; in simulated time it is the
        # same in every run, so a lockstepped run repeats frame for frame (docs/lockstep.md).
        self._next_goal_id = 0
        self._param_log: deque[tuple[int, ParamResponse]] = deque(maxlen=64)
        self._param_lock = threading.Lock()
        self._callbacks: list[Callback] = []
        #: The latest ``history_size`` values of each telemetry message (``history()``).
        self._history: dict[str, deque[Telemetry]] = {
            attr: deque(maxlen=max(1, history_size)) for attr in TELEMETRY.values()
        }
        # Where the odometry frame lies in the truth frame (SIM_TRUTH), anchored on the
        # first (ODOM_POSE, SIM_TRUTH) pair after this time (-inf: the first seen)
        self._world_from_odom: Frame2D | None = None
        self._anchor_after: float | None = -math.inf
        self._moved = False
        self._closed = False
        #: ``close()`` sends DISABLE if this Robot enabled the robot or commanded motion
        #: and it is still ACTIVE (a script that ends leaves the robot IDLE).
        self.disable_on_close = disable_on_close
        self._enabled = False
        self._listener = _Listener(self)
        self._notifier: can.Notifier | None = None
        # one Robot per channel and node, in this process or another (lock.py)
        self._lock = _node_lock(bus, self.node_id, take_over) if lock else None
        try:
            # a notifier thread (wall clock), or the SimClock's reads while it sleeps
            self._notifier = self.clock.feed(bus, self._listener)
        except ValueError as exc:
            self._release_lock()
            raise BusError(
                f"{exc}: give the Robot a bus of its own, or stop the other can.Notifier"
            ) from exc
        except BaseException:
            self._release_lock()
            raise

    # ------------------------------------------------------------------ telemetry
    heartbeat = _Latest(Heartbeat, "Latest ``HEARTBEAT``.")
    pose = _Latest(Pose, "Latest ``ODOM_POSE``.")
    twist = _Latest(Twist, "Latest ``ODOM_TWIST``.")
    wheels = _Latest(Wheels, "Latest ``WHEEL_STATE``.")
    power = _Latest(Power, "Latest ``POWER_STATE``.")
    truth = _Latest(
        Pose, "Latest ``SIM_TRUTH`` (the simulator's true pose), if the simulator sends it."
    )
    calib = _Latest(
        CalibStatus, "Latest ``CALIB_STATUS`` (sent while CALIBRATING and when a calibration ends)."
    )
    goal_status = _Latest(GoalStatus, "Latest ``GOAL_STATUS``.")

    @property
    def state(self) -> enum.IntEnum | None:
        """The latest heartbeat's state as a ``ddrive.RobotState`` (``None`` before one)."""
        from .states import RobotState

        hb = self.heartbeat
        return None if hb is None else RobotState[hb.state]

    @property
    def faults(self) -> enum.IntFlag | None:
        """The latest heartbeat's latched faults as ``ddrive.RobotFault`` flags."""
        from .states import RobotFault, flags_from_names

        hb = self.heartbeat
        return None if hb is None else flags_from_names(RobotFault, hb.faults)

    @property
    def warnings(self) -> enum.IntFlag | None:
        """The latest heartbeat's live warnings as ``ddrive.RobotWarning`` flags."""
        from .states import RobotWarning, flags_from_names

        hb = self.heartbeat
        return None if hb is None else flags_from_names(RobotWarning, hb.warnings)

    @property
    def world_from_odom(self) -> Frame2D | None:
        """Where the odometry frame lies in the simulator's truth frame, ``(x, y, theta)``
        (m, m, rad): taken from the first ODOM_POSE and SIM_TRUTH this Robot sees, and
        again after each ``set_pose`` (``None`` until then, or without SIM_TRUTH). A goal
        (odometry frame) compared with SIM_TRUTH goes through it (``GoalResult``). It
        includes the odometry's error up to that moment; a reset by another program
        after it is not seen."""
        return self._world_from_odom

    def history(self, seconds: float) -> dict[str, dict[str, Any]]:
        """The telemetry of the last ``seconds`` of the Robot's clock as numpy arrays:
        ``{"pose": {"x": array, "y": ..., "timestamp": ...}, "wheels": {...}, ...}``, one
        entry per telemetry attribute seen (``pose``, ``twist``, ``wheels``, ``power``,
        ``truth``, ``heartbeat``, ...), one array per field, oldest first; strings and
        tuples (states, fault names) as object arrays. At most ``history_size`` samples
        of each are kept."""
        import dataclasses

        import numpy as np

        check_timeout(seconds, "history of")
        with self._cond:
            rings = {attr: list(ring) for attr, ring in self._history.items() if ring}
        stamps = [ring[-1].timestamp for ring in rings.values()]
        since = max(stamps, default=0.0) - seconds
        out: dict[str, dict[str, Any]] = {}
        for attr, values in rings.items():
            recent = [v for v in values if v.timestamp >= since]
            if not recent:
                continue
            columns: dict[str, Any] = {}
            for field in dataclasses.fields(recent[0]):
                column = [getattr(v, field.name) for v in recent]
                if all(isinstance(c, int | float) for c in column):
                    columns[field.name] = np.asarray(column, dtype=float)
                else:  # tuples stay whole: one object per sample
                    objects = np.empty(len(column), dtype=object)
                    objects[:] = column
                    columns[field.name] = objects
            out[attr] = columns
        return out

    def add_listener(self, callback: Callback) -> None:
        """Call ``callback(message_name, value)`` for each decoded frame of this node.

        It runs in the notifier's thread (with a ``SimClock``, in the thread that sleeps):
        keep it short. An exception it raises is logged.
        """
        with self._cond:
            self._callbacks.append(callback)

    def remove_listener(self, callback: Callback) -> None:
        """Stop calling ``callback``."""
        with self._cond:
            self._callbacks.remove(callback)

    # ------------------------------------------------------------------ waiting
    def wait_heartbeat(self, timeout: float | None = None) -> Heartbeat:
        """Wait for the next heartbeat (one that arrives after this call) and return it.

        Raises ``NoResponse`` if none comes within ``timeout`` seconds (default
        ``response_timeout``).
        """
        timeout = self.response_timeout if timeout is None else timeout
        with self._cond:
            start = self._heartbeats

        def ready() -> Heartbeat | None:
            return self.heartbeat if self._heartbeats > start else None

        return self._wait(ready, timeout, lambda: NoResponse(self._no_heartbeat(timeout)))

    def wait_for(
        self, predicate: Callable[[Robot], bool], timeout: float, what: str = "the condition"
    ) -> None:
        """Wait until ``predicate(robot)`` is true, re-checked on every received frame.

        Raises ``NoResponse`` naming ``what`` after ``timeout`` seconds.
        """

        def ready() -> bool | None:
            return True if predicate(self) else None

        self._wait(
            ready, timeout, lambda: NoResponse(f"timed out after {timeout:g} s waiting for {what}")
        )

    def _wait(
        self, ready: Callable[[], T | None], timeout: float, fail: Callable[[], DdriveError]
    ) -> T:
        check_timeout(timeout)
        clock = self.clock
        deadline = clock.deadline(timeout)  # outside the lock: a SimClock may talk first
        with self._cond:
            attempt = 0
            while True:
                self._check_alive()
                result = ready()
                if result is not None:
                    return result
                remaining = deadline - clock.now()
                if remaining <= 0:
                    raise fail()
                clock.wait(self._cond, min(remaining, _POLL_S), attempt)
                attempt += 1

    @property
    def closed(self) -> bool:
        """True once ``close()`` has been called."""
        return self._closed

    def taken_over(self) -> str | None:
        """Why another Robot took this one's node over (``take_over=True``), or ``None``."""
        return None if self._lock is None else self._lock.note()

    def _check_alive(self) -> None:
        if self._closed:
            raise RobotClosed(f"Robot node {self.node_id} is closed")
        if self._lock is not None and self._lock.taken_over is not None:
            raise NodeBusy(f"Robot node {self.node_id}: {self._lock.taken_over}")
        exc = self._listener.error or (self._notifier.exception if self._notifier else None)
        if exc is not None:
            raise BusError(f"receiving from {self.bus.channel_info} failed: {exc}") from exc

    def _no_heartbeat(self, timeout: float) -> str:
        lockstep = (
            ""
            if self.clock.simulated
            else "; a simulator run with --lockstep sends nothing until granted time: give "
            "the Robot a SimClock (Robot(bus, clock=ddrive.SimClock(bus)), `ddrive --lockstep`)"
        )
        return (
            f"no heartbeat from node {self.node_id} on {self.bus.channel_info} within "
            f"{timeout:g} s: is ddrive-sim running on this bus with this node id? (a "
            "`make run` on a kernel without CAN has its own guest, out of this bus's reach: "
            f"start ddrive-sim in the same `tools/vcan-run` session{lockstep})"
        )

    # ------------------------------------------------------------------ state requests
    def enable(self, timeout: float | None = None) -> Heartbeat:
        """``SET_STATE ENABLE``: IDLE -> ACTIVE, confirmed by a heartbeat (``StateError`` if
        the robot refuses, ``NoResponse`` if it is silent). Already ACTIVE: nothing is
        sent (the firmware would count a no-op request in ``rx_errors``)."""
        hb = self._state_now(timeout)
        if hb.state == "ACTIVE":
            return hb
        self._enabled = True
        return self._request_state(
            "SET_STATE",
            {"request": self._requests["ENABLE"]},
            "ACTIVE",
            lambda hb: hb.state == "ACTIVE",
            timeout,
        )

    def disable(self, timeout: float | None = None) -> Heartbeat:
        """``SET_STATE DISABLE``: ACTIVE -> IDLE, confirmed by a heartbeat. Already IDLE:
        nothing is sent."""
        hb = self._state_now(timeout)
        if hb.state == "IDLE":
            return hb
        return self._request_state(
            "SET_STATE",
            {"request": self._requests["DISABLE"]},
            "IDLE",
            lambda hb: hb.state == "IDLE",
            timeout,
        )

    def _state_now(self, timeout: float | None) -> Heartbeat:
        """The latest heartbeat, or the next one if none has come yet."""
        return self.heartbeat or self.wait_heartbeat(timeout)

    def estop(self, timeout: float | None = None, broadcast: bool = False) -> Heartbeat:
        """``ESTOP`` (to every node, id 0x000, if ``broadcast``), confirmed by a heartbeat."""
        return self._request_state(
            "ESTOP",
            {},
            "ESTOP",
            lambda hb: hb.state == "ESTOP",
            timeout,
            node=BROADCAST_NODE if broadcast else None,
        )

    def clear_faults(self, timeout: float | None = None) -> Heartbeat:
        """``CLEAR_FAULTS``: leaves FAULT or ESTOP for IDLE once the cause is gone;
        confirmed by a heartbeat with no latched fault."""
        return self._request_state(
            "CLEAR_FAULTS",
            {},
            "IDLE with no faults",
            lambda hb: hb.state not in ("FAULT", "ESTOP") and not hb.faults,
            timeout,
        )

    def calibrate(
        self,
        timeout: float = 60.0,
        progress: Callable[[CalibStatus], None] | None = None,
        save: bool = False,
    ) -> Calibration:
        """``SET_STATE CALIBRATE`` (IDLE only): the firmware measures its motors while the
        robot spins in place, sets ``motor_resistance``, ``motor_back_emf``, ``speed_kp`` and
        ``speed_ki`` and returns to IDLE (docs/calibration.md). ``progress`` is called with
        each ``CALIB_STATUS``; ``save`` SAVEs the new values when the result is OK.

        Returns the ``Calibration`` (before and after). Raises ``CalibrationError`` when the
        result is not OK (the old values stay), ``StateError`` if the robot is not IDLE,
        ``NoResponse`` if the run does not end within ``timeout`` seconds.
        """
        before = {k: self.param_get(k) for k in CALIBRATED}
        with self._cond:
            seen = self._calib_count

        def on_frame(_name: str, value: Telemetry) -> None:
            if progress is not None and isinstance(value, CalibStatus):
                progress(value)

        self.add_listener(on_frame)
        try:
            self._request_state(
                "SET_STATE",
                {"request": self._requests["CALIBRATE"]},
                "CALIBRATING",
                lambda hb: hb.state == "CALIBRATING" or self._calib_count > seen,
                None,
            )

            def ended() -> bool:
                st = self.calib
                return self._calib_count > seen and st is not None and st.result != "RUNNING"

            self.wait_for(lambda _r: ended(), timeout, "the calibration to end (CALIB_STATUS)")
        finally:
            self.remove_listener(on_frame)
        st = self.calib
        assert st is not None
        after = {k: self.param_get(k) for k in CALIBRATED}
        cal = Calibration(result=st.result, before=before, after=after, side=st.side)
        if not cal.ok:
            side = {1: " (left)", 2: " (right)"}.get(st.side, "")
            raise CalibrationError(
                f"calibration of node {self.node_id} ended {st.result}{side}: the old values "
                "stay (docs/calibration.md §4)",
                cal,
            )
        if save:
            self.param_save()
        return cal

    def _request_state(
        self,
        name: str,
        signals: Mapping[str, SignalValue],
        goal: str,
        reached: Callable[[Heartbeat], bool],
        timeout: float | None,
        node: int | None = None,
    ) -> Heartbeat:
        timeout = self.response_timeout if timeout is None else timeout
        with self._cond:
            start = self._heartbeats
        # Only heartbeats the bus received after the request may say it was refused: on a
        # loaded machine, older ones can still be on their way to us (the bus's own
        # receive stamps, python-can's Message.timestamp, on time.time()'s clock)
        sent_at = time.time()
        self._send(name, signals, node)

        def since_request() -> int:
            return sum(1 for t in self._heartbeat_times if t >= sent_at)

        def ready() -> Heartbeat | None:
            hb = self.heartbeat
            if hb is None or self._heartbeats <= start:
                return None
            if reached(hb):
                return hb
            if since_request() >= STATE_HEARTBEATS:
                raise self._refused(name, goal, hb)
            return None

        def fail() -> DdriveError:
            hb = self.heartbeat
            if hb is not None and self._heartbeats > start:
                return self._refused(name, goal, hb)
            return NoResponse(self._no_heartbeat(timeout))

        return self._wait(ready, timeout, fail)

    def _refused(self, request: str, goal: str, hb: Heartbeat) -> StateError:
        faults = ", ".join(hb.faults) or "none"
        if hb.state == "ESTOP" and request != "ESTOP":
            why = "it is in ESTOP: clear it first (`ddrive clear`)"
        elif hb.faults and request == "CLEAR_FAULTS":
            why = f"faults are still latched ({faults}): remove their cause, then clear again"
        elif hb.state == "FAULT":
            why = f"it is in FAULT (faults: {faults}): remove the cause, then `ddrive clear`"
        elif hb.state == "BOOT":
            why = "it is still booting: try again"
        elif request == "SET_STATE" and goal == "CALIBRATING":
            why = f"it is {hb.state}, and only IDLE can calibrate (`ddrive disable` first)"
        elif request == "SET_STATE" and goal == "IDLE":
            why = f"it is {hb.state}, and only ACTIVE can be disabled"
        else:
            why = f"it stayed {hb.state}"
        return StateError(
            f"node {self.node_id} did not reach {goal} after {request}: {why}", hb.state, hb.faults
        )

    def configure_from_file(
        self, path: str | os.PathLike[str], save: bool = True, timeout: float | None = None
    ) -> dict[str, float]:
        """Write what the robot file at ``path`` configures (``ddrive.robot_file.load``),
        as ``ddrive configure FILE`` does: IDLE only, all or nothing, then ``SAVE`` unless
        ``save`` is false. Returns the old values of the parameters written."""
        from .robot_file import load

        return self.configure(load(path), save=save, timeout=timeout)

    # ------------------------------------------------------------------ motion
    def set_velocity(self, linear: float, angular: float) -> None:
        """One ``CMD_VELOCITY`` frame: linear (m/s), angular (rad/s) of the axle midpoint."""
        self._moved = True
        self._send("CMD_VELOCITY", {"linear": linear, "angular": angular})

    def set_wheels(self, left: float, right: float) -> None:
        """One ``CMD_WHEELS`` frame: wheel speed targets (rad/s)."""
        self._moved = True
        self._send("CMD_WHEELS", {"left": left, "right": right})

    def send_goal(self, x: float, y: float, theta: float, goal_id: int, flags: int = 0) -> None:
        """One ``CMD_GOTO`` frame: pose (m, m, rad) in the odometry frame, ``goal_id``
        1..255, ``flags`` the DBC's bits (1 APPEND, 2 ANY_HEADING, 4 REVERSE_OK)."""
        self._moved = True
        signals = {
            "x": x, "y": y, "theta": check_heading(theta), "goal_id": goal_id, "flags": flags
        }
        self._send("CMD_GOTO", signals)

    def new_goal_id(self) -> int:
        """The next goal id of this Robot, 1..255, cycling."""
        goal_id = self._next_goal_id or int(self.clock.now() * 1000) % 255 + 1
        self._next_goal_id = goal_id % 255 + 1
        return goal_id

    def goto(
        self,
        x: float,
        y: float,
        theta: float | None = None,
        *,
        reverse_ok: bool = False,
        timeout: float = 60.0,
        progress: GoalProgress | None = None,
    ) -> GoalResult:
        """Drive to (x, y, theta) (m, rad; ``theta`` ``None``: any heading) on the robot's
        own posture regulation, repeating ``CMD_GOTO`` to feed the watchdog; returns the
        final pose error. Raises ``GoalAborted`` if the robot drops the goal."""
        return self.follow(
            [(x, y, theta)], reverse_ok=reverse_ok, timeout=timeout, progress=progress
        )

    def follow(
        self,
        path: Sequence[Goal],
        *,
        reverse_ok: bool = False,
        timeout: float = 120.0,
        progress: GoalProgress | None = None,
    ) -> GoalResult:
        """Pass through the goals of ``path`` ((x, y) or (x, y, theta) each) without
        stopping and stop at the last one (see ``ddrive.goals.follow``)."""
        return follow(self, path, reverse_ok=reverse_ok, timeout=timeout, progress=progress)

    def start_goto(
        self,
        x: float,
        y: float,
        theta: float | None = None,
        *,
        reverse_ok: bool = False,
        timeout: float = 60.0,
        progress: GoalProgress | None = None,
    ) -> GoalHandle:
        """Like ``goto``, but returns a ``GoalHandle`` (``status``, ``progress``,
        ``cancel()``, ``wait(timeout)``, ``result()``) once the goal is sent."""
        return self.start_follow(
            [(x, y, theta)], reverse_ok=reverse_ok, timeout=timeout, progress=progress
        )

    def start_follow(
        self,
        path: Sequence[Goal],
        *,
        reverse_ok: bool = False,
        timeout: float = 120.0,
        progress: GoalProgress | None = None,
    ) -> GoalHandle:
        """Like ``follow``, but returns a ``GoalHandle`` once the path is checked whole
        and its first goals are sent (see ``ddrive.goals.GoalHandle``)."""
        return start_follow(self, path, reverse_ok=reverse_ok, timeout=timeout, progress=progress)

    def stop(self) -> None:
        """One zero ``CMD_VELOCITY`` frame."""
        self._send("CMD_VELOCITY", {"linear": 0.0, "angular": 0.0})

    def drive(
        self,
        linear: float,
        angular: float,
        duration: float,
        rate_hz: float = 50.0,
        progress: Callable[[float], None] | None = None,
    ) -> None:
        """Stream ``CMD_VELOCITY`` (m/s, rad/s) at ``rate_hz`` for ``duration`` s, then stop.

        The stream feeds the robot's watchdog; at the end (or on any error, Ctrl-C
        included) a zero command is sent. Raises ``StateError`` if the robot is not
        ACTIVE, or leaves ACTIVE on the way. ``progress(seconds)`` is called per frame.
        """
        self._stream(
            "CMD_VELOCITY", {"linear": linear, "angular": angular}, duration, rate_hz, progress
        )

    def drive_wheels(
        self,
        left: float,
        right: float,
        duration: float,
        rate_hz: float = 50.0,
        progress: Callable[[float], None] | None = None,
    ) -> None:
        """Like ``drive`` with ``CMD_WHEELS`` wheel speeds (rad/s); ends with zero wheels."""
        self._stream("CMD_WHEELS", {"left": left, "right": right}, duration, rate_hz, progress)

    def require_active(self) -> Heartbeat:
        """The latest heartbeat if it says ACTIVE, else ``StateError`` saying what to do."""
        hb = self.heartbeat or self.wait_heartbeat()
        if hb.state != "ACTIVE":
            faults = f" (faults: {', '.join(hb.faults)})" if hb.faults else ""
            hint = (
                "`ddrive clear`, then `ddrive enable`"
                if hb.state in ("FAULT", "ESTOP")
                else "`ddrive enable`"
            )
            raise StateError(
                f"node {self.node_id} is {hb.state}{faults}, not ACTIVE: run {hint} first",
                hb.state,
                hb.faults,
            )
        return hb

    def _stream(
        self,
        name: str,
        signals: Mapping[str, SignalValue],
        duration: float,
        rate_hz: float,
        progress: Callable[[float], None] | None,
    ) -> None:
        """Send ``name`` with ``signals`` at ``rate_hz`` for ``duration`` s, then once with
        every one of them zero (also after an error)."""
        if not (duration >= 0 and math.isfinite(duration)):
            raise OutOfRange(f"duration {duration} s: give a finite duration >= 0")
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise OutOfRange(f"rate {rate_hz} Hz: give a rate > 0")
        self.protocol.encode(name, self.node_id, signals)  # OutOfRange before anything moves
        self.require_active()
        count = max(1, round(duration * rate_hz)) if duration > 0 else 0
        self._moved = True
        clock = self.clock
        t0 = clock.now()  # again at the first frame: the duration counts from there
        finished = False
        try:
            for k in range(count):
                if k:
                    clock.sleep_until(t0 + k / rate_hz)
                    if clock.now() - t0 >= duration:
                        break  # a late host: never command motion for longer than asked
                with self._cond:
                    self._check_alive()
                    hb = self.heartbeat
                if hb is not None and hb.state != "ACTIVE":
                    raise StateError(
                        f"node {self.node_id} left ACTIVE for {hb.state} while driving"
                        + (f" (faults: {', '.join(hb.faults)})" if hb.faults else ""),
                        hb.state,
                        hb.faults,
                    )
                if not k:
                    t0 = clock.now()
                self._send(name, signals)
                if progress is not None:
                    progress(clock.now() - t0)
            clock.sleep_until(t0 + duration)
            finished = True
        finally:
            try:
                self._send(name, dict.fromkeys(signals, 0.0))
            except DdriveError:
                if finished:
                    raise
                log.debug("could not send the stop after an error", exc_info=True)

    def set_pose(self, x: float, y: float, theta: float) -> None:
        """``SET_POSE``: reset odometry to (x, y) m, heading theta rad (-pi..pi). The
        odometry frame moves in the world: ``world_from_odom`` is taken again from the
        next ODOM_POSE and SIM_TRUTH (``None`` meanwhile)."""
        signals = {"x": x, "y": y, "theta": check_heading(theta)}
        sent_at = self.clock.now()
        self._send("SET_POSE", signals)
        with self._cond:
            self._world_from_odom = None
            self._anchor_after = sent_at

    # ------------------------------------------------------------------ frames
    def _send(self, name: str, signals: Mapping[str, SignalValue], node: int | None = None) -> None:
        if self.protocol.is_protected(name):
            # E2E (docs/protocol.md): every frame of a protected message the next counter
            with self._cond:
                counter = self._e2e_counters.get(name, 0)
                self._e2e_counters[name] = (counter + 1) & 0x0F
                self._e2e_sent.add(name)
            signals = {**signals, "e2e_counter": counter}
        msg = self.protocol.encode(name, self.node_id if node is None else node, signals)
        self._send_message(name, msg)

    def _send_message(self, name: str, msg: can.Message) -> None:
        self._check_alive()
        try:
            with held_signals():  # a signal's exception must not cut python-can's send short
                self.bus.send(msg)
        except (can.CanError, OSError, ValueError) as exc:  # ValueError: a bus shut down
            raise BusError(f"cannot send {name} on {self.bus.channel_info}: {exc}") from exc
        log.debug("sent %s %s", name, msg)

    def _on_message(self, msg: can.Message) -> None:
        self._on_messages((msg,))

    def _on_messages(self, msgs: Iterable[can.Message]) -> None:
        """Frames in arrival order: decoded outside the lock, taken in under it once. A
        ``SimClock`` hands over a grant's frames together (in a guest kernel every lock
        operation is a system call); a notifier thread, one at a time."""
        taken: list[tuple[Frame, Telemetry]] = []
        errors = 0
        received = self.clock.received()
        for msg in msgs:
            if split_id(msg.arbitration_id)[0] != self.node_id:
                continue  # another node's frame: not even decoded
            try:
                frame = self.protocol.decode(msg)
            except (DecodeError, ValueError, KeyError):
                errors += 1
                log.debug("undecodable frame %s", msg)
                continue
            if frame is None or frame.node != self.node_id:
                continue
            if frame.name == "ALIVE_COUNTERS":  # a new sender joins one above the robot's last
                with self._cond:
                    for sig, last in frame.signals.items():
                        name = sig.removeprefix("e2e_").upper()
                        if name not in self._e2e_sent:
                            self._e2e_counters[name] = (int(last) + 1) & 0x0F
                continue
            if frame.name not in self._decoder.rx_names:
                continue
            value = self._decoder.decode(frame, received(msg.timestamp))
            if value is not None:
                taken.append((frame, value))
        if not taken and not errors:
            return
        with self._cond:
            self.decode_errors += errors
            for frame, value in taken:
                if frame.name == "HEARTBEAT":
                    self._heartbeats += 1
                    self._heartbeat_times.append(frame.timestamp)
                if isinstance(value, CalibStatus):
                    self._calib_count += 1
                if isinstance(value, ParamResponse):
                    self._param_count += 1
                    self._param_log.append((self._param_count, value))
                else:
                    attr = TELEMETRY[frame.name]
                    self._latest[attr] = value
                    self._history[attr].append(value)
                if frame.name == "SIM_TRUTH" and self._anchor_after is not None:
                    self._anchor(value)
            callbacks = list(self._callbacks)
            self._cond.notify_all()
        # every callback gets every value; an Exception is logged, anything else
        # (KeyboardInterrupt, SystemExit) is raised once all of them have run
        first: BaseException | None = None
        for frame, value in taken:
            for callback in callbacks:
                try:
                    callback(frame.name, value)
                except Exception:
                    log.exception("telemetry callback %r failed", callback)
                except BaseException as exc:
                    first = first or exc
        if first is not None:
            raise first

    def _anchor(self, truth: Telemetry) -> None:
        """The odometry frame in the world from this SIM_TRUTH and the latest ODOM_POSE
        (one received after the pending reset), under ``_cond``."""
        pose = self._latest.get("pose")
        after = self._anchor_after
        if not isinstance(pose, Pose) or not isinstance(truth, Pose) or after is None:
            return
        if pose.timestamp <= after:
            return
        self._world_from_odom = compose(
            (truth.x, truth.y, truth.theta), inverse((pose.x, pose.y, pose.theta))
        )
        self._anchor_after = None

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Send a zero velocity if this Robot commanded motion, and stop the notifier.

        Safe in clean-up: on a bus that is gone (shut down, down) the stop cannot be
        sent; that is logged, not raised. Another thread waiting on this Robot gets
        ``RobotClosed``."""
        self._close(suppress=True)

    def _close(self, suppress: bool) -> None:
        if self._closed:
            return
        try:
            owner = self._lock is None or self._lock.taken_over is None  # else not ours
            if self._moved and owner:
                try:
                    self.stop()
                except DdriveError:
                    if not suppress:
                        raise
                    log.warning("Robot node %d: could not send the stop on close", self.node_id)
            hb = self.heartbeat
            if (
                owner
                and self.disable_on_close
                and (self._moved or self._enabled)
                and hb is not None
                and hb.state == "ACTIVE"
            ):
                try:
                    self._send("SET_STATE", {"request": self._requests["DISABLE"]})
                except DdriveError:
                    log.warning("Robot node %d: could not DISABLE on close", self.node_id)
        finally:
            self._release_lock()
            self._closed = True
            if self._notifier is not None:
                try:
                    self._notifier.stop(timeout=2.0)
                except (can.CanError, OSError, ValueError):
                    log.debug("notifier stop on a dead bus", exc_info=True)
            self.clock.unfeed(self._listener)
            with self._cond:
                self._cond.notify_all()

    def _release_lock(self) -> None:
        if self._lock is not None:
            self._lock.release()

    def __enter__(self) -> Robot:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._close(suppress=exc_type is not None)

    def __repr__(self) -> str:
        return f"Robot(node_id={self.node_id}, bus={self.bus.channel_info!r})"


def _node_lock(bus: can.BusABC, node: int, take_over: bool) -> NodeLock:
    from .lock import acquire, channel_of

    return acquire(channel_of(bus), node, take_over)
