"""UMBmark's computation (docs/imperfections.md §10) on synthetic squares.

A kinematic robot with known wheel radii and track drives the square exactly as the
odometry commands it (equal wheel rotations on the legs, opposite ones for 90 degree
odometry turns); its true end position is the error. The estimates must recover the
E_d and E_b the robot was built with.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from ddrive.umbmark import EndError, UmbmarkResult

R_NOM = 0.05
TRACK_NOM = 0.20


def _advance(x: float, y: float, th: float, ds: float, dth: float) -> tuple[float, float, float]:
    a = dth / 2
    sinc = 1.0 if a == 0 else math.sin(a) / a
    return x + ds * sinc * math.cos(th + a), y + ds * sinc * math.sin(th + a), th + dth


def synthetic_end_error(side: float, e_d: float, e_b: float, clockwise: bool) -> EndError:
    r_l = R_NOM * 2 / (e_d + 1)
    r_r = R_NOM * 2 / (1 / e_d + 1)
    b_act = TRACK_NOM * e_b
    s = -1.0 if clockwise else 1.0
    x = y = th = 0.0
    for _ in range(4):
        phi = side / R_NOM  # odometry: straight, both wheels the same rotation
        x, y, th = _advance(x, y, th, (r_l + r_r) / 2 * phi, (r_r - r_l) * phi / b_act)
        phi = (math.pi / 2) * TRACK_NOM / (2 * R_NOM)  # odometry: 90 degrees in place
        x, y, th = _advance(x, y, th, s * (r_r - r_l) / 2 * phi, s * (r_r + r_l) * phi / b_act)
    return EndError(x, y)  # odometry ends at the start: the error is the true end


def result_for(side: float, e_d: float, e_b: float, runs: int = 5) -> UmbmarkResult:
    cw = tuple(synthetic_end_error(side, e_d, e_b, True) for _ in range(runs))
    ccw = tuple(synthetic_end_error(side, e_d, e_b, False) for _ in range(runs))
    return UmbmarkResult(side, TRACK_NOM, cw, ccw)


@pytest.mark.parametrize(
    ("e_d", "e_b"),
    [
        (1.0, 1.0),
        (1.003, 1.0),
        (0.996, 1.0),
        (1.0, 1.02),
        (1.0, 0.97),
        (1.003, 1.02),
        (0.998, 0.99),
    ],
)
def test_umbmark_recovers_ed_and_eb_of_a_synthetic_robot(e_d: float, e_b: float) -> None:
    res = result_for(1.0, e_d, e_b)
    # a first-order method: its errors are of second order in alpha and beta
    # (at L = 4 m and E_d = 1.003, beta is 3.4 degrees and E_b is 0.3 % off)
    assert res.e_b == pytest.approx(e_b, abs=1.5e-3)
    assert res.e_d == pytest.approx(e_d, abs=0.12 * abs(e_d - 1) + 1e-5)


def test_umbmark_ideal_robot_has_no_systematic_error() -> None:
    res = result_for(4.0, 1.0, 1.0)
    assert res.e_max_syst_m == pytest.approx(0.0, abs=1e-12)
    assert res.e_b == pytest.approx(1.0) and res.e_d == pytest.approx(1.0)
    assert math.isinf(res.curvature_radius_m) or abs(res.curvature_radius_m) > 1e9


def test_umbmark_signs_follow_the_paper() -> None:
    # wide real track: turns fall short (alpha > 0); bigger right wheel: legs curve left
    res = result_for(4.0, 1.003, 1.02)
    assert res.alpha_rad > 0 and res.beta_rad > 0
    # first order: x_cg,ccw = 2L(beta - alpha), x_cg,cw = -2L(beta + alpha)
    a, b = res.first_order_alpha_rad, res.first_order_beta_rad
    assert a > 0 and b > 0
    assert res.cg_ccw.x == pytest.approx(2 * 4.0 * (b - a), rel=1e-9)
    assert res.cg_cw.x == pytest.approx(-2 * 4.0 * (b + a), rel=1e-9)


def test_umbmark_corrections_remove_the_errors() -> None:
    res = result_for(1.0, 1.003, 1.02)
    assert res.corrected_track() == pytest.approx(TRACK_NOM * 1.02, rel=1e-3)
    left, right = res.corrected_radii(R_NOM)
    assert right / left == pytest.approx(1.003, abs=4e-4)
    assert (left + right) / 2 == pytest.approx(R_NOM, rel=1e-12)


def test_umbmark_centre_of_gravity_is_the_mean() -> None:
    res = UmbmarkResult(
        1.0,
        TRACK_NOM,
        (EndError(0.01, 0.02), EndError(0.03, -0.02)),
        (EndError(-0.01, 0.0),),
    )
    assert res.cg_cw == EndError(0.02, 0.0)
    assert res.cg_ccw == EndError(-0.01, 0.0)
    assert res.first_order_alpha_rad == pytest.approx(-(0.02 - 0.01) / 4.0)
    assert res.as_dict(R_NOM)["runs"] == 2


def test_umbmark_needs_runs_both_ways() -> None:
    with pytest.raises(ValueError, match="each direction"):
        UmbmarkResult(1.0, TRACK_NOM, (), (EndError(0, 0),))


# ----------------------------------------------------------------- --apply on the fake robot
def test_apply_corrections_writes_track_and_ratio_composed(robot, fake) -> None:
    from fakebot import ACTIVE, IDLE

    from ddrive.umbmark import RADIUS_RATIO_PARAM, TRACK_PARAM, apply_corrections

    # a robot whose odometry already has a correction in force: ratio 1.001, track 0.203
    fake.params[fake.index[RADIUS_RATIO_PARAM]] = round(1.001 / fake.scale(RADIUS_RATIO_PARAM))
    fake.params[fake.index[TRACK_PARAM]] = round(0.203 / fake.scale(TRACK_PARAM))
    robot.enable()
    assert fake.state == ACTIVE
    res = dataclasses.replace(result_for(4.0, 1.002, 1.01), track_m=0.203)
    out = apply_corrections(robot, res, R_NOM)
    assert fake.state == IDLE  # geometry is written only when not ACTIVE
    # docs/imperfections.md §10: track x E_b, ratio x E_d (relative to those in force)
    assert fake.value(TRACK_PARAM) == pytest.approx(0.203 * res.e_b, abs=1e-6)
    assert fake.value(RADIUS_RATIO_PARAM) == pytest.approx(1.001 * res.e_d, abs=1e-6)
    assert res.e_d == pytest.approx(1.002, abs=3e-4) and res.e_b == pytest.approx(1.01, abs=2e-3)
    text = "\n".join(out)
    assert f"set {TRACK_PARAM}" in text and f"set {RADIUS_RATIO_PARAM}" in text
    assert "disabled the robot" in text
    assert fake.saved is None  # not saved to NVM


def test_apply_corrections_out_of_range_ratio_is_refused(robot, fake) -> None:
    from ddrive.errors import DdriveError
    from ddrive.umbmark import RADIUS_RATIO_PARAM, apply_corrections

    # 1.09 x 1.02 = 1.112 is beyond the DBC's 0.9..1.1: the robot refuses, the host says so
    fake.params[fake.index[RADIUS_RATIO_PARAM]] = round(1.09 / fake.scale(RADIUS_RATIO_PARAM))
    res = result_for(1.0, 1.02, 1.0)
    with pytest.raises(DdriveError):
        apply_corrections(robot, res, R_NOM)
    assert fake.value(RADIUS_RATIO_PARAM) == pytest.approx(1.09, abs=1e-6)


# ------------------------------------------------- the square as the paper drives it
def test_square_goals_are_legs_and_turns_in_place_at_fixed_corners() -> None:
    from ddrive.umbmark import square_goals

    for clockwise, s in ((True, -1.0), (False, 1.0)):
        goals = square_goals(4.0, clockwise)
        corners = [(4.0, 0.0), (4.0, s * 4.0), (0.0, s * 4.0), (0.0, 0.0)]
        assert len(goals) == 8
        for j, (cx, cy) in enumerate(corners):
            leg, turn = goals[2 * j], goals[2 * j + 1]
            assert leg == (cx, cy, None)  # straight at the corner, any heading
            assert turn[:2] == (cx, cy)  # then in place, to the next leg's heading
            assert turn[2] is not None
            want = (j + 1) * s * math.pi / 2
            assert math.cos(turn[2] - want) == pytest.approx(1.0)
        assert goals[-1] == (0.0, 0.0, 0.0)  # back at the start, with its heading


def test_square_goals_in_the_odometry_frame_of_the_start() -> None:
    from ddrive.telemetry import Pose
    from ddrive.umbmark import in_frame, square_goals

    start = Pose(1.0, -2.0, math.pi / 2, 0.0)
    got = in_frame(square_goals(1.0, False), start)
    assert got[0][0] == pytest.approx(1.0) and got[0][1] == pytest.approx(-1.0)
    assert got[0][2] is None
    assert got[1][2] == pytest.approx(math.pi)  # heading pi/2 + the first left turn
    assert got[-1][:2] == pytest.approx((1.0, -2.0)) and got[-1][2] == pytest.approx(math.pi / 2)


def test_run_umbmark_stops_at_every_corner_and_turns_in_place(channel, bus) -> None:
    """On the fake robot: each goal of ``square_goals`` is its own CMD_GOTO (never APPENDed
    to a path), sent in order once the previous was reached, the corners are reached, and
    the speed limits are restored."""
    import struct

    from ddrive.robot import Robot
    from ddrive.umbmark import run_umbmark, square_goals
    from fakebot import ACTIVE, ANY_HEADING, APPEND, CMD_GOTO, FakeRobot

    side = 0.1
    fake = FakeRobot(channel, truth=True, truth_offset=(1.0, -2.0, 0.7))
    with fake, Robot(bus, node_id=1, response_timeout=10.0) as robot:
        robot.wait_heartbeat()
        before = {n: robot.param_get(n) for n in ("max_linear_speed", "max_angular_speed")}
        robot.enable()
        assert fake.state == ACTIVE
        res = run_umbmark(robot, side, runs=1, speed_m_s=0.5, turn_rad_s=2.0)
        after = {n: robot.param_get(n) for n in ("max_linear_speed", "max_angular_speed")}
    assert after == before
    # the fake's truth is its odometry (in another frame): no error
    assert res.e_max_syst_m == pytest.approx(0.0, abs=3e-3)
    sent = []
    for m in fake.received:
        if m.arbitration_id & 0x1F == CMD_GOTO:
            x, y, th, gid, flags = struct.unpack("<hhhBB", bytes(m.data))
            assert not flags & APPEND, "a goal appended to a path: its corner would be passed"
            if not sent or sent[-1][3] != gid:
                sent.append((x * 1e-3, y * 1e-3, th * 1e-4, gid, flags))
    want = square_goals(side, True) + square_goals(side, False)
    assert len(sent) == len(want)
    for (x, y, th, _gid, flags), (wx, wy, wth) in zip(sent, want, strict=True):
        # the CCW square starts where the CW one ended (within the fake's 2 mm), CAN mm
        assert (x, y) == pytest.approx((wx, wy), abs=4e-3)
        assert bool(flags & ANY_HEADING) == (wth is None)
        if wth is not None:
            assert abs(math.remainder(th - wth, 2 * math.pi)) < 5e-3  # and the fake's 2 mrad
    # each corner reached, not cut (the fake takes a goal's point within 2 mm)
    _, hi_x, lo_y, hi_y = fake.extent
    assert hi_x >= side - 3e-3 and lo_y <= -side + 3e-3 and hi_y >= side - 3e-3


def test_square_end_is_eq_10_1_to_first_order() -> None:
    from ddrive.umbmark import square_end

    side, a, b = 4.0, 1e-5, 2e-5
    cw, ccw = square_end(a, b, side, True), square_end(a, b, side, False)
    assert cw.x == pytest.approx(-2 * side * (b + a), rel=1e-3)
    assert ccw.x == pytest.approx(2 * side * (b - a), rel=1e-3)


def test_exact_model_recovers_the_robot_the_first_order_equations_miss() -> None:
    """An ideal robot with E_b 1.02 and E_d 1.003 on a 0.2 m track, 4 m square: the exact
    model gives both back; the paper's equations are biased (docs/imperfections.md §10)."""
    import math

    from ddrive.umbmark import UmbmarkResult, square_end

    e_b, e_d, track, side = 1.02, 1.003, 0.2, 4.0
    alpha = math.pi / 2 * (1 - 1 / e_b)
    beta = side * 2 * (e_d - 1) / ((e_d + 1) * track * e_b)  # curvature on the actual track
    cw, ccw = square_end(alpha, beta, side, True), square_end(alpha, beta, side, False)
    exact = UmbmarkResult(side, track, (cw,), (ccw,))
    assert exact.method == "exact"
    assert exact.e_b == pytest.approx(e_b, abs=1e-9) and exact.e_d == pytest.approx(e_d, abs=1e-9)
    paper = UmbmarkResult(side, track, (cw,), (ccw,), method="first-order")
    assert abs(paper.e_b - e_b) > 0.004  # 1.0153: the bias the exact model removes
    assert paper.alpha_rad == pytest.approx(paper.first_order_alpha_rad)


def test_unknown_method_is_refused() -> None:
    from ddrive.umbmark import EndError, UmbmarkResult

    with pytest.raises(ValueError, match="exact, first-order"):
        UmbmarkResult(1.0, 0.2, (EndError(0, 0),), (EndError(0, 0),), method="magic")
