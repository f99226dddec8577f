"""Interrupted lockstep waits (issue 28, defect 1): an exception raised while a SimClock
waits (a callback's KeyboardInterrupt, a SIGALRM handler's at a random moment) leaves the
clock usable, every later wait ends within its timeout, and no GOAL_STATUS is lost.

Against the real simulator in lockstep (the ``ddrive_lockstep`` fixture of the package's
pytest plugin). Random moments come from a seeded generator; the invariants hold at any.
"""
from __future__ import annotations

import os
import random
import select
import signal

import ddrive
import pytest
from conftest import BUILD, CHANNEL

SIM = BUILD / "ddrive-sim"

#: Wall seconds a SimClock may wait for a SIM_CLOCK here: a hang shows as NoResponse.
REPLY_S = 5.0


class Alarm(Exception):
    """What the SIGALRM handler raises."""


def granted(clock, seconds: float = 0.05) -> None:
    """The clock still grants: a sleep of ``seconds`` of simulated time comes back."""
    t0 = clock.now_us()
    clock.sleep(seconds)
    assert clock.now_us() >= t0 + round(seconds * 1e6)


def test_callback_interrupt_leaves_the_clock_granting(ddrive_lockstep):
    robot, clock = ddrive_lockstep.robot, ddrive_lockstep.clock
    clock.reply_timeout = REPLY_S
    clock.now()

    def boom(name, value):
        if name == "HEARTBEAT":
            raise KeyboardInterrupt

    robot.add_listener(boom)
    with pytest.raises(KeyboardInterrupt):
        clock.sleep(0.5)
    robot.remove_listener(boom)
    for _ in range(3):
        granted(clock, 0.25)
    robot.enable()
    assert robot.heartbeat.state == "ACTIVE"


def test_interrupted_goal_then_disable_reports_aborted(ddrive_lockstep):
    """A KeyboardInterrupt from a callback in the middle of a goal; the robot is then
    disabled, and its GOAL_STATUS ABORTED reaches the Robot."""
    robot, clock = ddrive_lockstep.robot, ddrive_lockstep.clock
    clock.reply_timeout = REPLY_S
    robot.param_set("cmd_timeout", 0)  # the goal stays active after the interrupt
    robot.enable()
    seen = []

    def boom(name, value):
        if name == "GOAL_STATUS" and value.status == "ACTIVE":
            seen.append(value)
            if len(seen) == 3:
                raise KeyboardInterrupt

    robot.add_listener(boom)
    with pytest.raises(KeyboardInterrupt):
        robot.goto(2.0, 0.0, timeout=20.0)
    robot.remove_listener(boom)
    granted(clock)
    robot.disable()
    robot.wait_for(
        lambda r: r.goal_status is not None and r.goal_status.status == "ABORTED",
        2.0,
        "GOAL_STATUS ABORTED after DISABLE",
    )


def sim_stderr(pr) -> str:
    """What the simulator has written on stderr so far (without blocking)."""
    out = ""
    fd = pr.p.stderr.fileno()
    while select.select([fd], [], [], 0)[0]:
        chunk = os.read(fd, 4096).decode()
        if not chunk:
            break
        out += chunk
    return out


def test_sigalrm_at_random_moments_never_wedges_the_clock(spawn, bus):
    """SIGALRM at seeded random moments of goals, sleeps and parameter reads; after each,
    the clock grants within its timeout, the robot answers, and the simulator never went
    10 s without a grant (its own line: a wedged clock waits out its reply_timeout)."""
    pr = spawn([SIM, "--lockstep", "--channel", CHANNEL, "--truth"], "ddrive-sim")
    pr.wait_line("waiting for SIM_STEP", timeout=30)
    rng = random.Random(28)

    armed = [False]  # the alarm interrupts only inside the try below, never its way in or out

    def alarm(signum, frame):
        if armed[0]:
            raise Alarm

    old = signal.signal(signal.SIGALRM, alarm)
    interrupted = 0
    log = ""
    try:
        with ddrive.SimClock(bus) as clock, ddrive.Robot(bus, clock=clock) as robot:
            robot.enable()
            for k in range(40):
                try:
                    armed[0] = True
                    signal.setitimer(signal.ITIMER_REAL, rng.uniform(0.0005, 0.03))
                    if k % 3 == 0:
                        robot.goto(rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), timeout=10.0)
                    elif k % 3 == 1:
                        clock.sleep(rng.uniform(0.01, 0.5))
                    else:
                        robot.param_get("cmd_timeout")
                    armed[0] = False
                except Alarm:
                    interrupted += 1
                finally:
                    armed[0] = False
                    signal.setitimer(signal.ITIMER_REAL, 0)
                granted(clock)
                hb = robot.wait_heartbeat(1.0)
                if hb.state != "ACTIVE":
                    robot.enable()
                log += sim_stderr(pr)
                assert "no SIM_STEP" not in log, f"step {k}: the clock stalled: {log}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert interrupted > 0, "no alarm landed inside a wait: the test tested nothing"


def test_goal_handle_cancelled_from_another_thread_in_lockstep(ddrive_lockstep):
    """cancel() from another thread only sets a flag; the thread in wait()/result()
    stops the robot at its next period (docs/host.md)."""
    import threading

    from ddrive import GoalCancelled

    robot, clock = ddrive_lockstep.robot, ddrive_lockstep.clock
    clock.reply_timeout = REPLY_S
    robot.enable()
    handle = robot.start_goto(2.0, 0.0, timeout=30.0)
    assert handle.wait(0.5) is False  # 0.5 s of simulated time: on its way
    assert handle.status == "ACTIVE"
    t = threading.Thread(target=handle.cancel)
    t.start()
    t.join()
    with pytest.raises(GoalCancelled):
        handle.result(5.0)
    clock.sleep(1.0)
    assert abs(robot.twist.linear) < 0.01
    granted(clock)


def test_async_robot_in_lockstep(ddrive_lockstep):
    """AsyncRobot on the fixture's SimClock: its worker thread is the one that sleeps."""
    import asyncio

    bus, clock = ddrive_lockstep.bus, ddrive_lockstep.clock
    clock.reply_timeout = REPLY_S

    async def main():
        async with ddrive.AsyncRobot(bus, clock=clock, lock=False) as robot:
            await robot.enable()
            result = await robot.goto(0.3, 0.1, timeout=20.0)
            return result

    result = asyncio.run(main())
    assert result.odom_error[0] < 0.01
    granted(clock)
