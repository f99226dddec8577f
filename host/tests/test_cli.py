"""The ddrive CLI through ``main(argv)`` with ``-i virtual`` against the fake robot."""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path

import can
import pytest

from ddrive.cli import SUBCOMMANDS, main
from ddrive.commands._args import help_texts
from ddrive.commands.plot import Recording
from fakebot import ACTIVE, CMD_VELOCITY, ESTOPPED, IDLE, FakeRobot


def run(channel: str, *argv: str) -> int:
    return main(["-i", "virtual", "-c", channel, *argv])


def test_help_lists_every_command_with_its_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    listing = capsys.readouterr().out.split("\ncommands:\n")[1]
    rows = re.findall(r"^    (\S+) +(\S.*)$", listing, re.MULTILINE)
    assert [name for name, _ in rows] == list(SUBCOMMANDS)


def test_help_texts_come_from_the_handlers_docstring() -> None:
    def two(_args: object) -> int:
        """do a thing

        Do the thing: at length,
        over lines.
        """
        return 0

    def one(_args: object) -> int:
        """read one parameter"""
        return 0

    assert help_texts(two) == ("do a thing", "Do the thing: at length,\n        over lines.")
    assert help_texts(one) == ("read one parameter", "Read one parameter.")


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["bogus"],
        ["drive", "fast", "0", "--duration", "1"],
        ["drive", "0.1", "0"],
        ["drive", "0.1", "0", "--duration", "nan"],
        ["drive", "0.1", "0", "--duration", "-1"],
        ["record", "out.txt"],
        ["plot", "in.log"],
        ["-n", "99", "status"],
        ["-n", "0", "status"],
        ["param", "set", "speed_kp"],
        ["param"],
        ["square", "-1"],
        ["square", "1", "--laps", "0"],
        ["umbmark", "1", "--runs", "0"],
        ["calibrate", "--timeout", "-1"],
        ["configure", "robot.ini", "--timeout", "nan"],
    ],
)
def test_argument_errors_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error:" in err
    assert "Traceback" not in err


