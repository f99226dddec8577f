"""The rig's own footing: a cloned world evolves exactly as the original (I4 compares two
clones), and a host that follows the rules breaks no invariant."""

from __future__ import annotations

import rig
from binding import World
from rig import Rig


def _obs_key(o) -> tuple:
    return (o.state, o.faults, o.warnings, tuple(o.duty_q15), tuple(o.angle_rad), o.x_m, o.theta_rad)


def test_clone_evolves_like_the_original() -> None:
    r = Rig()
    r.run([["send", 0, "SET_STATE", {"request": 1}, "ok"], ["step", 1],
           ["repeat", 10, [["send", 0, "CMD_VELOCITY", {"linear": 0.8, "angular": 1.0}, "ok"],
                           ["step", 20]]]])
    a, b = r.world.clone(), r.world.clone()
    for _ in range(300):
        assert _obs_key(a.step()) == _obs_key(b.step())
    # the copies are independent of the original and of each other
    a.fault(0, 0, True, 0.0)
    for _ in range(300):
        a.step()
    assert _obs_key(a.step()) != _obs_key(b.step())


def test_a_host_that_follows_the_rules_breaks_no_invariant() -> None:
    r = Rig()
    write = lambda name, v: ["send", 0, "PARAM_REQUEST",
                             {"op": rig.PARAM_OP["WRITE"], "index": rig.PROTO.param(name).index,
                              rig.PROTO.param(name).signal: v}, "ok"]
    r.run([
        write("e2e_mode", 1), ["step", 1],
        ["send", 0, "SET_STATE", {"request": 1}, "ok"], ["step", 1],
        ["repeat", 50, [["send", 0, "CMD_VELOCITY", {"linear": 0.5, "angular": 0.3}, "ok"],
                        ["step", 20]]],
        ["send", 0, "CMD_VELOCITY", {"linear": 0.5, "angular": 0.0}, "crc"], ["step", 20],
        ["send", 0, "CMD_VELOCITY", {"linear": 0.5, "angular": 0.0}, "repeat"], ["step", 20],
        ["step", 2000],  # the watchdog stops it
        ["send", 0, "SET_STATE", {"request": 0}, "ok"], ["step", 100],
        write("cmd_timeout", 0.5), ["step", 1],
        ["estop", True], ["step", 100],
    ])
    assert r.state == rig.STATE["ESTOP"]


def test_world_reads_the_robot_file() -> None:
    w = World()
    assert w.wheel_radius_m > 0 and w.m_eff_kg > 0 and w.i_eff_kg_m2 > 0
