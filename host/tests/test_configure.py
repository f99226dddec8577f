"""``Robot.configure`` and ``ddrive configure`` against the fake robot.

The factory configuration comes from the real simulator (``ddrive-sim
--print-factory``), which ``make`` builds before the host tests run.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ddrive.cli import main
from ddrive.configure import factory_config
from ddrive.errors import OutOfRange, StateError
from ddrive.robot import Robot
from fakebot import ACTIVE, FakeRobot

ROBOTS = Path(__file__).resolve().parents[2] / "robots"


def run(channel: str, *argv: str) -> int:
    return main(["-i", "virtual", "-c", channel, *argv])


def test_factory_config_of_the_default_robot_is_the_firmware_default() -> None:
    want = factory_config(ROBOTS / "default.ini")
    from ddrive.dbc import Protocol

    infos = Protocol.load().params
    for name, value in want.items():
        assert infos[name].default == pytest.approx(value, abs=infos[name].scale / 2), name


def test_configure_writes_all_and_saves(robot: Robot, fake: FakeRobot) -> None:
    heavy = factory_config(ROBOTS / "heavy.ini")
    old = robot.configure(heavy)
    assert old["wheel_radius"] == pytest.approx(0.05)
    for name, value in heavy.items():
        assert robot.param_get(name) == pytest.approx(value, abs=robot.params[name].scale), name
    assert fake.saved is not None  # SAVE reached the robot


def test_configure_refused_when_active_writes_nothing(robot: Robot, fake: FakeRobot) -> None:
    fake.state = ACTIVE
    before = dict(fake.params)
    with pytest.raises(StateError, match="ACTIVE: configure needs IDLE .* nothing was written"):
        robot.configure(factory_config(ROBOTS / "heavy.ini"))
    assert fake.params == before


def test_configure_out_of_range_writes_nothing(robot: Robot, fake: FakeRobot) -> None:
    before = dict(fake.params)
    with pytest.raises(OutOfRange, match="wheel_radius .* nothing was written"):
        robot.configure({"gear_ratio": 20.0, "wheel_radius": 5.0})
    assert fake.params == before


def test_cli_configure_dry_run_lists_differences(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    before = dict(fake.params)
    assert run(channel, "configure", str(ROBOTS / "small.ini"), "--dry-run") == 0
    out = capsys.readouterr().out
    assert "wheel_radius" in out and "0.016 m" in out and "nothing written" in out
    assert fake.params == before
    assert run(channel, "configure", str(ROBOTS / "small.ini")) == 0
    assert "saved" in capsys.readouterr().out
    assert run(channel, "configure", str(ROBOTS / "small.ini")) == 0
    assert "already has this configuration" in capsys.readouterr().out


def test_cli_configure_bad_robot_file_names_line_and_key(
    fake: FakeRobot, channel: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.ini"
    bad.write_text("[firmware]\ncurrent_limit_a = 99\n")
    assert run(channel, "configure", str(bad)) == 1
    err = capsys.readouterr().err
    assert f"{bad}:2: [firmware] current_limit_a" in err
    assert "Traceback" not in err
