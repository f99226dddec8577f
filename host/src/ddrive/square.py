"""Drive a square on odometry feedback and measure how well it closes.

The corners, fixed at the start (so errors do not add up leg to leg), are a path
of goals for the firmware's posture regulation (docs/goto.md), passed without
stopping. The closing error is
the pose change from start to end, in the start frame: once from ``ODOM_POSE`` and, when
the simulator sends it, once from ``SIM_TRUTH``; their difference is the odometry's
error, whatever frame each starts in.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass

from .errors import GoalAborted, NoResponse
from .robot import Robot
from .telemetry import Pose, wrap

# Profile and gains. Deceleration is half the firmware's default limits, so its
# acceleration shaping never makes a stop overshoot.
DECEL_M_S2 = 1.0
DECEL_RAD_S2 = 5.0
APPROACH_GAIN = 10.0  # 1/s: speed per remaining distance near a target
CREEP_M_S = 0.02
CREEP_RAD_S = 0.05
POSITION_TOL_M = 0.001
HEADING_TOL_RAD = 0.002
HEADING_GAIN = 3.0  # rad/s per rad of heading error
CROSS_GAIN = 10.0  # rad/s per (m/s * m) of cross-track error
STALE_S = 1.0  # no fresh pose for this long: the robot has gone away
REST_M_S = 0.002
REST_RAD_S = 0.005

Progress = Callable[[float, str], None]

#: A run whose odometry travelled less than this share of its planned length did not
#: happen, whatever the robot reported (a goal REACHED at once, frames refused).
MOVED_SHARE = 0.5


class Odometer:
    """The length of the path ``ODOM_POSE`` draws while it is in a ``with`` block (m)."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.metres = 0.0
        self._last: Pose | None = robot.pose

    def _on(self, name: str, value: object) -> None:
        if name == "ODOM_POSE" and isinstance(value, Pose):
            if self._last is not None:
                self.metres += math.hypot(value.x - self._last.x, value.y - self._last.y)
            self._last = value

    def __enter__(self) -> Odometer:
        self.robot.add_listener(self._on)
        return self

    def __exit__(self, *_exc: object) -> None:
        self.robot.remove_listener(self._on)

    def require(self, planned_m: float, what: str) -> None:
        """``GoalAborted`` unless the robot travelled ``MOVED_SHARE`` of ``planned_m``."""
        if self.metres < MOVED_SHARE * planned_m:
            raise GoalAborted(
                f"{what}: node {self.robot.node_id} reported it done, but its odometry "
                f"travelled {self.metres:.3f} m of the {planned_m:.3f} m planned: the robot "
                "did not drive it (are its motion frames accepted? e2e_mode, state, faults)"
            )


@dataclass(frozen=True)
class Delta:
    """A pose change in the frame of its start pose: forward (m), left (m), turn (rad)."""

    dx: float
    dy: float
    dtheta: float

    @classmethod
    def between(cls, start: Pose, end: Pose) -> Delta:
        c, s = math.cos(start.theta), math.sin(start.theta)
        ex, ey = end.x - start.x, end.y - start.y
        return cls(c * ex + s * ey, -s * ex + c * ey, wrap(end.theta - start.theta))

    @property
    def distance_mm(self) -> float:
        return math.hypot(self.dx, self.dy) * 1000.0

    @property
    def heading_deg(self) -> float:
        return abs(math.degrees(self.dtheta))

    def minus(self, other: Delta) -> Delta:
        return Delta(self.dx - other.dx, self.dy - other.dy, wrap(self.dtheta - other.dtheta))


