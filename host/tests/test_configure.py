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
    with pytest.raises(StateError, match=r"ACTIVE: configure needs IDLE .* nothing was written"):
        robot.configure(factory_config(ROBOTS / "heavy.ini"))
    assert fake.params == before


def test_configure_out_of_range_writes_nothing(robot: Robot, fake: FakeRobot) -> None:
    before = dict(fake.params)
    with pytest.raises(OutOfRange, match=r"wheel_radius .* nothing was written"):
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
    assert run(channel, "configure", str(bad)) == 2
    err = capsys.readouterr().err
    assert f"{bad}:2: [firmware] current_limit_a" in err
    assert "Traceback" not in err


def test_cli_configure_refuses_a_trip_above_the_battery_and_writes_nothing(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Defect 8: heavy.ini's 21 V trip was written and saved on a 12 V robot."""
    before = dict(fake.params)
    assert run(channel, "configure", str(ROBOTS / "heavy.ini")) == 2
    err = capsys.readouterr().err
    assert "undervoltage_trip 21 V" in err and "battery measures 12.00 V" in err
    assert err.count("\n") == 1 and "nothing was written" in err
    assert fake.params == before and fake.saved is None


def test_cli_configure_in_undervoltage_fault_names_the_way_out(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from ddrive.dbc import Protocol
    from fakebot import FAULT

    bits = Protocol.load().choices("HEARTBEAT", "faults")
    fake.state = FAULT
    fake.faults = next(k for k, v in bits.items() if v == "UNDERVOLTAGE")
    fake.fault_cause = True
    assert run(channel, "configure", str(ROBOTS / "small.ini")) == 1
    err = capsys.readouterr().err
    assert "(`ddrive param set undervoltage_trip V`), then `ddrive clear`" in err
    assert run(channel, "param", "set", "undervoltage_trip", "6") == 0  # that way out works


def test_cli_configure_reads_back_before_save_and_restores_on_a_difference(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Defect 9: two configures at once both said "saved", and the store held a mix."""
    radius = fake.index["wheel_radius"]
    before = dict(fake.params)

    def other_command(bot: FakeRobot, index: int) -> None:  # writes once ours are in
        if index == fake.index["undervoltage_trip"]:
            bot.after_write = None
            bot.params[radius] = 44000

    fake.after_write = other_command
    assert run(channel, "configure", str(ROBOTS / "small.ini")) == 1
    err = capsys.readouterr().err
    assert "wheel_radius reads back 0.044 m, not the 0.016 m written" in err
    assert "nothing was saved" in err
    assert fake.saved is None
    assert fake.params == before


@pytest.mark.parametrize(
    ("make", "says"),
    [
        (lambda d: d / "none.ini", "no such file"),
        (lambda d: d, "is a directory"),
        (lambda d: (d / "b.ini").write_bytes(b"\x7fELF\x00\x01") and d / "b.ini", "a binary file"),
        (lambda d: (d / "e.ini").write_bytes(b"") or d / "e.ini", None),
    ],
    ids=["missing", "directory", "binary", "empty"],
)
def test_cli_configure_bad_files_exit_2_and_send_nothing(
    fake: FakeRobot, channel: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], make, says
) -> None:
    path = make(tmp_path)
    code = run(channel, "configure", str(path))
    err = capsys.readouterr().err
    if says is None:  # an empty file is the default robot: a valid robot file
        assert code == 0, err
        return
    assert code == 2, err
    assert err.count("\n") == 1 and says in err
    assert fake.received == []