def test_status_prints_a_snapshot(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    fake.warnings = 2
    assert run(channel, "status") == 0
    out = capsys.readouterr().out
    assert "node 1 on virtual" in out and ": IDLE" in out
    assert "warnings  NVM_DEFAULTS" in out
    assert "faults    none" in out
    assert "battery   12.00 V" in out
    assert "pose      x 0.0000 m" in out


def test_status_without_robot_is_one_error_line(
    channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(channel, "status", "--timeout", "0.2") == 1
    err = capsys.readouterr().err
    assert err.startswith("error: no heartbeat from node 1")
    assert err.count("\n") == 1
    assert "Traceback" not in err


def test_debug_shows_the_traceback(channel: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["-i", "virtual", "-c", channel, "--debug", "status", "--timeout", "0.1"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err
    assert "NoResponse" in err
    assert "error: no heartbeat" in err


def test_missing_socketcan_interface_is_one_error_line(capsys: pytest.CaptureFixture[str]) -> None:
    """Whatever this kernel has, a channel that is not there gives one line naming it."""
    assert main(["-c", "ddrvnone0", "status"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "ddrvnone0" in err
    assert "Traceback" not in err


def _open_fails(monkeypatch: pytest.MonkeyPatch, number: int, present: list[str]) -> None:
    """python-can's socketcan bus raising ``OSError(number)``; ``present`` CAN interfaces."""
    import os

    def bus(**_kwargs: object) -> can.BusABC:
        raise OSError(number, os.strerror(number))

    monkeypatch.setattr(can, "Bus", bus)
    monkeypatch.setattr("ddrive.commands.can_interfaces", lambda: present)


@pytest.mark.parametrize("present", [[], ["vcan0"]])
def test_kernel_without_socketcan_points_to_vcan_run_not_make_vcan(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], present: list[str]
) -> None:
    import errno

    _open_fails(monkeypatch, errno.EAFNOSUPPORT, present)
    assert main(["-c", "vcan0", "status"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: this kernel has no SocketCAN")
    assert "tools/vcan-run" in err and "`make vcan` cannot" in err


@pytest.mark.parametrize(
    ("channel", "present", "expect"),
    [
        ("vcan0", [], "this machine has no CAN interface at all: bring it up with `make vcan`"),
        ("vcan1", ["vcan0"], "the CAN interfaces here are vcan0: bring it up with `sudo ip link"),
        ("nosuchcan", ["vcan0"], "the CAN interfaces here are vcan0: is -c nosuchcan a typo?"),
        ("nosuchcan", [], "no CAN interface at all: is -c nosuchcan a typo?"),
    ],
)
def test_missing_channel_tells_a_typo_from_a_missing_vcan(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    channel: str,
    present: list[str],
    expect: str,
) -> None:
    import errno

    _open_fails(monkeypatch, errno.ENODEV, present)
    assert main(["-c", channel, "status"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: no CAN interface {channel} ")
    assert expect in err
    assert ("make vcan" in err) == (channel == "vcan0")


def test_no_heartbeat_does_not_send_the_user_to_a_make_run_they_cannot_reach(
    channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(channel, "status", "--timeout", "0.1") == 1
    err = capsys.readouterr().err
    assert "is the robot (ddrive-sim, `make run`) up" not in err
    assert "same `tools/vcan-run` session" in err


def test_unknown_interface_type(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["-i", "nosuchbus", "status"]) == 1
    assert "error: CAN interface type 'nosuchbus'" in capsys.readouterr().err


def test_state_commands(fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(channel, "enable") == 0
    assert fake.state == ACTIVE
    assert run(channel, "disable") == 0
    assert fake.state == IDLE
    assert run(channel, "estop") == 0
    assert fake.state == ESTOPPED
    assert run(channel, "enable") == 1
    assert run(channel, "clear") == 0
    assert fake.state == IDLE
    captured = capsys.readouterr()
    assert captured.out.splitlines() == [
        "node 1: ACTIVE",
        "node 1: IDLE",
        "node 1: ESTOP",
        "node 1: IDLE",
    ]
    assert "clear it first (`ddrive clear`)" in captured.err


def test_drive_streams_stops_and_prints_pose(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    fake.state = ACTIVE
    assert run(channel, "drive", "0.2", "0", "--duration", "0.3") == 0
    frames = fake.wait_frames(CMD_VELOCITY, lambda f: bool(f) and not any(f[-1].data[:4]))
    commands = [struct.unpack("<hh", bytes(m.data[:4])) for m in frames]
    assert [c for c in commands if c != (0, 0)] == [(200, 0)] * 15
    assert commands[15:] and set(commands[15:]) == {(0, 0)}
    # 15 commands at the 20 ms period are the 0.3 s asked for (how long they took on the wall
    # clock is the machine's load, not the command's: no threshold on it)
    moving_s = frames[15].timestamp - frames[0].timestamp  # first command to the stop, as seen
    assert fake.x == pytest.approx(0.2 * moving_s, abs=0.02)
    out = capsys.readouterr().out
    assert out.startswith("final pose: x 0.0")


def test_drive_negative_speed(fake: FakeRobot, channel: str) -> None:
    fake.state = ACTIVE
    assert run(channel, "drive", "-0.2", "-1", "--duration", "0.1") == 0
    frames = fake.wait_frames(CMD_VELOCITY, lambda f: bool(f) and not any(f[-1].data[:4]))
    assert struct.unpack("<hh", bytes(frames[0].data[:4])) == (-200, -1000)


def test_drive_when_idle_says_enable(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(channel, "drive", "0.2", "0", "--duration", "0.3") == 1
    err = capsys.readouterr().err
    assert err == "error: node 1 is IDLE, not ACTIVE: run `ddrive enable` first\n"


def test_wheels(fake: FakeRobot, channel: str) -> None:
    fake.state = ACTIVE
    assert run(channel, "wheels", "4", "4", "--duration", "0.2") == 0
    assert fake.x > 0.01  # 4 rad/s x 0.05 m = 0.2 m/s


def test_param_get_set_list(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(channel, "param", "get", "wheel_radius") == 0
    assert run(channel, "param", "set", "wheel_radius", "0.051") == 0
    assert fake.params[1] == 51000
    assert run(channel, "param", "set", "timeout_action", "COAST") == 0
    assert fake.params[12] == 1
    assert run(channel, "param", "save") == 0
    out = capsys.readouterr().out.splitlines()
    assert out[:3] == [
        "wheel_radius = 0.05 m",
        "wheel_radius = 0.051 m",
        "timeout_action = COAST (1)",
    ]
    assert run(channel, "param", "list") == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(fake.params)
    assert lines[1].split() == ["1", "wheel_radius", "0.051", "m"]
    assert lines[15].split()[:3] == ["15", "firmware_version", "0.1.0"]


def test_param_errors_are_one_line(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(channel, "param", "set", "wheel_radius", "9") == 1
    err = capsys.readouterr().err
    assert err.startswith("error: wheel_radius = 9 m is out of range (0.005..0.5 m)")
    assert "it stays 0.05 m" in err
    assert run(channel, "param", "get", "wheel_diameter") == 1
    assert "unknown parameter 'wheel_diameter'" in capsys.readouterr().err
    assert run(channel, "param", "set", "speed_kp", "fast") == 1
    assert "not a number" in capsys.readouterr().err


def test_node_option_maps_ids(channel: str, capsys: pytest.CaptureFixture[str]) -> None:
    with FakeRobot(channel, node=3) as fake:
        assert run(channel, "-n", "3", "param", "get", "encoder_cpr") == 0
        assert fake.frames(0x08)[0].arbitration_id == 0x68
        # Global options may also follow the command.
        assert main(["param", "get", "encoder_cpr", "-i", "virtual", "-c", channel, "-n", "3"]) == 0
    assert capsys.readouterr().out == "encoder_cpr = 1920 counts/rev\n" * 2


def test_monitor_shows_every_message(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(channel, "monitor", "--duration", "0.3") == 0
    out = capsys.readouterr().out
    for name in ("HEARTBEAT", "ODOM_POSE", "ODOM_TWIST", "WHEEL_STATE", "POWER_STATE"):
        assert name in out
    assert "state=IDLE" in out


@pytest.mark.parametrize("suffix", [".log", ".blf", ".asc", ".csv"])
def test_record_then_plot(
    channel: str, tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / f"run{suffix}"
    png = tmp_path / "plot.png"
    with (
        FakeRobot(channel, truth=True) as fake,
        FakeRobot(channel, node=2),
        can.Bus(interface="virtual", channel=channel) as host,
    ):
        fake.state = ACTIVE
        fake.v, fake.w = 0.5, 1.0  # keep moving: the watchdog is off
        fake.params[11] = 0
        assert run(channel, "record", str(log), "--duration", "0.5") == 0
        host.send(can.Message(arbitration_id=0x7FF, data=b"\x00", is_extended_id=False))
    assert "recorded" in capsys.readouterr().out
    with can.LogReader(log) as reader:
        ids = {m.arbitration_id for m in reader}
    assert {0x21, 0x2A, 0x2B, 0x2C, 0x2D, 0x3F, 0x41} <= ids  # node 1 and node 2 frames
    rec = Recording(log, 1)
    assert set(rec.nodes) == {1, 2}
    xs = rec.get("ODOM_POSE", "x")[1]
    assert len(xs) > 10 and max(xs) > 0.05
    ts = rec.get("WHEEL_STATE", "left_speed")[0]
    assert ts[0] >= 0 and 0.3 < ts[-1] < 2.0  # seconds from the first frame
    assert run(channel, "plot", str(log), "-o", str(png)) == 0
    assert "with SIM_TRUTH" in capsys.readouterr().out
    from PIL import Image

    with Image.open(png) as image:
        assert image.format == "PNG"
        assert image.size[0] == 800


def test_plot_of_other_node_names_the_nodes_found(
    channel: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "n2.log"
    with FakeRobot(channel, node=2):
        assert run(channel, "record", str(log), "--duration", "0.2") == 0
    assert run(channel, "plot", str(log), "-o", str(tmp_path / "x.png")) == 1
    err = capsys.readouterr().err
    assert "error: no frames of node 1" in err and "node 2: use -n" in err
    assert run(channel, "-n", "2", "plot", str(log), "-o", str(tmp_path / "x.png")) == 0


def test_plot_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", str(tmp_path / "none.blf"), "-o", str(tmp_path / "x.png")]) == 2
    assert "error: argument FILE: no recording" in capsys.readouterr().err


def test_square_closes_and_compares_with_truth(
    channel: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    result = tmp_path / "square.json"
    # Truth in another frame: rotated 1 rad, shifted; the comparison must not care.
    with FakeRobot(channel, truth=True, truth_offset=(5.0, -2.0, 1.0)) as fake:
        fake.state = ACTIVE
        argv = ["square", "0.1", "--speed", "0.3", "--turn-speed", "3", "--json", str(result)]
        assert run(channel, *argv) == 0
        extent = fake.extent
    out = capsys.readouterr().out
    assert "closing error (ODOM_POSE)" in out and "odometry vs SIM_TRUTH" in out
    # A counter-clockwise square of 0.1 m from the origin, heading +x.
    assert extent == pytest.approx((0.0, 0.1, 0.0, 0.1), abs=0.006)
    numbers = json.loads(result.read_text())
    assert numbers["odom_closing_mm"] < 3.0
    assert numbers["odom_closing_deg"] < 0.3
    assert numbers["truth_closing_mm"] < 3.0
    assert numbers["odom_vs_truth_mm"] < 0.5  # quantization of both poses only
    assert numbers["odom_vs_truth_deg"] < 0.02


def test_square_without_truth_says_so(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    fake.state = ACTIVE
    assert run(channel, "square", "0.05", "--speed", "0.3", "--turn-speed", "3") == 0
    assert "no SIM_TRUTH" in capsys.readouterr().out


def test_record_ends_cleanly_on_sigterm(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    log = tmp_path / "term.blf"
    argv = [sys.executable, "-m", "ddrive", "-i", "virtual", "-c", "term", "record", str(log)]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while not log.exists():  # from here on, SIGTERM ends the recording cleanly
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "recorded 0 frames" in out
    with can.LogReader(log) as reader:  # a BLF closed properly reads back
        assert list(reader) == []


def test_square_stops_when_odometry_stops(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    import threading

    from fakebot import CMD_GOTO

    fake.state = ACTIVE

    def silence_once_driving() -> None:  # the event, not a guessed time
        fake.wait_frames(CMD_GOTO, bool)
        fake.silent = True

    silencer = threading.Thread(target=silence_once_driving)
    silencer.start()
    assert run(channel, "square", "1.0", "--speed", "0.1") == 1
    silencer.join()
    assert "no ODOM_POSE from node 1 for 1 s" in capsys.readouterr().err
    frames = fake.wait_frames(CMD_VELOCITY, lambda f: bool(f) and not any(f[-1].data[:4]))
    assert not any(frames[-1].data[:4])  # it stopped the robot on the way out


GARBAGE = bytes(range(256)) * 3 + b"\n(1.0) vcan0 zz#\n,,,\n"


@pytest.mark.parametrize("suffix", [".blf", ".log", ".asc", ".csv"])
@pytest.mark.parametrize("content", [b"", GARBAGE], ids=["empty", "garbage"])
def test_plot_of_an_empty_or_garbage_file_is_one_error_line_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str, content: bytes
) -> None:
    log = tmp_path / f"bad{suffix}"
    log.write_bytes(content)
    assert main(["plot", str(log), "-o", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and str(log) in lines[0], err
    assert not (tmp_path / "x.png").exists()


class _ClosedPipe:
    """A stdout whose reader has gone: every write and flush raises EPIPE."""

    def write(self, _text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


def test_status_into_a_closed_pipe_exits_quietly(
    fake: FakeRobot,
    channel: str,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr("sys.stdout", _ClosedPipe())
    assert run(channel, "status") == 141  # 128 + SIGPIPE, as a shell reports `yes | head`
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("unbuffered", ["", "1"], ids=["buffered", "unbuffered"])
def test_output_into_a_closed_pipe_is_silent(tmp_path: Path, unbuffered: str) -> None:
    """A real pipe whose read end is closed before ddrive writes (``ddrive ... | head -0``)."""
    import os
    import subprocess
    import sys

    from ddrive.dbc import Protocol

    protocol = Protocol.load()
    data = protocol.message("ODOM_POSE").encode({"x": 0.1, "y": 0.2, "theta": 0.3})
    frame_id = protocol.frame_id("ODOM_POSE", 1)
    log = tmp_path / "one.log"
    log.write_text(f"(1.000000) vcan0 {frame_id:03X}#{data.hex().upper()}\n")
    env = dict(os.environ, PYTHONUNBUFFERED=unbuffered)
    proc = subprocess.Popen(
        [sys.executable, "-m", "ddrive", "plot", str(log), "-o", str(tmp_path / "x.png")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    assert proc.stdout is not None
    proc.stdout.close()  # no reader left: the first write gets EPIPE
    _, err = proc.communicate(timeout=300)
    assert err == b""
    assert proc.returncode == 141
    assert (tmp_path / "x.png").stat().st_size > 0  # the work was done; only the words were lost


def test_status_waits_for_a_late_sim_truth(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIM_TRUTH comes after the period's odometry frames (40 ms after ODOM_POSE here):
    status must not print before it has had the chance."""
    import threading

    from fakebot import ODOM_POSE, SIM_TRUTH, pose_bytes

    fake.params[13] = 100  # odom_period: 100 ms
    stop = threading.Event()

    def late_truth() -> None:
        with can.Bus(interface="virtual", channel=channel) as bus:
            while not stop.is_set():
                msg = bus.recv(0.05)
                if msg is not None and msg.arbitration_id == (1 << 5) | ODOM_POSE:
                    stop.wait(0.04)
                    frame = (1 << 5) | SIM_TRUTH
                    bus.send(
                        can.Message(
                            arbitration_id=frame,
                            data=pose_bytes(1.5, -2.5, 0.25),
                            is_extended_id=False,
                        )
                    )

    sender = threading.Thread(target=late_truth, name="late SIM_TRUTH")
    sender.start()
    try:
        for _ in range(3):
            assert run(channel, "status") == 0
            assert "truth     x 1.5000 m  y -2.5000 m" in capsys.readouterr().out
    finally:
        stop.set()
        sender.join(5)


def test_status_without_sim_truth_has_no_truth_line(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(channel, "status") == 0
    out = capsys.readouterr().out
    assert "pose      x" in out and "\n  truth " not in out


# ---------------------------------------------------------------- round 3 (issue 23)


class _SlowHost:
    """A clock for a host too slow for its rate: every reading of it costs 30 ms."""

    def __init__(self) -> None:
        from ddrive.clock import Clock

        self.inner = Clock()
        self.t = 0.0

    def now(self) -> float:
        self.t += 0.03
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(0.0, seconds)

    def sleep_until(self, t: float) -> None:
        self.sleep(t - self.now())

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)


def test_drive_never_commands_motion_longer_than_asked(fake: FakeRobot, channel: str) -> None:
    """Defect 1: `drive 0.1 0 -d 1 --rate 100000` drove 29.5 s. On a host too slow for
    its rate, the stream ends at the duration, with fewer frames (simulated clock)."""
    from ddrive import Robot

    fake.state = ACTIVE
    clock = _SlowHost()
    with can.Bus(interface="virtual", channel=channel) as bus:
        sent: list[tuple[float, bytes]] = []
        send = bus.send

        def timed(msg: can.Message, timeout: float | None = None) -> None:
            if msg.arbitration_id & 0x1F == CMD_VELOCITY:
                sent.append((clock.t, bytes(msg.data[:4])))
            send(msg, timeout)

        bus.send = timed  # type: ignore[method-assign]
        with Robot(bus, clock=clock) as robot:  # type: ignore[arg-type]
            robot.wait_heartbeat()
            t0 = clock.t
            robot.drive(0.1, 0.0, duration=1.0, rate_hz=100.0)
    moving = [t for t, data in sent if any(data)]
    assert moving and max(moving) - t0 <= 1.0 + 0.06  # one late period at most
    assert not any(sent[-1][1])  # and the stop after it


@pytest.mark.parametrize(
    "argv",
    [
        ["drive", "0.1", "0", "-d", "1", "--rate", "100000"],
        ["drive", "0.1", "0", "-d", "1e9"],
        ["drive", "20", "0", "-d", "1"],  # beyond the DBC's CMD_VELOCITY.linear
        ["wheels", "1", "1", "-d", "inf"],
        ["goto", "1", "0.5", "1e9"],
        ["goto", "0", "0", "-inf"],  # not `-i nf`
        ["goto", "40", "0"],
        ["square", "0.3", "--speed", "99"],
        ["square", "0.3", "--laps", "1e6"],
        ["umbmark", "1e9"],
        ["monitor", "-d", "-1"],
        ["status", "--timeout", "1e99"],
    ],
)
def test_out_of_range_numbers_exit_2_with_one_line_and_send_nothing(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    fake.state = ACTIVE
    assert run(channel, *argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err, err
    assert "out of range" in err or "not a finite number" in err, err
    assert fake.received == []


def test_help_states_every_numeric_range() -> None:
    from ddrive.cli import build_parser
    from ddrive.commands._args import Number

    todo = [build_parser()]
    numbers = 0
    while todo:
        parser = todo.pop()
        for action in parser._actions:
            if isinstance(action, __import__("argparse")._SubParsersAction):
                todo.extend(action.choices.values())
            elif isinstance(action.type, Number):
                numbers += 1
                assert action.help and "range " in action.help, action.dest
    assert numbers > 20


def test_square_that_never_moves_is_not_a_success(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Defect 2: with goals REACHED at once (e2e_mode CHECK on the firmware of the day),
    square said "closing error 0.0 mm", exit 0."""
    fake.state, fake.lazy_goals = ACTIVE, True
    assert run(channel, "square", "0.3") == 1
    err = capsys.readouterr().err
    assert "did not drive it" in err and "travelled 0.000 m of the 1.200 m" in err


def test_path_that_never_moves_is_not_a_success(
    fake: FakeRobot, channel: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = tmp_path / "p.csv"
    rows.write_text("x,y\n0.2,0\n0.2,0.2\n0,0\n")
    fake.state, fake.lazy_goals = ACTIVE, True
    assert run(channel, "path", str(rows)) == 1
    assert "did not drive it" in capsys.readouterr().err


def test_goto_reached_far_from_the_goal_is_not_a_success(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    fake.state, fake.lazy_goals = ACTIVE, True
    assert run(channel, "goto", "0.3", "0") == 1
    assert "300.0 mm from the goal" in capsys.readouterr().err


def test_calibrate_refuses_a_robot_that_is_not_still(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Defect 4: back-to-back calibrations measured a robot still coasting (R -24.6 %)."""
    from fakebot import SET_STATE

    fake.telemetry = {
        "power": (0.0, 0.0, 12.0),
        "pose": (0.0, 0.0, 0.0),
        "twist": (0.0, 0.1),
        "wheels": (-0.2, 0.2, 0.0, 0.0),  # below the firmware's 0.3 rad/s, not at rest
    }
    assert run(channel, "calibrate") == 1
    err = capsys.readouterr().err
    assert "is not still" in err and "nothing was sent" in err
    assert fake.frames(SET_STATE) == []


def test_goto_heading_is_in_degrees(fake: FakeRobot, channel: str) -> None:
    """Defect 5: `goto 1 0.5 90` (the README's) took 90 as radians."""
    from fakebot import CMD_GOTO

    fake.state, fake.lazy_goals = ACTIVE, True
    run(channel, "goto", "0", "0", "90")
    frames = fake.frames(CMD_GOTO)
    assert frames and struct.unpack("<hhh", bytes(frames[0].data[:6]))[2] == 15708


@pytest.mark.parametrize(
    ("content", "says"),
    [
        ("1;0\n", "line 1: '1;0' is not x,y[,theta] (comma-separated)"),
        ("x,y,theta\n1,0,10\n2,0,200\n", "line 3: 200 is out of range: give -180..180 deg"),
        ("0,0,nan\n", "line 1: nan is not a finite number"),
        ("1e9,0\n", "line 1: 1e9 is out of range"),
        ("", "no x,y[,theta] rows"),
        (b"\x00\x01\x02", "a binary file"),
        (b"\xff\xfe1,2\n", "not a text file"),
    ],
)
def test_bad_path_files_exit_2_naming_the_line_and_send_nothing(
    fake: FakeRobot,
    channel: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    content: str | bytes,
    says: str,
) -> None:
    rows = tmp_path / "p.csv"
    if isinstance(content, bytes):
        rows.write_bytes(content)
    else:
        rows.write_text(content)
    fake.state = ACTIVE
    assert run(channel, "path", str(rows)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err
    assert fake.received == []


def test_path_headings_are_degrees(fake: FakeRobot, channel: str, tmp_path: Path) -> None:
    from fakebot import CMD_GOTO

    rows = tmp_path / "p.csv"
    rows.write_text("0.1,0,-90\n")
    fake.state, fake.lazy_goals = ACTIVE, True
    run(channel, "path", str(rows))
    frames = fake.frames(CMD_GOTO)
    assert frames and struct.unpack("<hhh", bytes(frames[0].data[:6]))[2] == -15708


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM", "SIGHUP"])
@pytest.mark.parametrize(
    "argv", [["square", "1", "--speed", "0.05"], ["goto", "3", "0"], ["umbmark", "1"]]
)
def test_every_end_signal_stops_the_robot_and_restores_the_limits(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str], sig: str, argv: list[str]
) -> None:
    """Defect 7: SIGTERM or SIGHUP left square's and umbmark's speed limits in force, and
    goto's goal ACTIVE. Each signal a terminal sends gets Ctrl-C's clean-up."""
    import os
    import signal
    import threading

    from fakebot import CMD_GOTO

    fake.state, fake.truth = ACTIVE, True
    before = dict(fake.params)
    signum = getattr(signal, sig)

    def interrupt_once_driving() -> None:  # the event, not a guessed time
        fake.wait_frames(CMD_GOTO, lambda f: len(f) >= 3)
        os.kill(os.getpid(), signum)

    killer = threading.Thread(target=interrupt_once_driving)
    killer.start()
    try:
        assert run(channel, *argv) == 128 + signum
    finally:
        killer.join()
    assert f"interrupted ({sig})" in capsys.readouterr().err
    frames = fake.wait_frames(CMD_VELOCITY, bool)
    assert not any(frames[-1].data[:4])  # the last motion command: stop
    assert fake.wait_frames(CMD_GOTO, bool)[-1].timestamp < frames[-1].timestamp
    assert fake.goals == []  # the stop dropped the goal
    assert fake.params == before  # the square's temporary limits are gone


def test_lockstep_against_a_free_running_simulator_says_so_at_once(
    fake: FakeRobot, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Defect 17: `--lockstep status` waited 10 s with heartbeats on the bus."""
    assert run(channel, "--lockstep", "status") == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "runs without --lockstep, so drop --lockstep" in err


def test_no_heartbeat_hints_at_a_lockstep_simulator(
    channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(channel, "status", "--timeout", "0.1") == 1
    assert "then add --lockstep" in capsys.readouterr().err


def test_progress_never_shows_minus_zero_nor_a_total_it_does_not_have(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Defect 16: goto showed `-0.00/0.00 m`, record without a duration `0.00/1.00 s`."""
    from ddrive.commands import progress

    with progress("goto", 0.5, unit="m") as update:
        update(-0.001)
    with progress("recording", None) as update:
        update(2.0)
    err = capsys.readouterr().err
    assert "-0.00" not in err and "0.00/0.50 m" in err
    assert "2.00 s" in err and "/1.00" not in err


def test_umbmark_lines_say_1_run() -> None:
    from ddrive.umbmark import EndError, UmbmarkResult

    result = UmbmarkResult(1.0, 0.2, (EndError(0.01, 0.0),), (EndError(0.0, 0.01),))
    assert "(1 run)" in "\n".join(result.lines())


def test_the_generated_cli_reference_is_up_to_date() -> None:
    """docs/cli.md is generated from the argparse definitions: one fact, one place."""
    from ddrive.commands._reference import render

    page = Path(__file__).resolve().parents[2] / "docs" / "cli.md"
    assert page.read_text() == render(), (
        "docs/cli.md is stale: run `.venv/bin/python -m ddrive.commands._reference "
        "--write docs/cli.md`"
    )
    for name in SUBCOMMANDS:
        assert f"## `ddrive {name}" in page.read_text()


def test_a_node_held_by_another_command_is_one_line_exit_2(
    monkeypatch: pytest.MonkeyPatch, channel: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Defect 9: the Robot's node lock (the API's) refuses a second command on the same
    channel and node; the CLI says so in one line, exit 2."""
    from ddrive.errors import NodeBusy

    def held(*_args: object, **_kwargs: object) -> object:
        raise NodeBusy(f"node 1 on {channel} is in use by pid 4242 (`ddrive goto`)")

    monkeypatch.setattr("ddrive.robot.Robot.__init__", held)
    assert run(channel, "status") == 2
    err = capsys.readouterr().err
    assert err == f"error: node 1 on {channel} is in use by pid 4242 (`ddrive goto`)\n"