@dataclass(frozen=True)
class SquareResult:
    """Start and end poses of a square run; ``truth_*`` are ``None`` without ``SIM_TRUTH``."""

    side_m: float
    laps: int
    speed_m_s: float
    seconds: float
    odom_start: Pose
    odom_end: Pose
    truth_start: Pose | None
    truth_end: Pose | None

    @property
    def odom_closing(self) -> Delta:
        """Closing error by odometry: how far the robot thinks it is from its start."""
        return Delta.between(self.odom_start, self.odom_end)

    @property
    def truth_closing(self) -> Delta | None:
        """Closing error by the simulator's truth."""
        if self.truth_start is None or self.truth_end is None:
            return None
        return Delta.between(self.truth_start, self.truth_end)

    @property
    def odom_error(self) -> Delta | None:
        """Odometry's error over the run: its pose change minus the true one."""
        truth = self.truth_closing
        return None if truth is None else self.odom_closing.minus(truth)

    def as_dict(self) -> dict[str, float | int | None]:
        truth, err = self.truth_closing, self.odom_error
        return {
            "side_m": self.side_m,
            "laps": self.laps,
            "speed_m_s": self.speed_m_s,
            "seconds": round(self.seconds, 3),
            "odom_closing_mm": round(self.odom_closing.distance_mm, 3),
            "odom_closing_deg": round(self.odom_closing.heading_deg, 4),
            "truth_closing_mm": None if truth is None else round(truth.distance_mm, 3),
            "truth_closing_deg": None if truth is None else round(truth.heading_deg, 4),
            "odom_vs_truth_mm": None if err is None else round(err.distance_mm, 3),
            "odom_vs_truth_deg": None if err is None else round(err.heading_deg, 4),
        }

    def lines(self) -> list[str]:
        o = self.odom_closing
        out = [f"closing error (ODOM_POSE):  {o.distance_mm:8.1f} mm  {o.heading_deg:7.3f} deg"]
        truth, err = self.truth_closing, self.odom_error
        if truth is not None and err is not None:
            out.append(
                f"closing error (SIM_TRUTH):  {truth.distance_mm:8.1f} mm  "
                f"{truth.heading_deg:7.3f} deg"
            )
            out.append(
                f"odometry vs SIM_TRUTH:      {err.distance_mm:8.1f} mm  {err.heading_deg:7.3f} deg"
            )
        else:
            out.append("no SIM_TRUTH on the bus (start ddrive-sim with --truth to compare)")
        return out


class _Driver:
    """The command loop: one velocity command per period, from the latest pose."""

    def __init__(self, robot: Robot, rate_hz: float, timeout: float) -> None:
        self.robot = robot
        self.period = 1.0 / rate_hz
        self.timeout = timeout
        self.clock = robot.clock  # wall or simulated (docs/lockstep.md)
        self.next_t = self.clock.now()
        self.last_pose: Pose | None = None
        self.last_pose_t = self.next_t

    def pose(self) -> Pose:
        """The latest ODOM_POSE; ``NoResponse`` if none came for ``STALE_S``."""
        pose = self.robot.pose
        now = self.clock.now()
        if pose is not self.last_pose:
            self.last_pose, self.last_pose_t = pose, now
        if pose is None or now - self.last_pose_t > STALE_S:
            raise NoResponse(
                f"square: no ODOM_POSE from node {self.robot.node_id} for {STALE_S:g} s"
            )
        return pose

    def tick(self, v: float, w: float) -> None:
        self.next_t += self.period
        delay = self.next_t - self.clock.now()
        if delay > 0:
            self.clock.sleep(delay)
        else:
            self.next_t = self.clock.now()
        hb = self.robot.heartbeat
        if hb is not None and hb.state != "ACTIVE":
            self.robot.require_active()
        self.robot.set_velocity(v, w)

    def until(self, step: Callable[[Pose], tuple[float, float] | None], what: str) -> None:
        """Command ``step(pose)`` each period until it returns ``None``, then come to rest."""
        deadline = self.clock.deadline(self.timeout)
        while (cmd := step(self.pose())) is not None:
            if self.clock.expired(deadline):
                raise NoResponse(f"square: {what} did not finish within {self.timeout:g} s")
            self.tick(*cmd)
        self.rest(what)

    def rest(self, what: str) -> None:
        deadline = self.clock.deadline(self.timeout)
        seen = self.robot.twist
        while True:
            self.tick(0.0, 0.0)
            twist = self.robot.twist
            if (
                twist is not None
                and twist is not seen
                and abs(twist.linear) < REST_M_S
                and abs(twist.angular) < REST_RAD_S
            ):
                return
            if self.clock.expired(deadline):
                raise NoResponse(f"square: the robot did not come to rest after {what}")


