"""Go to a pose, or along a path of poses, on the robot's own posture regulation.

The firmware drives to each ``CMD_GOTO`` goal on its odometry (docs/goto.md); the host
queues the goals (the first replaces the robot's queue, the rest ``APPEND``), keeps the
queue filled for paths longer than its depth, repeats the active goal to feed the
watchdog, and follows ``GOAL_STATUS`` until the last goal is ``REACHED``.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .errors import DdriveError, GoalAborted, NoResponse
from .telemetry import GoalStatus, Pose, wrap

if TYPE_CHECKING:
    from .robot import Robot

Goal = tuple[float, float] | tuple[float, float, float | None]
#: ``progress(index, distance_m)``: 0-based index of the active goal, distance left to it.
GoalProgress = Callable[[int, float], None]

FLAG_APPEND = 1
FLAG_ANY_HEADING = 2
FLAG_REVERSE_OK = 4
QUEUE_DEPTH = 16  # the firmware's queue, active goal included (docs/goto.md)
STALE_S = 1.0  # no fresh ODOM_POSE for this long: the robot has gone away


@dataclass(frozen=True)
class GoalResult:
    """The last goal, the pose at rest after reaching it (odometry, and ``SIM_TRUTH``
    when the simulator sends it), and the time taken."""

    goal: tuple[float, float, float | None]
    seconds: float
    odom: Pose
    truth: Pose | None

    def _error(self, pose: Pose) -> tuple[float, float | None]:
        gx, gy, gth = self.goal
        dist = math.hypot(pose.x - gx, pose.y - gy)
        return dist, None if gth is None else wrap(pose.theta - gth)

    @property
    def odom_error(self) -> tuple[float, float | None]:
        """(distance m, heading rad or ``None`` for any heading) of the odometry pose."""
        return self._error(self.odom)

    @property
    def truth_error(self) -> tuple[float, float | None] | None:
        """The same against ``SIM_TRUTH``, ``None`` without it."""
        return None if self.truth is None else self._error(self.truth)

    def lines(self) -> list[str]:
        def fmt(label: str, err: tuple[float, float | None]) -> str:
            heading = "any heading" if err[1] is None else f"{math.degrees(abs(err[1])):7.3f} deg"
            return f"final pose error ({label}): {err[0] * 1000:8.2f} mm  {heading}"

        out = [fmt("ODOM_POSE", self.odom_error)]
        truth = self.truth_error
        out.append(fmt("SIM_TRUTH", truth) if truth is not None else "no SIM_TRUTH on the bus")
        return out


def _normalise(goal: Goal) -> tuple[float, float, float | None]:
    if len(goal) == 2:
        return float(goal[0]), float(goal[1]), None
    x, y, theta = goal
    return float(x), float(y), None if theta is None else float(theta)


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
    goals = [_normalise(g) for g in path]
    if not goals:
        raise ValueError("an empty path")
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
                raise NoResponse(f"goal {index + 1}/{len(goals)} not reached within {timeout:g} s")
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
