"""UMBmark (Borenstein & Feng 1996): systematic odometry errors from a bidirectional square.

The robot drives a square of side ``L`` on odometry ``runs`` times clockwise and ``runs``
times counter-clockwise, as the paper does: straight legs, a stop at each corner and a
90 degree turn in place there (``square_goals``: each leg and each turn one ``CMD_GOTO``
that stops, on the firmware's own odometry). Each end-position error
``eps = true - odometry`` (start frame: x ahead, y left) comes from ``SIM_TRUTH``, the
simulator's stand-in for the paper's ground-truth measurement. From the centres of
gravity of the two clusters, the track error ``E_b`` and the wheel-diameter ratio
``E_d = D_R / D_L`` follow (docs/imperfections.md §10, eqs. 10.2-10.4). The computation
is pure (``UmbmarkResult``); ``run_umbmark`` drives.
"""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .errors import DdriveError, NoResponse
from .robot import Robot
from .square import SquareResult
from .telemetry import Pose, wrap

#: The firmware parameters the corrections write (docs/imperfections.md §10): the track
#: (2b, m) and the wheel-diameter ratio E_d = D_R / D_L (the mean radius stays wheel_radius).
TRACK_PARAM = "wheel_separation"
RADIUS_RATIO_PARAM = "wheel_diameter_ratio"


class NoReferenceError(DdriveError):
    """UMBmark needs the true end positions (``SIM_TRUTH``) and there are none."""


@dataclass(frozen=True)
class EndError:
    """One run's end-position error, true minus odometry, in its start frame (m)."""

    x: float
    y: float


def end_error(result: SquareResult) -> EndError:
    """``eps = true - odometry`` of one square run; ``NoReferenceError`` without ``SIM_TRUTH``."""
    err = result.odom_error
    if err is None:
        raise NoReferenceError(
            "umbmark needs a reference for the true end position: start ddrive-sim with "
            "--truth (SIM_TRUTH), as the paper measures it on the floor"
        )
    return EndError(-err.dx, -err.dy)


def _cg(errors: Sequence[EndError]) -> EndError:
    n = len(errors)
    return EndError(sum(e.x for e in errors) / n, sum(e.y for e in errors) / n)


def square_end(alpha: float, beta: float, side_m: float, clockwise: bool) -> EndError:
    """Where the square of ``run_umbmark`` really ends (start frame), for a robot whose
    turns in place fall short by ``alpha`` and whose legs bend by ``beta`` (left
    positive) while its odometry sees a perfect square: four legs, each an arc of length
    ``side_m`` turning by ``beta``, each followed by a turn of pi/2 - alpha
    (docs/imperfections.md §10, eq. 10.5). Its first-order terms are eq. 10.1."""
    x = y = heading = 0.0
    turn = (-1.0 if clockwise else 1.0) * (math.pi / 2 - alpha)
    for _ in range(4):
        if beta == 0.0:
            x += side_m * math.cos(heading)
            y += side_m * math.sin(heading)
        else:
            x += (math.sin(heading + beta) - math.sin(heading)) * side_m / beta
            y += (math.cos(heading) - math.cos(heading + beta)) * side_m / beta
        heading += beta + turn
    return EndError(x, y)


def fit_square_model(
    cg_cw: EndError, cg_ccw: EndError, side_m: float, start: tuple[float, float]
) -> tuple[float, float]:
    """(alpha, beta) whose ``square_end`` best matches both centres of gravity (least
    squares over their four coordinates, Gauss-Newton from ``start``, eq. 10.6)."""
    a, b = start
    measured = (cg_cw.x, cg_cw.y, cg_ccw.x, cg_ccw.y)

    def residual(a: float, b: float) -> list[float]:
        cw, ccw = square_end(a, b, side_m, True), square_end(a, b, side_m, False)
        return [m - v for m, v in zip(measured, (cw.x, cw.y, ccw.x, ccw.y), strict=True)]

    h = 1e-7
    for _ in range(50):
        r = residual(a, b)
        ja = [(x - y) / h for x, y in zip(r, residual(a + h, b), strict=True)]  # -dr/da
        jb = [(x - y) / h for x, y in zip(r, residual(a, b + h), strict=True)]
        # normal equations of the 2 x 2 problem J d = r
        saa = sum(v * v for v in ja)
        sbb = sum(v * v for v in jb)
        sab = sum(u * v for u, v in zip(ja, jb, strict=True))
        ra = sum(u * v for u, v in zip(ja, r, strict=True))
        rb = sum(u * v for u, v in zip(jb, r, strict=True))
        det = saa * sbb - sab * sab
        if det == 0.0:
            break
        da, db = (sbb * ra - sab * rb) / det, (saa * rb - sab * ra) / det
        a, b = a + da, b + db
        if abs(da) < 1e-12 and abs(db) < 1e-12:
            break
    return a, b


