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
from collections.abc import Sequence
from typing import TYPE_CHECKING

from .errors import (
    DdriveError,
    GoalAborted,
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
    ACTIVE, ``NoResponse`` when no ``GOAL_STATUS`` comes or ``timeout`` s pass. On any
    error (Ctrl-C included) a zero ``CMD_VELOCITY`` stops the robot.
    """
    goals = [_normalise(g, n) for n, g in enumerate(path, 1)]
    if not goals:
        raise OutOfRange("an empty path: give at least one goal")
    check_timeout(timeout)
    for x, y, theta in goals:  # every goal fits CMD_GOTO before anything is sent
        robot.protocol.encode(
            "CMD_GOTO",
            robot.node_id,
            {"x": x, "y": y, "theta": theta or 0.0, "goal_id": 1, "flags": 0},
        )
    robot.require_active()
    robot.wait_for(lambda r: r.pose is not None, robot.response_timeout, "ODOM_POSE")
    held = robot.goal_status
    ids = [robot.new_goal_id() for _ in goals]
    if held is not None and held.goal_id == ids[0]:
        ids = [robot.new_goal_id() for _ in goals]  # never "repeat" the held goal

    def flags(i: int) -> int:
        f = 0 if i == 0 else FLAG_APPEND
        if goals[i][2] is None:
            f |= FLAG_ANY_HEADING
        return f | (FLAG_REVERSE_OK if reverse_ok else 0)

    def send(i: int) -> None:
        x, y, theta = goals[i]
        robot.send_goal(x, y, theta or 0.0, ids[i], flags(i))

    clock = robot.clock  # wall or simulated (docs/lockstep.md)
    # the repeat that feeds the watchdog: 50 Hz on the wall clock, exact in simulated time
    period = clock.repeat_period(robot.param_get("cmd_timeout"))
    t0 = clock.now()
    deadline = clock.deadline(timeout)
    sent, index = 0, 0
    status: GoalStatus | None = None
    pose, pose_t = robot.pose, t0
    try:
        while sent < min(len(goals), QUEUE_DEPTH):
            send(sent)
            sent += 1
        first_seen_by = clock.deadline(robot.response_timeout)
        while True:
            st = robot.goal_status
            if st is not held and st is not None and st.goal_id in ids[:sent]:
                status = st
                k = ids.index(st.goal_id, index, sent)
                if st.status == "ABORTED" and robot.closed:
                    raise RobotClosed(
                        f"goal {k + 1}/{len(goals)}: Robot node {robot.node_id} was closed"
                    )
                taken = robot.taken_over() if st.status == "ABORTED" else None
                if taken is not None:
                    raise NodeBusy(f"goal {k + 1}/{len(goals)} of node {robot.node_id}: {taken}")
                if st.status == "ABORTED":
                    hb = robot.heartbeat
                    why = "" if hb is None else f"; state {hb.state}, faults {hb.faults}, "
                    why += "" if hb is None else f"warnings {hb.warnings}"
                    raise GoalAborted(
                        f"goal {k + 1}/{len(goals)} aborted by the robot ({st.reason}{why})"
                    )
                if st.reason == "QUEUE_FULL":
                    raise GoalAborted(f"the robot's goal queue is full at goal {sent}")
                if st.status == "REACHED" and k == len(goals) - 1:
                    break
                index = k
                if progress:
                    progress(index, st.distance)
            elif status is None and clock.expired(first_seen_by):
                raise NoResponse(f"no GOAL_STATUS from node {robot.node_id} for the goal")
            now = clock.now()
            if robot.pose is not pose:
                pose, pose_t = robot.pose, now
            elif now - pose_t > STALE_S:
                raise NoResponse(f"no ODOM_POSE from node {robot.node_id} for {STALE_S:g} s")
            if clock.expired(deadline):
                raise GoalTimeout(f"goal {index + 1}/{len(goals)} not reached within {timeout:g} s")
            hb = robot.heartbeat
            if hb is not None and hb.state != "ACTIVE":
                robot.require_active()
            while sent < len(goals) and sent - index < QUEUE_DEPTH:
                send(sent)
                sent += 1
            # The repeat that feeds the watchdog: the newest goal sent, which stays in
            # the robot's queue until it is reached (and then is the held goal). A goal
            # the robot has passed is no longer held: repeated, it would be appended again.
            send(sent - 1)
            clock.sleep(period)
    except BaseException:
        with contextlib.suppress(DdriveError):
            robot.stop()
        raise
    seconds = clock.now() - t0
    last = robot.pose
    robot.wait_for(lambda r: r.pose is not last, robot.response_timeout, "ODOM_POSE")
    truth = robot.truth
    if truth is not None:
        before = truth
        robot.wait_for(lambda r: r.truth is not before, robot.response_timeout, "SIM_TRUTH")
        truth = robot.truth
    pose = robot.pose
    assert pose is not None
    return GoalResult(goal=goals[-1], seconds=seconds, odom=pose, truth=truth)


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
