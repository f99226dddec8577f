"""pytest plugin (entry point ``pytest11``): test host code against a lockstepped simulator.

    def test_drive(ddrive_lockstep):
        robot, clock = ddrive_lockstep.robot, ddrive_lockstep.clock
        robot.enable()
        robot.drive(0.2, 0.0, duration=1.0)     # one simulated second, as fast as it runs
        assert robot.pose.x > 0.15

The fixture starts ``ddrive-sim --lockstep`` (docs/lockstep.md) on the CAN channel, opens
a python-can bus, and yields a ``Robot`` on a ``SimClock``; at teardown it closes both,
stops the simulator with SIGTERM and fails the test if it did not exit cleanly.

Options (or environment variables): ``--ddrive-sim PATH`` (``DDRIVE_SIM``, default
``build/rel/ddrive-sim``), ``--ddrive-channel IF`` (``DDRIVE_CHANNEL``, default ``vcan0``),
``--ddrive-interface NAME`` (``DDRIVE_INTERFACE``, default ``socketcan``; ``socketcand``
starts the simulator with ``--socketcand 0`` and needs no vcan). Fixtures to
override: ``ddrive_sim_args`` (extra simulator arguments; default ``--truth``),
``ddrive_node`` (the node id, default 1: the simulator runs with ``--node``) and
``ddrive_robot_file`` (a robot file for ``--robot``, default none). Where the kernel has no
SocketCAN (``AF_CAN`` errno 97) the fixture skips the test, saying so and how to run it
(``tools/vcan-run``), or to use ``--ddrive-interface socketcand``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    import can

    from .clock import SimClock
    from .robot import Robot

#: Seconds of wall time the simulator gets to exit after SIGTERM.
STOP_TIMEOUT_S = 10.0


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("ddrive", "ddrive lockstep simulator")
    group.addoption(
        "--ddrive-sim",
        default=None,
        metavar="PATH",
        help="ddrive-sim to start (env DDRIVE_SIM; default build/rel/ddrive-sim)",
    )
    group.addoption(
        "--ddrive-channel",
        default=None,
        metavar="IF",
        help="CAN channel (env DDRIVE_CHANNEL; default vcan0)",
    )
    group.addoption(
        "--ddrive-interface",
        default=None,
        metavar="NAME",
        help="python-can interface (env DDRIVE_INTERFACE; default socketcan)",
    )


def _setting(config: pytest.Config, option: str, env: str, default: str) -> str:
    value = config.getoption(option)
    return str(value) if value else os.environ.get(env, default)


@dataclass
class Lockstep:
    """What ``ddrive_lockstep`` yields."""

    robot: Robot
    clock: SimClock
    bus: can.BusABC
    sim: subprocess.Popen[str]


@pytest.fixture
def ddrive_sim_args() -> list[str]:
    """Extra ``ddrive-sim`` arguments for ``ddrive_lockstep`` (override to change)."""
    return ["--truth"]


@pytest.fixture
def ddrive_node() -> int:
    """The node id of ``ddrive_lockstep``'s simulator and Robot (override to change)."""
    return 1


@pytest.fixture
def ddrive_robot_file() -> str | None:
    """A robot file for ``ddrive_lockstep``'s simulator (``--robot``; override to give one)."""
    return None


def _bus_or_skip(interface: str, channel: str) -> can.BusABC:
    """A python-can bus, or a skip that says why not where the kernel has no SocketCAN."""
    import errno

    import can

    try:
        return can.Bus(interface=interface, channel=channel)
    except (OSError, can.CanError) as exc:
        code = getattr(exc, "errno", None) or getattr(exc, "error_code", None)
        if code == errno.EAFNOSUPPORT or "97" in str(exc):
            pytest.skip(
                f"ddrive_lockstep: this kernel has no SocketCAN ({interface} {channel}: "
                f"{exc}); run the tests inside tools/vcan-run, or with --ddrive-interface "
                "socketcand"
            )
        pytest.fail(f"ddrive_lockstep: cannot open {interface} {channel}: {exc}")


@pytest.fixture
def ddrive_lockstep(
    request: pytest.FixtureRequest,
    ddrive_sim_args: list[str],
    ddrive_node: int,
    ddrive_robot_file: str | None,
) -> Iterator[Lockstep]:
    """A ``ddrive-sim --lockstep`` on the channel, a ``Robot`` (node ``ddrive_node``) and
    its ``SimClock``."""
    from .clock import SimClock
    from .robot import Robot
    from .transport import SOCKETCAND, open_bus, parse_socketcand

    config = request.config
    sim_path = _setting(config, "--ddrive-sim", "DDRIVE_SIM", "build/rel/ddrive-sim")
    channel = _setting(config, "--ddrive-channel", "DDRIVE_CHANNEL", "vcan0")
    interface = _setting(config, "--ddrive-interface", "DDRIVE_INTERFACE", "socketcan")
    if not Path(sim_path).exists():
        pytest.fail(
            f"ddrive_lockstep: no simulator at {sim_path}: build it (`make`) or give "
            "--ddrive-sim / DDRIVE_SIM"
        )
    # socketcand: the simulator is the server, so the bus opens once it listens
    served = interface == SOCKETCAND
    bus = None if served else _bus_or_skip(interface, channel)
    extra = ["--node", str(ddrive_node)] if ddrive_node != 1 else []
    if ddrive_robot_file is not None:
        extra += ["--robot", str(ddrive_robot_file)]
    if served:
        extra += ["--socketcand", "0"]
    with tempfile.TemporaryFile("w+") as err_file:
        sim = subprocess.Popen(
            [sim_path, "--lockstep", "--channel", channel, *extra, *ddrive_sim_args],
            stdout=subprocess.PIPE,
            stderr=err_file,
            text=True,
        )
        robot = None
        clock = None
        try:
            # its lockstep line says the socket is bound: no grant sent from now on is lost
            assert sim.stdout is not None
            ready = sim.stdout.readline()
            if served and ready.startswith(SOCKETCAND):
                host, port = parse_socketcand(ready)
                ready = sim.stdout.readline()
                bus = open_bus(interface, channel, host, port)
            if "waiting for SIM_STEP" not in ready or bus is None:
                sim.wait(STOP_TIMEOUT_S)
                err_file.seek(0)
                pytest.fail(f"ddrive-sim --lockstep did not start: {err_file.read().strip()}")
            clock = SimClock(bus, nodes=(ddrive_node,))
            robot = Robot(bus, node_id=ddrive_node, clock=clock)
            yield Lockstep(robot, clock, bus, sim)
        finally:
            if robot is not None:
                robot._close(suppress=True)
            if clock is not None:
                clock.close()
            if bus is not None:
                bus.shutdown()
            if sim.poll() is None:
                sim.send_signal(signal.SIGTERM)
            rc: int | None
            try:
                rc = sim.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                sim.kill()
                sim.wait()
                rc = None
            if sim.stdout:
                sim.stdout.close()
            err_file.seek(0)
            err = err_file.read().strip()
        if rc != 0:
            pytest.fail(f"ddrive-sim --lockstep did not exit cleanly (status {rc}): {err}")