#: How E_b and E_d come from the centres of gravity: the exact square model (eqs. 10.5-
#: 10.7, the default) or the paper's first-order equations (10.2-10.4).
METHOD_NAMES = {"exact": "exact square model", "first-order": "the paper's first-order equations"}
METHODS = tuple(METHOD_NAMES)


@dataclass(frozen=True)
class UmbmarkResult:
    """End errors of the CW and CCW runs, and what follows from them."""

    side_m: float
    track_m: float  # nominal track the odometry uses (b in the paper)
    cw: tuple[EndError, ...]
    ccw: tuple[EndError, ...]
    method: str = "exact"

    def __post_init__(self) -> None:
        if not self.cw or not self.ccw:
            raise ValueError("UMBmark needs at least one run in each direction")
        if self.method not in METHODS:
            raise ValueError(f"UMBmark method {self.method!r}: one of {', '.join(METHODS)}")

    @functools.cached_property
    def _alpha_beta(self) -> tuple[float, float]:
        first = (self.first_order_alpha_rad, self.first_order_beta_rad)
        if self.method == "first-order":
            return first
        return fit_square_model(self.cg_cw, self.cg_ccw, self.side_m, first)

    @property
    def cg_cw(self) -> EndError:
        return _cg(self.cw)

    @property
    def cg_ccw(self) -> EndError:
        return _cg(self.ccw)

    @property
    def first_order_alpha_rad(self) -> float:
        """The paper's turn deficit of each 90 degree turn (eq. 10.2)."""
        return -(self.cg_cw.x + self.cg_ccw.x) / (4.0 * self.side_m)

    @property
    def first_order_beta_rad(self) -> float:
        """The paper's heading change along each leg, left positive (eq. 10.2)."""
        return -(self.cg_cw.x - self.cg_ccw.x) / (4.0 * self.side_m)

    @property
    def alpha_rad(self) -> float:
        """Turn deficit of each 90 degree turn, by ``method``."""
        return self._alpha_beta[0]

    @property
    def beta_rad(self) -> float:
        """Heading change along each leg, left positive, by ``method``."""
        return self._alpha_beta[1]

    @property
    def e_b(self) -> float:
        """Actual / nominal track (eq. 10.3)."""
        return (math.pi / 2) / (math.pi / 2 - self.alpha_rad)

    @property
    def curvature_radius_m(self) -> float:
        """Radius of a leg's arc; infinite when it is straight. First order: the chord
        form of eq. 10.4; exact: the arc of length L, L / beta (eq. 10.7)."""
        if self.method == "first-order":
            half = math.sin(self.beta_rad / 2)
            return math.inf if half == 0 else (self.side_m / 2) / half
        return math.inf if self.beta_rad == 0 else self.side_m / self.beta_rad

    @property
    def e_d(self) -> float:
        """Wheel-diameter ratio D_R / D_L (eq. 10.4; exact: with the actual track,
        nominal x E_b, that the arc's curvature belongs to, eq. 10.7)."""
        r = self.curvature_radius_m
        if math.isinf(r):
            return 1.0
        b = self.track_m if self.method == "first-order" else self.track_m * self.e_b
        return (r + b / 2) / (r - b / 2)

    @property
    def e_max_syst_m(self) -> float:
        """The paper's measure of systematic error: the larger centre-of-gravity distance."""
        return max(math.hypot(c.x, c.y) for c in (self.cg_cw, self.cg_ccw))

    def corrected_track(self) -> float:
        """Track for the odometry that removes the turn error: nominal x E_b."""
        return self.track_m * self.e_b

    def corrected_radii(self, radius_m: float) -> tuple[float, float]:
        """(left, right) radii with ratio E_d and mean ``radius_m`` (the paper's c_L, c_R)."""
        e_d = self.e_d
        return radius_m * 2.0 / (e_d + 1.0), radius_m * 2.0 / (1.0 / e_d + 1.0)

    def as_dict(self, radius_m: float | None = None) -> dict[str, object]:
        out: dict[str, object] = {
            "side_m": self.side_m,
            "track_m": self.track_m,
            "runs": len(self.cw),
            "cw_mm": [[round(e.x * 1e3, 3), round(e.y * 1e3, 3)] for e in self.cw],
            "ccw_mm": [[round(e.x * 1e3, 3), round(e.y * 1e3, 3)] for e in self.ccw],
            "cg_cw_mm": [round(self.cg_cw.x * 1e3, 3), round(self.cg_cw.y * 1e3, 3)],
            "cg_ccw_mm": [round(self.cg_ccw.x * 1e3, 3), round(self.cg_ccw.y * 1e3, 3)],
            "e_max_syst_mm": round(self.e_max_syst_m * 1e3, 3),
            "method": self.method,
            "alpha_deg": math.degrees(self.alpha_rad),
            "beta_deg": math.degrees(self.beta_rad),
            "e_b": self.e_b,
            "e_d": self.e_d,
            "corrected_track_m": self.corrected_track(),
        }
        if radius_m is not None:
            out["corrected_radii_m"] = list(self.corrected_radii(radius_m))
        return out

    def lines(self, radius_m: float | None = None) -> list[str]:
        cw, ccw = self.cg_cw, self.cg_ccw
        out = [
            f"centre of gravity CW:  x {cw.x * 1e3:8.1f} mm  y {cw.y * 1e3:8.1f} mm"
            f"  ({runs_text(len(self.cw))})",
            f"centre of gravity CCW: x {ccw.x * 1e3:8.1f} mm  y {ccw.y * 1e3:8.1f} mm"
            f"  ({runs_text(len(self.ccw))})",
            f"E_max,syst {self.e_max_syst_m * 1e3:.1f} mm",
            f"alpha {math.degrees(self.alpha_rad):+.4f} deg  beta "
            f"{math.degrees(self.beta_rad):+.4f} deg  ({METHOD_NAMES[self.method]})",
            f"E_b {self.e_b:.5f} (track {self.track_m:.5f} m -> {self.corrected_track():.5f} m)",
            f"E_d {self.e_d:.5f} (D_R / D_L)",
        ]
        if radius_m is not None:
            left, right = self.corrected_radii(radius_m)
            out.append(f"corrected radii: left {left:.6f} m  right {right:.6f} m")
        return out


