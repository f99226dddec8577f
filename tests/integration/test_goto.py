"""CMD_GOTO over vcan0 against the real ddrive-sim: a goal reached within the arrival
tolerances judged against SIM_TRUTH, a 16-goal path, a host killed mid-goal, ESTOP
mid-path, bad goals (docs/goto.md)."""

from __future__ import annotations

import math
import signal
import struct

import pytest
from conftest import ROOT
from ddrive.errors import GoalAborted
from ddrive.robot import Robot
from simbus import msg_id, send_raw

DDRIVE = str(ROOT / ".venv" / "bin" / "ddrive")
POS_TOL_M = 0.005  # the goal_pos_tol default
HEADING_TOL_RAD = math.radians(0.5)  # the goal_heading_tol default


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def test_goto_reaches_pose_within_tolerances_against_truth(sim, bus):
    sim()
    with Robot(bus) as robot:
        _slack_watchdog(robot)
        robot.enable()
        res = robot.goto(1.0, 0.5, math.pi / 2, timeout=60)
        truth = res.truth
        assert truth is not None
        dist = math.hypot(truth.x - 1.0, truth.y - 0.5)
        head = abs(_wrap(truth.theta - math.pi / 2))
        assert dist <= POS_TOL_M, f"{dist * 1e3:.2f} mm from the goal by SIM_TRUTH"
        assert head <= HEADING_TOL_RAD, f"{math.degrees(head):.3f} deg off by SIM_TRUTH"
        assert robot.goal_status is not None and robot.goal_status.status == "REACHED"


def _slack_watchdog(robot: Robot) -> None:
    """cmd_timeout 2 s: the real-time simulator on a loaded machine stalls and then catches
    up, which the 250 ms default takes for a silent host (the watchdog's own test is
    test_host_killed_mid_goal_leaves_robot_stopped_by_watchdog)."""
    robot.param_set("cmd_timeout", 2.0)


def test_path_of_16_goals_completes(sim, bus):
    sim()
    path = [(0.6 * math.sin(2 * math.pi * k / 16), 0.6 - 0.6 * math.cos(2 * math.pi * k / 16))
            for k in range(1, 17)]
    seen: set[int] = set()
    with Robot(bus) as robot:
        _slack_watchdog(robot)
        robot.enable()
        res = robot.follow([*path[:-1], (*path[-1], 0.0)], timeout=120,
                           progress=lambda i, _d: seen.add(i))
        st = robot.goal_status
        assert st is not None and st.status == "REACHED" and st.queued == 0
        assert res.odom_error[0] <= POS_TOL_M
        assert len(seen) >= 8  # progress went through the goals


def test_host_killed_mid_goal_leaves_robot_stopped_by_watchdog(sim, bus, spawn):
    sim()
    with Robot(bus, lock=False) as robot:  # an observer: the node is the CLI's
        robot.enable()
        host = spawn([DDRIVE, "-c", "vcan0", "goto", "3", "0"], "ddrive goto")
        robot.wait_for(lambda r: r.twist is not None and r.twist.linear > 0.3, 20,
                       "the robot to drive towards the goal")
        host.stop(signal.SIGKILL)
        robot.wait_for(lambda r: r.heartbeat is not None and "CMD_TIMEOUT" in r.heartbeat.warnings,
                       5, "the CMD_TIMEOUT warning")
        robot.wait_for(lambda r: r.twist is not None and abs(r.twist.linear) < 0.002
                       and abs(r.twist.angular) < 0.005, 5, "the robot at rest")
        assert robot.pose is not None and robot.pose.x < 2.5
        # stopped, not done: the goal waits for a host to repeat it (as CMD_VELOCITY would)
        st = robot.goal_status
        assert st is not None and st.status == "ACTIVE"
        rest = robot.pose
        last = robot.heartbeat
        robot.wait_for(lambda r: r.heartbeat is not last, 5, "one more heartbeat")
        robot.wait_for(lambda r: r.pose is not rest, 5, "one more ODOM_POSE")
        assert robot.pose is not None and abs(robot.pose.x - rest.x) < 0.002  # still at rest


