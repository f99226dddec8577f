"""Property tests of the host API in lockstep against the real simulator (issue 28):
random sequences of API calls, exceptions raised from callbacks at random moments, and
close(). After each step the clock still grants within its timeout, no wait outlives its
timeout (a silent simulator is NoResponse, never a hang), and after close() the robot is
stopped. Seeded (derandomize), about a minute."""
from __future__ import annotations

import math

import ddrive
import pytest
from conftest import BUILD, CHANNEL
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

SIM = BUILD / "ddrive-sim"
REPLY_S = 5.0


class Boom(Exception):
    """What a callback raises."""


actions = st.lists(
    st.one_of(
        st.tuples(st.just("enable")),
        st.tuples(st.just("disable")),
        st.tuples(st.just("sleep"), st.floats(0.001, 0.4)),
        st.tuples(st.just("goto"), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4)),
        st.tuples(st.just("drive"), st.floats(-0.3, 0.3), st.floats(-1.0, 1.0)),
        st.tuples(st.just("param"),),
        st.tuples(st.just("boom"), st.integers(1, 60), st.sampled_from([Boom, KeyboardInterrupt])),
    ),
    min_size=1,
    max_size=8,
)


@pytest.fixture(scope="module")
def lockstepped():
    """One lockstepped simulator for every example (started and stopped here)."""
    import subprocess

    pr = subprocess.Popen([str(SIM), "--lockstep", "--channel", CHANNEL, "--truth"],
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert pr.stdout is not None and "waiting for SIM_STEP" in pr.stdout.readline()
    yield pr
    pr.terminate()
    assert pr.wait(30) == 0
    pr.stdout.close()


def granted(clock) -> None:
    t0 = clock.now_us()
    clock.sleep(0.01)
    assert clock.now_us() >= t0 + 10_000


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(steps=actions)
def test_random_api_sequences_keep_every_promise(lockstepped, steps):
    import can

    bus = can.Bus(interface="socketcan", channel=CHANNEL)
    try:
        with ddrive.SimClock(bus, reply_timeout=REPLY_S) as clock:
            robot = ddrive.Robot(bus, clock=clock)
            try:
                for step in steps:
                    kind = step[0]
                    try:
                        if kind == "enable":
                            robot.clear_faults() if robot.heartbeat and robot.heartbeat.state in (
                                "FAULT", "ESTOP") else None
                            robot.enable()
                        elif kind == "disable":
                            robot.disable()
                        elif kind == "sleep":
                            clock.sleep(step[1])
                        elif kind == "goto":
                            robot.goto(step[1], step[2], timeout=5.0)
                        elif kind == "drive":
                            robot.drive(step[1], step[2], duration=0.2)
                        elif kind == "param":
                            robot.param_get("cmd_timeout")
                        elif kind == "boom":
                            count, exc = [0], step[2]

                            def boom(name, value, count=count, exc=exc, at=step[1]):
                                count[0] += 1
                                if count[0] == at:
                                    raise exc

                            robot.add_listener(boom)
                            try:
                                clock.sleep(0.3)
                            finally:
                                robot.remove_listener(boom)
                    except (Boom, KeyboardInterrupt):
                        pass
                    except (ddrive.StateError, ddrive.GoalAborted, ddrive.GoalTimeout):
                        pass  # the robot's answer (not ACTIVE, a fault, far away): allowed
                    granted(clock)  # the clock grants within its timeout after every step
            finally:
                robot.close()
            # after close() the robot is stopped: not ACTIVE, or at rest
            with ddrive.Robot(bus, clock=clock, lock=False, disable_on_close=False) as look:
                clock.sleep(0.6)
                hb = look.wait_heartbeat(1.0)
                twist = look.twist
                assert hb.state != "ACTIVE" or (twist is not None and math.hypot(
                    twist.linear, twist.angular) < 0.01), (hb, twist)
    finally:
        bus.shutdown()