def runs_text(n: int) -> str:
    return "1 run" if n == 1 else f"{n} runs"


Progress = Callable[[float, str], None]

#: A goal of the square: (x m, y m, heading rad or ``None`` for any heading).
SquareGoal = tuple[float, float, float | None]


def square_goals(side_m: float, clockwise: bool) -> list[SquareGoal]:
    """One UMBmark square in its start frame (origin, heading 0; docs/imperfections.md §10).

    Eight goals, each its own ``CMD_GOTO`` that the robot reaches and stops at (never a
    path: a path's corners are passed on a curve, docs/goto.md "Paths"): for each corner,
    the leg (the corner point, any heading: the robot drives straight at it), then the turn
    in place there (the same point with the next leg's heading: within ``goal_pos_tol``
    the robot is captured and only turns); the last turn is back to the start heading.
    The corners are the nominal square's, fixed at the start, so errors do not add up leg
    to leg. ``ddrive umbmark`` and figure 14's replay both drive this list.
    """
    s = -1.0 if clockwise else 1.0
    corners = [(side_m, 0.0), (side_m, s * side_m), (0.0, s * side_m), (0.0, 0.0)]
    out: list[SquareGoal] = []
    for j, (x, y) in enumerate(corners):
        out.append((x, y, None))
        out.append((x, y, wrap((j + 1) % 4 * s * math.pi / 2)))
    return out


def in_frame(goals: Sequence[SquareGoal], start: Pose) -> list[SquareGoal]:
    """``goals`` of the start frame in the odometry frame of the pose ``start``."""
    c, s = math.cos(start.theta), math.sin(start.theta)
    return [
        (
            start.x + c * x - s * y,
            start.y + s * x + c * y,
            None if th is None else wrap(start.theta + th),
        )
        for x, y, th in goals
    ]