def _profile(remaining: float, top: float, decel: float, creep: float) -> float:
    """Speed toward a target ``remaining`` away: capped by ``top`` and a stopping ramp.

    Close to the target the speed is proportional to the distance (``APPROACH_GAIN``,
    slow enough for the latency of the pose feedback), down to ``creep``.
    """
    distance = abs(remaining)
    speed = max(creep, min(top, math.sqrt(2.0 * decel * distance), APPROACH_GAIN * distance))
    return math.copysign(speed, remaining)


def run_square(
    robot: Robot,
    side_m: float,
    speed_m_s: float = 0.3,
    turn_rad_s: float = 1.5,
    laps: int = 1,
    rate_hz: float = 50.0,
    segment_timeout_s: float | None = None,
    progress: Progress | None = None,
    clockwise: bool = False,
) -> SquareResult:
    """Drive ``laps`` squares of side ``side_m`` and return the result.

    Counter-clockwise (left turns) unless ``clockwise``. The square is a path of
    ``CMD_GOTO`` goals (``Robot.follow``): the corners are passed without stopping, the
    last one is reached with the start heading; the firmware's
    ``max_linear_speed``/``max_angular_speed`` are ``speed_m_s``/``turn_rad_s`` for the
    run. The robot must be ACTIVE and sending ``ODOM_POSE``. ``progress(done, text)``
    gets the number of corners done (4 a lap).
    """
    robot.require_active()
    robot.wait_for(lambda r: r.pose is not None, robot.response_timeout, "ODOM_POSE")
    if robot.truth is None:
        with contextlib.suppress(NoResponse):
            robot.wait_for(lambda r: r.truth is not None, 0.2, "SIM_TRUTH")
    drv = _Driver(robot, rate_hz, 10.0)
    start = drv.pose()
    truth_start = robot.truth
    t0 = robot.clock.now()
    turn_sign = -1.0 if clockwise else 1.0
    corners = [(0.0, 0.0), (side_m, 0.0), (side_m, turn_sign * side_m), (0.0, turn_sign * side_m)]
    c0, s0 = math.cos(start.theta), math.sin(start.theta)

    def corner(i: int) -> tuple[float, float, float | None]:
        cx, cy = corners[i % 4]
        last = i == 4 * laps
        return (
            start.x + c0 * cx - s0 * cy,
            start.y + s0 * cx + c0 * cy,
            wrap(start.theta) if last else None,  # corners are passed, blended
        )

    path = [corner(i) for i in range(1, 4 * laps + 1)]
    leg_time = side_m / speed_m_s + speed_m_s / DECEL_M_S2 + 2.0
    timeout = (
        segment_timeout_s * len(path)
        if segment_timeout_s
        else max(30.0, 3.0 * leg_time * len(path))
    )

    def show(index: int, distance: float) -> None:
        if progress:
            lap, leg = divmod(index, 4)
            progress(index, f"lap {lap + 1}/{laps} corner {leg + 1}/4: {distance * 1000:.0f} mm")

    # the firmware's speed limits shape the run: set for it, restored after
    with (
        robot.params_for({"max_linear_speed": speed_m_s, "max_angular_speed": turn_rad_s}),
        Odometer(robot) as odometer,
    ):
        robot.follow(path, timeout=timeout, progress=show)
    odometer.require(4.0 * side_m * laps, f"square {side_m:g} m")
    if progress:
        progress(len(path), "done")
    # A fresh pose (and truth) of the robot at rest.
    drv.rest("the square")
    last = robot.pose
    robot.wait_for(lambda r: r.pose is not last, robot.response_timeout, "ODOM_POSE")
    return SquareResult(
        side_m=side_m,
        laps=laps,
        speed_m_s=speed_m_s,
        seconds=robot.clock.now() - t0,
        odom_start=start,
        odom_end=drv.pose(),
        truth_start=truth_start,
        truth_end=robot.truth if truth_start is not None else None,
    )
