"""``Robot``: one ddrive base on an open CAN bus.

A ``can.Notifier`` (or, in lockstep, the ``SimClock`` while it sleeps) feeds every
frame from the bus to a listener that keeps the latest decoded telemetry of this node.
Requests are sent as single frames; every wait has a timeout and raises a ``ddrive``
error rather than hang.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from types import TracebackType
from typing import TYPE_CHECKING, Any, Final, TypeVar

import can
from cantools.database.errors import DecodeError

from .clock import POLL_S, Clock
from .dbc import BROADCAST_NODE, Frame, Protocol, SignalValue, check_node, split_id
from .errors import BusError, DdriveError, NoResponse, OutOfRange, ParamError, StateError
from .telemetry import Heartbeat, ParamResponse, Pose, Power, Telemetry, Twist, Wheels

if TYPE_CHECKING:
    from .dbc import ParamInfo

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
}
#: Heartbeats after a state request that may still show the old state (one can be in
#: flight while the request is processed); past these the request was refused.
STATE_HEARTBEATS: Final = 3
#: How often blocked waits wake to look for a failed bus.
_POLL_S: Final = POLL_S
_INT32_MIN: Final = -(2**31)
_INT32_MAX: Final = 2**31 - 1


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

    def on_error(self, exc: Exception) -> None:
        super().on_error(exc)
        with self._robot._cond:
            self._robot._cond.notify_all()


def _wrap_angle(theta: float) -> float:
    """``theta`` wrapped to (-pi, pi]."""
    wrapped = math.atan2(math.sin(theta), math.cos(theta))
    return math.pi if wrapped == -math.pi else wrapped


class Robot:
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
        self._states = p.choices("HEARTBEAT", "state")
        self._req_ops = {v: k for k, v in p.choices("PARAM_REQUEST", "op").items()}
        self._resp_ops = p.choices("PARAM_RESPONSE", "op")
        self._statuses = p.choices("PARAM_RESPONSE", "status")
        self._requests = {v: k for k, v in p.choices("SET_STATE", "request").items()}
        self._rx_names = frozenset(
            m.name for m in p.db.messages if any(s in ("Robot", "Sim") for s in m.senders)
        )

        self._cond = threading.Condition()
        #: The E2E alive counter of the next frame, per protected message (docs/protocol.md).
        self._e2e_counters: dict[str, int] = {}
        self._latest: dict[str, Any] = {}
        self._heartbeats = 0
        #: Bus timestamps of the latest heartbeats (to tell those sent after a request).
        self._heartbeat_times: deque[float] = deque(maxlen=64)
        self._param_count = 0
        self._param_log: deque[tuple[int, ParamResponse]] = deque(maxlen=64)
        self._param_lock = threading.Lock()
        self._callbacks: list[Callback] = []
        self._moved = False
        self._closed = False
        self._listener = _Listener(self)
        try:
            # a notifier thread (wall clock), or the SimClock's reads while it sleeps
            self._notifier = self.clock.feed(bus, self._listener)
        except ValueError as exc:
            raise BusError(
                f"{exc}: give the Robot a bus of its own, or stop the other can.Notifier"
            ) from exc

    # ------------------------------------------------------------------ telemetry
    @property
    def heartbeat(self) -> Heartbeat | None:
        """Latest ``HEARTBEAT``."""
        return self._get("heartbeat", Heartbeat)

    @property
    def pose(self) -> Pose | None:
        """Latest ``ODOM_POSE``."""
        return self._get("pose", Pose)

    @property
    def twist(self) -> Twist | None:
        """Latest ``ODOM_TWIST``."""
        return self._get("twist", Twist)

    @property
    def wheels(self) -> Wheels | None:
        """Latest ``WHEEL_STATE``."""
        return self._get("wheels", Wheels)

    @property
    def power(self) -> Power | None:
        """Latest ``POWER_STATE``."""
        return self._get("power", Power)

    @property
    def truth(self) -> Pose | None:
        """Latest ``SIM_TRUTH`` (the simulator's true pose), if the simulator sends it."""
        return self._get("truth", Pose)

    def _get(self, key: str, kind: type[T]) -> T | None:
        value = self._latest.get(key)
        return value if isinstance(value, kind) else None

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
        clock = self.clock
        deadline = clock.deadline(timeout)  # outside the lock: a SimClock may talk first
        with self._cond:
            while True:
                self._check_alive()
                result = ready()
                if result is not None:
                    return result
                remaining = deadline - clock.now()
                if remaining <= 0:
                    raise fail()
                clock.wait(self._cond, min(remaining, _POLL_S))

    def _check_alive(self) -> None:
        if self._closed:
            raise DdriveError(f"Robot node {self.node_id} is closed")
        exc = self._listener.error or (self._notifier.exception if self._notifier else None)
        if exc is not None:
            raise BusError(f"receiving from {self.bus.channel_info} failed: {exc}") from exc

    def _no_heartbeat(self, timeout: float) -> str:
        return (
            f"no heartbeat from node {self.node_id} on {self.bus.channel_info} within "
            f"{timeout:g} s: is ddrive-sim running on this bus with this node id? (a "
            "`make run` on a kernel without CAN has its own guest, out of this bus's reach: "
            "start ddrive-sim in the same `tools/vcan-run` session)"
        )

    # ------------------------------------------------------------------ state requests
    def enable(self, timeout: float | None = None) -> Heartbeat:
        """``SET_STATE ENABLE``: IDLE -> ACTIVE, confirmed by a heartbeat (``StateError`` if
        the robot refuses, ``NoResponse`` if it is silent)."""
        return self._request_state(
            "SET_STATE",
            {"request": self._requests["ENABLE"]},
            "ACTIVE",
            lambda hb: hb.state == "ACTIVE",
            timeout,
        )

    def disable(self, timeout: float | None = None) -> Heartbeat:
        """``SET_STATE DISABLE``: ACTIVE -> IDLE, confirmed by a heartbeat."""
        return self._request_state(
            "SET_STATE",
            {"request": self._requests["DISABLE"]},
            "IDLE",
            lambda hb: hb.state == "IDLE",
            timeout,
        )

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
        # loaded machine, older ones can still be on their way to us (bus timestamps are
        # the receive times, on time.time()'s clock).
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
        elif request == "SET_STATE" and goal == "IDLE":
            why = f"it is {hb.state}, and only ACTIVE can be disabled"
        else:
            why = f"it stayed {hb.state}"
        return StateError(
            f"node {self.node_id} did not reach {goal} after {request}: {why}", hb.state, hb.faults
        )

    # ------------------------------------------------------------------ motion
    def set_velocity(self, linear: float, angular: float) -> None:
        """One ``CMD_VELOCITY`` frame: linear (m/s), angular (rad/s) of the axle midpoint."""
        self._moved = True
        self._send("CMD_VELOCITY", {"linear": linear, "angular": angular})

    def set_wheels(self, left: float, right: float) -> None:
        """One ``CMD_WHEELS`` frame: wheel speed targets (rad/s)."""
        self._moved = True
        self._send("CMD_WHEELS", {"left": left, "right": right})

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
            "CMD_VELOCITY",
            {"linear": linear, "angular": angular},
            {"linear": 0.0, "angular": 0.0},
            duration,
            rate_hz,
            progress,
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
        self._stream(
            "CMD_WHEELS",
            {"left": left, "right": right},
            {"left": 0.0, "right": 0.0},
            duration,
            rate_hz,
            progress,
        )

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
        zeros: Mapping[str, SignalValue],
        duration: float,
        rate_hz: float,
        progress: Callable[[float], None] | None,
    ) -> None:
        if not (duration >= 0 and math.isfinite(duration)):
            raise OutOfRange(f"duration {duration} s: give a finite duration >= 0")
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise OutOfRange(f"rate {rate_hz} Hz: give a rate > 0")
        self.protocol.encode(name, self.node_id, signals)  # OutOfRange before anything moves
        self.require_active()
        count = max(1, round(duration * rate_hz)) if duration > 0 else 0
        self._moved = True
        clock = self.clock
        t0 = clock.now()
        finished = False
        try:
            for k in range(count):
                clock.sleep_until(t0 + k / rate_hz)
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
                self._send(name, signals)
                if progress is not None:
                    progress(clock.now() - t0)
            clock.sleep_until(t0 + duration)
            finished = True
        finally:
            try:
                self._send(name, zeros)
            except DdriveError:
                if finished:
                    raise
                log.debug("could not send the stop after an error", exc_info=True)

    def set_pose(self, x: float, y: float, theta: float) -> None:
        """``SET_POSE``: reset odometry to (x, y) m, heading theta rad (wrapped to (-pi, pi])."""
        self._send("SET_POSE", {"x": x, "y": y, "theta": _wrap_angle(theta)})

    # ------------------------------------------------------------------ parameters
    @property
    def params(self) -> dict[str, ParamInfo]:
        """Every parameter the DBC knows, by name, in index order."""
        return self.protocol.params

    def param_get(self, name: str, timeout: float | None = None) -> float:
        """Read parameter ``name``; its value in physical units (the DBC's unit)."""
        resp = self._param("READ", name, None, timeout)
        assert resp.value is not None
        return resp.value

    def param_set(self, name: str, value: float | str, timeout: float | None = None) -> float:
        """Write parameter ``name`` (physical units, or a value-table name such as ``COAST``).

        Returns the value now in force. Raises ``ParamError`` with the robot's status.
        """
        info = self.protocol.param(name)
        number = info.parse(value) if isinstance(value, str) else float(value)
        if not math.isfinite(number):
            raise OutOfRange(f"{name}: {value} is not a finite number")
        raw = round(number / info.scale)
        if not _INT32_MIN <= raw <= _INT32_MAX:
            raise OutOfRange(
                f"{name} = {number:g} {info.unit} does not fit a parameter (int32 raw)"
            )
        resp = self._param("WRITE", name, number, timeout)
        assert resp.value is not None
        return resp.value

    def param_save(self, timeout: float | None = None) -> None:
        """``SAVE``: store the parameters in NVM so they survive a restart."""
        self._param("SAVE", None, None, timeout)

    def param_defaults(self, timeout: float | None = None) -> None:
        """``LOAD_DEFAULTS``: put every parameter back to its default (not saved)."""
        self._param("LOAD_DEFAULTS", None, None, timeout)

    def param_list(self, timeout: float | None = None) -> dict[str, float]:
        """Read every parameter; ``{name: value}`` in index order."""
        return {name: self.param_get(name, timeout) for name in self.protocol.params}

    def configure(
        self, values: Mapping[str, float], save: bool = True, timeout: float | None = None
    ) -> dict[str, float]:
        """Write ``{parameter: value}`` (physical units) together, then ``SAVE`` unless ``save``
        is false; the robot must be IDLE.

        All or nothing: every value is checked against its DBC range first, and if the
        robot refuses one write, the ones already written are put back. Returns the old
        values of the parameters written.
        """
        hb = self.wait_heartbeat(timeout)  # a fresh one: the state now
        if hb.state != "IDLE":
            hint = "`ddrive disable`" if hb.state == "ACTIVE" else "`ddrive clear`"
            raise StateError(
                f"node {self.node_id} is {hb.state}: configure needs IDLE ({hint} first); "
                "nothing was written",
                hb.state,
                hb.faults,
            )
        infos = {name: self.protocol.param(name) for name in values}
        for name, value in values.items():
            info = infos[name]
            lo, hi = info.minimum, info.maximum
            if lo is not None and hi is not None and not lo <= value <= hi:
                raise OutOfRange(
                    f"{name} = {info.format(value)} is out of range ({info.range_text()}); "
                    "nothing was written"
                )
        old = {name: self.param_get(name, timeout) for name in values}
        written: list[str] = []
        try:
            for name, value in values.items():
                self.param_set(name, value, timeout)
                written.append(name)
        except DdriveError:
            for name in reversed(written):
                self.param_set(name, old[name], timeout)
            raise
        if save:
            self.param_save(timeout)
        return old

    def _param(
        self, op: str, name: str | None, value: float | None, timeout: float | None
    ) -> ParamResponse:
        timeout = self.response_timeout if timeout is None else timeout
        info = self.protocol.param(name) if name is not None else None
        first = next(iter(self.protocol.params.values()))
        target = info or first
        signals: dict[str, SignalValue] = {
            "op": self._req_ops[op],
            "index": target.index,
            target.signal: 0 if value is None else value,
        }
        with self._param_lock:
            with self._cond:
                start = self._param_count
            self._send("PARAM_REQUEST", signals)

            def ready() -> ParamResponse | None:
                for seq, resp in self._param_log:
                    if seq > start and resp.op == op and (info is None or resp.index == info.index):
                        return resp
                return None

            what = f"{op} {name}" if name else op
            resp = self._wait(
                ready,
                timeout,
                lambda: NoResponse(
                    f"no PARAM_RESPONSE to {what} from node {self.node_id} within {timeout:g} s: "
                    "is the robot up on this bus with this node id?"
                ),
            )
        if resp.status != "OK":
            raise self._param_refused(op, info, value, resp)
        return resp

    def _param_refused(
        self, op: str, info: ParamInfo | None, value: float | None, resp: ParamResponse
    ) -> ParamError:
        status = resp.status
        now = f"; it stays {info.format(resp.value)}" if info and resp.value is not None else ""
        subject = info.name if info else op
        request = f"{op} {info.name}" if info else op
        hb = self.heartbeat
        state = hb.state if hb else "unknown"
        if status == "UNKNOWN_INDEX":
            text = (
                f"node {self.node_id} does not know parameter {subject}: firmware and DBC disagree"
            )
        elif status == "OUT_OF_RANGE" and info is not None and value is not None:
            text = f"{info.name} = {info.format(value)} is out of range ({info.range_text()}){now}"
        elif status == "READ_ONLY":
            text = f"{subject} is read-only{now}"
        elif status == "NOT_IN_THIS_STATE":
            if state == "ACTIVE":
                hint = "disable it first (`ddrive disable`)"
            elif state in ("FAULT", "ESTOP"):
                hint = "bring it to IDLE first (`ddrive clear`)"
            else:
                hint = "it must be IDLE"
            text = f"{request} is not allowed while the robot is {state}: {hint}{now}"
        elif status == "NVM_ERROR":
            text = f"{op} failed: the parameter store (NVM) reported an error{now}"
        else:
            text = f"{request}: {status}{now}"
        return ParamError(text, status, info.name if info else None, resp.value)

    # ------------------------------------------------------------------ frames
    def _send(self, name: str, signals: Mapping[str, SignalValue], node: int | None = None) -> None:
        if self.protocol.is_protected(name):
            # E2E (docs/protocol.md): every frame of a protected message the next counter
            with self._cond:
                counter = self._e2e_counters.get(name, 0)
                self._e2e_counters[name] = (counter + 1) & 0x0F
            signals = {**signals, "e2e_counter": counter}
        msg = self.protocol.encode(name, self.node_id if node is None else node, signals)
        self._send_message(name, msg)

    def _send_message(self, name: str, msg: can.Message) -> None:
        if self._closed:
            raise DdriveError(f"Robot node {self.node_id} is closed")
        try:
            self.bus.send(msg)
        except (can.CanError, OSError) as exc:
            raise BusError(f"cannot send {name} on {self.bus.channel_info}: {exc}") from exc
        log.debug("sent %s %s", name, msg)

    def _on_message(self, msg: can.Message) -> None:
        if split_id(msg.arbitration_id)[0] != self.node_id:
            return  # another node's frame: not even decoded
        try:
            frame = self.protocol.decode(msg)
        except (DecodeError, ValueError, KeyError):
            with self._cond:
                self.decode_errors += 1
            log.debug("undecodable frame %s", msg)
            return
        if frame is None or frame.node != self.node_id or frame.name not in self._rx_names:
            return
        value = self._telemetry(frame)
        if value is None:
            return
        with self._cond:
            if frame.name == "HEARTBEAT":
                self._heartbeats += 1
                self._heartbeat_times.append(frame.timestamp)
            if isinstance(value, ParamResponse):
                self._param_count += 1
                self._param_log.append((self._param_count, value))
            else:
                self._latest[TELEMETRY[frame.name]] = value
            callbacks = list(self._callbacks)
            self._cond.notify_all()
        for callback in callbacks:
            try:
                callback(frame.name, value)
            except Exception:
                log.exception("telemetry callback %r failed", callback)

    def _telemetry(self, frame: Frame) -> Telemetry | None:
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

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Send a zero velocity if this Robot commanded motion, and stop the notifier."""
        self._close(suppress=False)

    def _close(self, suppress: bool) -> None:
        if self._closed:
            return
        try:
            if self._moved:
                try:
                    self.stop()
                except DdriveError:
                    if not suppress:
                        raise
                    log.debug("could not send the stop on close", exc_info=True)
        finally:
            self._closed = True
            if self._notifier is not None:
                self._notifier.stop(timeout=2.0)
            self.clock.unfeed(self._listener)
            with self._cond:
                self._cond.notify_all()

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