def run_square(
    robot: Robot,
    side_m: float,
    clockwise: bool,
    speed_m_s: float,
    turn_rad_s: float,
    progress: Progress | None = None,
) -> SquareResult:
    """Drive one UMBmark square (``square_goals``) from where the robot is; the robot must
    be ACTIVE, with the speed limits of the run in force. ``progress(k, text)``: goals done."""
    robot.require_active()
    robot.wait_for(lambda r: r.pose is not None, robot.response_timeout, "ODOM_POSE")
    if robot.truth is None:
        with contextlib.suppress(NoResponse):
            robot.wait_for(lambda r: r.truth is not None, 0.2, "SIM_TRUTH")
    start, truth_start = robot.pose, robot.truth
    assert start is not None
    t0 = robot.clock.now()
    leg_s = side_m / speed_m_s + (math.pi / 2) / turn_rad_s + 5.0
    goals = in_frame(square_goals(side_m, clockwise), start)
    result = None
    for k, (x, y, th) in enumerate(goals):
        what = f"corner {k // 2 + 1}/4 " + ("leg" if th is None else "turn")
        if progress:
            progress(k, what)
        result = robot.goto(x, y, th, timeout=max(30.0, 3.0 * leg_s))
    if progress:
        progress(len(goals), "done")
    assert result is not None
    return SquareResult(
        side_m=side_m,
        laps=1,
        speed_m_s=speed_m_s,
        seconds=robot.clock.now() - t0,
        odom_start=start,
        odom_end=result.odom,
        truth_start=truth_start,
        truth_end=result.truth if truth_start is not None else None,
    )


def run_umbmark(
    robot: Robot,
    side_m: float,
    runs: int = 5,
    speed_m_s: float = 0.3,
    turn_rad_s: float = 1.0,
    progress: Progress | None = None,
    method: str = "exact",
) -> UmbmarkResult:
    """Drive ``runs`` CW then ``runs`` CCW squares (``square_goals``) and return the
    UMBmark result. The firmware's ``max_linear_speed``/``max_angular_speed`` are
    ``speed_m_s``/``turn_rad_s`` for the runs, restored after. ``progress(done, text)``
    counts goals, 8 a square.

    Needs ``SIM_TRUTH`` (``NoReferenceError`` otherwise, after the first run).
    """
    robot.require_active()
    track = robot.param_get("wheel_separation")
    errors: dict[bool, list[EndError]] = {True: [], False: []}
    done = 0
    with robot.params_for({"max_linear_speed": speed_m_s, "max_angular_speed": turn_rad_s}):
        for clockwise in (True, False):
            for k in range(runs):
                label = f"{'CW' if clockwise else 'CCW'} {k + 1}/{runs}"

                def step(seg: float, text: str, base: int = done, label: str = label) -> None:
                    if progress:
                        progress(base + seg, f"{label} {text}")

                result = run_square(robot, side_m, clockwise, speed_m_s, turn_rad_s, step)
                errors[clockwise].append(end_error(result))
                done += 8
    return UmbmarkResult(side_m, track, tuple(errors[True]), tuple(errors[False]), method=method)


@dataclass(frozen=True)
class Corrections:
    """What ``--apply`` writes: each new value composes with the one in force."""

    track_m: float  # track_in_force x E_b (the result's track is the one in force)
    diameter_ratio: float  # ratio_in_force x E_d


def corrections(result: UmbmarkResult, ratio_in_force: float) -> Corrections:
    """The paper's correction (docs/imperfections.md §10), composed with the parameters the
    odometry already used: E_b and E_d are measured *relative to* them, so the new track is
    ``track x E_b`` and the new ratio ``ratio x E_d`` (the mean radius is kept)."""
    return Corrections(result.corrected_track(), ratio_in_force * result.e_d)


def apply_corrections(robot: Robot, result: UmbmarkResult, radius_m: float) -> list[str]:
    """Write the corrected track and wheel-diameter ratio (not saved to NVM).

    The firmware takes robot-geometry writes only when not ACTIVE, so an ACTIVE robot is
    disabled first (it is at rest after the runs); it is left IDLE. ``result`` must have been
    measured with the parameters now in force (``run_umbmark`` reads the track; the ratio is
    read here).
    """
    out = []
    hb = robot.heartbeat
    if hb is not None and hb.state == "ACTIVE":
        robot.disable()
        out.append("disabled the robot to write its parameters (enable it again to drive)")
    old_ratio = robot.param_get(RADIUS_RATIO_PARAM)
    new = corrections(result, old_ratio)
    now = robot.param_set(TRACK_PARAM, new.track_m)
    out.append(
        f"set {TRACK_PARAM} = {now:.6f} m (was {result.track_m:.6f} m, x E_b {result.e_b:.5f}; "
        "not saved: `ddrive param save`)"
    )
    now = robot.param_set(RADIUS_RATIO_PARAM, new.diameter_ratio)
    left = radius_m * 2.0 / (now + 1.0)
    right = radius_m * 2.0 / (1.0 / now + 1.0)
    out.append(
        f"set {RADIUS_RATIO_PARAM} = {now:.6f} (was {old_ratio:.6f}, x E_d {result.e_d:.5f}: "
        f"radii left {left:.6f} m, right {right:.6f} m; not saved: `ddrive param save`)"
    )
    return out
