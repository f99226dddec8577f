"""Go to a pose, or along a path of poses, on the robot's own posture regulation.

The firmware drives to each ``CMD_GOTO`` goal on its odometry (docs/goto.md); the host
queues the goals (the first replaces the robot's queue, the rest ``APPEND``), keeps the
queue filled for paths longer than its depth, repeats the active goal to feed the
watchdog, and follows ``GOAL_STATUS`` until the last goal is ``REACHED``.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, TypeVar

from .errors import (
    DdriveError,
    GoalAborted,
    GoalCancelled,
    GoalTimeout,
    NodeBusy,
    NoResponse,
    OutOfRange,
    RobotClosed,
)
from .telemetry import Goal, GoalProgress, GoalResult, GoalStatus, check_heading

if TYPE_CHECKING:
    from .robot import Robot

FLAG_APPEND = 1
FLAG_ANY_HEADING = 2
FLAG_REVERSE_OK = 4
QUEUE_DEPTH = 16  # the firmware's queue, active goal included (docs/goto.md)
STALE_S = 1.0  # no fresh ODOM_POSE for this long: the robot has gone away

T = TypeVar("T")


def _normalise(goal: Goal, n: int = 1) -> tuple[float, float, float | None]:
    """Goal ``n`` (1-based, for messages) as ``(x, y, theta or None)``, checked: finite
    numbers, theta in radians within -pi..pi (``OutOfRange`` otherwise)."""
    try:
        values: list[object] = list(goal)
    except TypeError:
        raise OutOfRange(f"goal {n} {goal!r} is not (x, y) or (x, y, theta)") from None
    if len(values) not in (2, 3):
        raise OutOfRange(f"goal {n} {goal!r} is not (x, y) or (x, y, theta)")
    for k, v in enumerate(values):
        if k == 2 and v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise OutOfRange(f"goal {n} {goal!r}: {v!r} is not a finite number")
    x, y = float(values[0]), float(values[1])  # type: ignore[arg-type]
    theta = values[2] if len(values) == 3 else None
    if theta is None:
        return x, y, None
    return x, y, check_heading(float(theta), f"goal {n} theta")  # type: ignore[arg-type]


def check_timeout(timeout: object, what: str = "timeout") -> float:
    """``timeout`` if it is a finite number of seconds >= 0, else ``OutOfRange``."""
    if isinstance(timeout, bool) or not isinstance(timeout, int | float | numbers.Real):
        raise OutOfRange(f"{what} {timeout!r} s: give a finite number of seconds >= 0")
    value = float(timeout)
    if not (math.isfinite(value) and value >= 0):
        raise OutOfRange(f"{what} {timeout!r} s: give a finite number of seconds >= 0")
    return value


def follow(
    robot: Robot,
    path: Sequence[Goal],
    *,
    reverse_ok: bool = False,
    timeout: float = 120.0,
    progress: GoalProgress | None = None,
) -> GoalResult:
    """Drive through ``path`` and stop at its last goal; see the module docstring.

    Raises ``GoalAborted`` when the robot drops the goals, ``StateError`` when it leaves
    ACTIVE, ``NoResponse`` when no ``GOAL_STATUS`` comes, ``GoalTimeout`` (a
    ``NoResponse``) when ``timeout`` s pass. On any error (Ctrl-C included) a zero
    ``CMD_VELOCITY`` stops the robot.
    """
    run = _GoalRun(robot, path, reverse_ok, timeout, progress)
    run.start()
    while (result := run.step()) is None:
        pass
    return result


def start_follow(
    robot: Robot,
    path: Sequence[Goal],
    *,
    reverse_ok: bool = False,
    timeout: float = 120.0,
    progress: GoalProgress | None = None,
) -> GoalHandle:
    """Send ``path`` (checked whole first) and return a ``GoalHandle`` at once."""
    run = _GoalRun(robot, path, reverse_ok, timeout, progress)
    run.start()
    return GoalHandle(run)


class _GoalRun:
    """One ``follow``: ``start()`` checks the whole path and sends the first goals;
    ``step()`` runs one period (status, repeats, a sleep) and returns the result at the end."""

    def __init__(
        self,
        robot: Robot,
        path: Sequence[Goal],
        reverse_ok: bool,
        timeout: float,
        progress: GoalProgress | None,
    ) -> None:
        self.goals = [_normalise(g, n) for n, g in enumerate(path, 1)]
        if not self.goals:
            raise OutOfRange("an empty path: give at least one goal")
        self.timeout = check_timeout(timeout)
        for x, y, theta in self.goals:  # every goal fits CMD_GOTO before anything is sent
            robot.protocol.encode(
                "CMD_GOTO",
                robot.node_id,
                {"x": x, "y": y, "theta": theta or 0.0, "goal_id": 1, "flags": 0},
            )
        self.robot = robot
        self.reverse_ok = reverse_ok
        self.progress = progress
        self.cancelled = threading.Event()
        self.index = 0
        self.status: GoalStatus | None = None

    def start(self) -> None:
        robot = self.robot
        robot.require_active()
        robot.wait_for(lambda r: r.pose is not None, robot.response_timeout, "ODOM_POSE")
        self.held = robot.goal_status
        self.ids = [robot.new_goal_id() for _ in self.goals]
        if self.held is not None and self.held.goal_id == self.ids[0]:
            self.ids = [robot.new_goal_id() for _ in self.goals]  # never "repeat" the held goal
        clock = self.clock = robot.clock  # wall or simulated (docs/lockstep.md)
        # the repeat that feeds the watchdog: 50 Hz on the wall clock, exact in simulated time
        self.period = clock.repeat_period(robot.param_get("cmd_timeout"))
        self.t0 = clock.now()
        self.deadline = clock.deadline(self.timeout)
        self.sent = 0
        self.pose, self.pose_t = robot.pose, self.t0
        self._guarded(self._send_first)

    def _send_first(self) -> None:
        while self.sent < min(len(self.goals), QUEUE_DEPTH):
            self._send(self.sent)
            self.sent += 1
        self.first_seen_by = self.clock.deadline(self.robot.response_timeout)

    def _flags(self, i: int) -> int:
        f = 0 if i == 0 else FLAG_APPEND
        if self.goals[i][2] is None:
            f |= FLAG_ANY_HEADING
        return f | (FLAG_REVERSE_OK if self.reverse_ok else 0)

    def _send(self, i: int) -> None:
        x, y, theta = self.goals[i]
        self.robot.send_goal(x, y, theta or 0.0, self.ids[i], self._flags(i))

    def _guarded(self, work: Callable[[], T]) -> T:
        """``work()``; on any error (Ctrl-C included) a zero CMD_VELOCITY stops the robot."""
        try:
            return work()
        except BaseException:
            with contextlib.suppress(DdriveError):
                self.robot.stop()
            raise

    def step(self) -> GoalResult | None:
        """One period: the result once the last goal is REACHED, else ``None``."""
        if self._guarded(self._period):
            return self._result()
        return None

    def _period(self) -> bool:
        robot, clock, goals, ids = self.robot, self.clock, self.goals, self.ids
        n = len(goals)
        if self.cancelled.is_set():
            raise GoalCancelled(f"goal {self.index + 1}/{n} cancelled: the robot was stopped")
        st = robot.goal_status
        if st is not self.held and st is not None and st.goal_id in ids[: self.sent]:
            self.status = st
            k = ids.index(st.goal_id, self.index, self.sent)
            if st.status == "ABORTED" and robot.closed:
                raise RobotClosed(f"goal {k + 1}/{n}: Robot node {robot.node_id} was closed")
            taken = robot.taken_over() if st.status == "ABORTED" else None
            if taken is not None:
                raise NodeBusy(f"goal {k + 1}/{n} of node {robot.node_id}: {taken}")
            if st.status == "ABORTED":
                hb = robot.heartbeat
                why = "" if hb is None else f"; state {hb.state}, faults {hb.faults}, "
                why += "" if hb is None else f"warnings {hb.warnings}"
                raise GoalAborted(f"goal {k + 1}/{n} aborted by the robot ({st.reason}{why})")
            if st.reason == "QUEUE_FULL":
                raise GoalAborted(f"the robot's goal queue is full at goal {self.sent}")
            if st.status == "REACHED" and k == n - 1:
                return True
            self.index = k
            if self.progress:
                self.progress(self.index, st.distance)
        elif self.status is None and clock.expired(self.first_seen_by):
            raise NoResponse(f"no GOAL_STATUS from node {robot.node_id} for the goal")
        now = clock.now()
        if robot.pose is not self.pose:
            self.pose, self.pose_t = robot.pose, now
        elif now - self.pose_t > STALE_S:
            raise NoResponse(f"no ODOM_POSE from node {robot.node_id} for {STALE_S:g} s")
        if clock.expired(self.deadline):
            raise GoalTimeout(f"goal {self.index + 1}/{n} not reached within {self.timeout:g} s")
        hb = robot.heartbeat
        if hb is not None and hb.state != "ACTIVE":
            robot.require_active()
        while self.sent < n and self.sent - self.index < QUEUE_DEPTH:
            self._send(self.sent)
            self.sent += 1
        # The repeat that feeds the watchdog: the newest goal sent, which stays in
        # the robot's queue until it is reached (and then is the held goal). A goal
        # the robot has passed is no longer held: repeated, it would be appended again.
        self._send(self.sent - 1)
        clock.sleep(self.period)
        return False

    def _result(self) -> GoalResult:
        robot = self.robot
        seconds = self.clock.now() - self.t0
        last = robot.pose
        robot.wait_for(lambda r: r.pose is not last, robot.response_timeout, "ODOM_POSE")
        truth = robot.truth
        if truth is not None:
            before = truth
            robot.wait_for(lambda r: r.truth is not before, robot.response_timeout, "SIM_TRUTH")
            truth = robot.truth
        pose = robot.pose
        assert pose is not None
        return GoalResult(
            goal=self.goals[-1],
            seconds=seconds,
            odom=pose,
            truth=truth,
            world_from_odom=robot.world_from_odom,
        )


class GoalHandle:
    """A goal or path on its way (``Robot.start_goto``/``start_follow``).

    ``status`` and ``progress`` read the latest ``GOAL_STATUS``; ``wait(timeout)`` drives
    the goal (repeats that feed the watchdog, its checks) until it ends or ``timeout``
    seconds of the Robot's clock pass, and says whether it ended; ``result()`` waits to
    the end and returns the ``GoalResult`` or raises what ended the goal (``GoalAborted``,
    ``GoalTimeout``, ``GoalCancelled``, ...). ``cancel()`` may be called from any thread:
    it only sets a flag, and the thread that drives the goal stops the robot at its next
    period and ends it with ``GoalCancelled``.

    On the wall clock a thread of the handle drives the goal from the start, so a script
    is free meanwhile. On a ``SimClock`` only the thread that sleeps may use the bus
    (docs/lockstep.md): the goal moves while a thread is in ``wait()`` or ``result()``
    (simulated time passes only then anyway), and a ``cancel()`` from another thread
    takes effect in that thread's next period (a repeat period of simulated time).
    """

    def __init__(self, run: _GoalRun) -> None:
        self._run = run
        self._lock = threading.Lock()  # one driver at a time
        self._done = threading.Event()
        self._result: GoalResult | None = None
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        if not run.clock.simulated:
            self._thread = threading.Thread(
                target=self._drive_all, name=f"ddrive goal node {run.robot.node_id}", daemon=True
            )
            self._thread.start()

    @property
    def done(self) -> bool:
        """True once the goal has ended (reached, or raised)."""
        return self._done.is_set()

    @property
    def status(self) -> str:
        """``PENDING`` before the robot's first GOAL_STATUS for it, then that status
        (``ACTIVE``, ``REACHED``, ``ABORTED``), or ``CANCELLED``."""
        if isinstance(self._error, GoalCancelled):
            return "CANCELLED"
        if self._result is not None:
            return "REACHED"
        st = self._run.status
        return "PENDING" if st is None else st.status

    @property
    def progress(self) -> tuple[int, float] | None:
        """(0-based index of the active goal, distance left to it in m), once known."""
        st = self._run.status
        return None if st is None else (self._run.index, st.distance)

    def cancel(self) -> None:
        """Ask for the goal to end: the robot is stopped by the thread that drives it."""
        self._run.cancelled.set()

    def wait(self, timeout: float | None = None) -> bool:
        """Drive (or, with a thread driving, wait) until the goal ends or ``timeout`` s of
        the Robot's clock pass; True if it has ended."""
        if timeout is not None:
            check_timeout(timeout)
        if self._thread is not None:
            return self._done.wait(timeout)
        clock = self._run.clock
        until = None if timeout is None else clock.deadline(timeout)
        with self._lock:
            while not self._done.is_set():
                if until is not None and clock.expired(until):
                    return False
                self._drive_once()
        return True

    def result(self, timeout: float | None = None) -> GoalResult:
        """The ``GoalResult`` once the goal has ended, or the exception that ended it
        (``GoalTimeout`` too if it is still on its way after ``timeout`` s)."""
        if not self.wait(timeout):
            raise GoalTimeout(f"goal still on its way after {timeout:g} s")
        if self._error is not None:
            raise self._error
        assert self._result is not None
        return self._result

    def _drive_once(self) -> None:
        try:
            result = self._run.step()
        except BaseException as exc:
            self._error = exc
            self._done.set()
            if not isinstance(exc, Exception):
                raise  # KeyboardInterrupt and the like reach the caller too
            return
        if result is not None:
            self._result = result
            self._done.set()

    def _drive_all(self) -> None:
        while not self._done.is_set():
            self._drive_once()

    def __repr__(self) -> str:
        return f"GoalHandle({self.status}, {len(self._run.goals)} goal(s))"


def read_path(text: str) -> list[Goal]:
    """Rows ``x,y[,theta]`` (m, m, rad); blank lines and ``#`` comments are skipped, and
    a first row that is not numbers is taken as a header."""
    out: list[Goal] = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        try:
            values = [float(c) for c in cells if c != ""]
        except ValueError:
            if not out:
                continue  # a header
            raise ValueError(f"line {n}: {line!r} is not x,y[,theta]") from None
        if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
            raise ValueError(f"line {n}: {line!r} is not x,y[,theta]")
        out.append(
            (values[0], values[1]) if len(values) == 2 else (values[0], values[1], values[2])
        )
    if not out:
        raise ValueError("no x,y[,theta] rows")
    return out
