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
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from .lockstep import STOP_TIMEOUT_S, Lockstep  # noqa: F401  (what the fixture yields)

if TYPE_CHECKING:
    import can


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
    from .lockstep import SimStartError, lockstep_sim
    from .transport import SOCKETCAND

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
    bus = None if interface == SOCKETCAND else _bus_or_skip(interface, channel)
    extra = [] if ddrive_robot_file is None else ["--robot", str(ddrive_robot_file)]
    args = [*extra, *ddrive_sim_args]
    try:
        with lockstep_sim(sim_path, args, node=ddrive_node, channel=channel, bus=bus) as ls:
            yield ls
    except SimStartError as exc:
        pytest.fail(str(exc))
    if ls.returncode != 0:
        pytest.fail(
            f"ddrive-sim --lockstep did not exit cleanly (status {ls.returncode}): {ls.stderr}"
        )