def test_estop_mid_path_aborts(sim, bus):
    sim()
    with Robot(bus) as robot:
        robot.enable()
        robot.send_goal(1.0, 0.0, 0.0, 10, 0)
        robot.send_goal(1.0, 1.0, 0.0, 11, 1)
        robot.send_goal(0.0, 1.0, 0.0, 12, 1)
        robot.wait_for(lambda r: r.twist is not None and r.twist.linear > 0.2, 10,
                       "the robot to start along the path")
        robot.estop()
        robot.wait_for(lambda r: r.goal_status is not None and r.goal_status.status == "ABORTED",
                       5, "GOAL_STATUS ABORTED after ESTOP")
        assert robot.goal_status is not None and robot.goal_status.queued == 0
        with pytest.raises(GoalAborted):
            robot.clear_faults()
            robot.enable()
            robot.send_goal(0.5, 0.0, 0.0, 20, 0)
            robot.wait_for(lambda r: r.goal_status is not None and r.goal_status.goal_id == 20,
                           5, "the new goal active")
            robot.set_velocity(0.0, 0.0)  # a motion command takes over
            robot.wait_for(lambda r: r.goal_status is not None
                           and r.goal_status.status == "ABORTED", 5, "ABORTED by CMD_VELOCITY")
            raise GoalAborted(robot.goal_status.reason)


def _raw_goto(robot: Robot, x_mm: int, goal_id: int, flags: int) -> None:
    """A CMD_GOTO packed by hand: the host's encoder refuses what the DBC's ranges do."""
    send_raw(robot.bus, msg_id("CMD_GOTO", robot.node_id),
             struct.pack("<hhhBB", x_mm, 0, 0, goal_id, flags))


def test_bad_goals_counted_and_change_nothing(sim, bus):
    sim()
    with Robot(bus) as robot:
        hb = robot.wait_heartbeat()
        robot.send_goal(0.5, 0.0, 0.0, 1, 0)  # in IDLE
        robot.wait_for(lambda r: r.heartbeat is not None and r.heartbeat.rx_errors > hb.rx_errors,
                       5, "rx_errors to count the goal sent in IDLE")
        robot.enable()
        before = robot.wait_heartbeat().rx_errors
        _raw_goto(robot, 500, 0, 0)  # goal_id 0
        _raw_goto(robot, 500, 2, 8)  # unknown flag bit
        robot.wait_for(lambda r: r.heartbeat is not None and r.heartbeat.rx_errors >= before + 2,
                       5, "two more rx_errors")
        assert robot.goal_status is None  # nothing ever became a goal
        # far goals: none is reached or passed while the queue fills (an APPEND to an
        # empty queue would start a new one)
        for k in range(16):
            robot.send_goal(2.0 + 0.1 * k, 0.0, 0.0, 30 + k, 0 if k == 0 else 1)
        robot.wait_for(lambda r: r.goal_status is not None and r.goal_status.queued == 15,
                       5, "GOAL_STATUS with 15 goals queued behind the active one")
        errors = robot.wait_heartbeat().rx_errors
        robot.send_goal(1.0, 0.0, 0.0, 99, 1)  # the 17th: queue full
        robot.wait_for(lambda r: r.goal_status is not None
                       and r.goal_status.reason == "QUEUE_FULL", 5, "QUEUE_FULL in GOAL_STATUS")
        st = robot.goal_status
        assert st is not None and st.status == "ACTIVE" and st.goal_id == 30 and st.queued == 15
        robot.wait_for(lambda r: r.heartbeat is not None and r.heartbeat.rx_errors == errors + 1,
                       5, "the full queue's APPEND counted in rx_errors")
        robot.stop()
