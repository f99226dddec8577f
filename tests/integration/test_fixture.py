"""The pytest plugin's ``ddrive_lockstep`` fixture (issue 28.10): another node id, a robot
file, both given by overriding its fixtures."""
from __future__ import annotations

import pytest
from conftest import ROOT


class TestNode3:
    @pytest.fixture
    def ddrive_node(self) -> int:
        return 3

    def test_robot_and_simulator_on_node_3(self, ddrive_lockstep):
        robot = ddrive_lockstep.robot
        assert robot.node_id == 3 and ddrive_lockstep.clock.nodes == (3,)
        assert robot.wait_heartbeat(1.0).state == "IDLE"
        assert robot.param_get("cmd_timeout") > 0  # node 3 answers its requests


class TestRobotFile:
    @pytest.fixture
    def ddrive_robot_file(self) -> str:
        return str(ROOT / "robots" / "small.ini")

    def test_the_simulator_runs_the_robot_file(self, ddrive_lockstep):
        from ddrive import robot_file

        want = robot_file.load(ROOT / "robots" / "small.ini")
        robot = ddrive_lockstep.robot
        assert robot.param_get("encoder_cpr") == want["encoder_cpr"] == 30720
