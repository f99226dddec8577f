"""The ddrive subcommands, one module each, and what they share.

Each module's ``add_subparser(subparsers)`` adds its command with ``_args.add_command``,
which takes the command's texts from the docstring of the function that runs it; ``_args``
also has the argparse types and the options several commands have. This module has what
running them shares: the bus, the robot, the progress bar.

Importing this package (and each module's ``add_subparser``) loads nothing heavier than
argparse; ``open_bus``/``connect`` load python-can when a command runs.
"""

from __future__ import annotations

import argparse
import errno
import math
import re
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from ..errors import BusError
from ..transport import SOCKETCAND, bus_kwargs, probe, quiet_socketcand_client

if TYPE_CHECKING:
    import can

    from ..robot import Robot
    from ..telemetry import Pose


ProgressUpdate = Callable[..., None]


@contextmanager
def open_bus(args: argparse.Namespace) -> Iterator[can.BusABC]:
    """The bus named by ``-i/-c`` (and ``--host/--port`` for socketcand), as python-can's
    own tools build it; shut down on exit."""
    import can

    kwargs = bus_kwargs(args.interface, args.channel, args.host, args.port)
    if args.interface == SOCKETCAND:
        quiet_socketcand_client()
        probe(kwargs["host"], kwargs["port"])
    try:
        bus = can.Bus(**kwargs)
    except can.CanInterfaceNotImplementedError as exc:
        raise BusError(
            f"CAN interface type {args.interface!r} is not available ({exc}): "
            "use -i socketcan (or -i virtual for tests)"
        ) from exc
    except (OSError, can.CanError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        if args.interface == "socketcan":
            raise BusError(socketcan_hint(args.channel, exc)) from exc
        raise BusError(
            f"cannot open {args.interface} channel {args.channel} ({reason}): check -i/-c"
        ) from exc
    try:
        yield bus
    finally:
        bus.shutdown()


#: Where Linux lists network interfaces; a CAN one has type ARPHRD_CAN (280).
SYSFS_NET = "/sys/class/net"
ARPHRD_CAN = 280

#: What runs the robot and ddrive together on a kernel without SocketCAN.
IN_A_GUEST = "tools/vcan-run -- bash -c 'build/rel/ddrive-sim & ddrive status --timeout 5'"


def can_interfaces() -> list[str]:
    """The CAN interfaces (vcan0, can0, ...) this kernel has, sorted; [] if none or unknown."""
    from pathlib import Path

    found = []
    try:
        entries = list(Path(SYSFS_NET).iterdir())
    except OSError:
        return []
    for entry in entries:
        try:
            if int((entry / "type").read_text().strip()) == ARPHRD_CAN:
                found.append(entry.name)
        except (OSError, ValueError):
            continue
    return sorted(found)


def _errno_of(exc: BaseException) -> int | None:
    """The errno of ``exc`` or of an OSError it was raised from (python-can wraps some)."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, OSError) and seen.errno is not None:
            return seen.errno
        number = getattr(seen, "error_code", None)
        if isinstance(number, int):
            return number
        seen = seen.__cause__ or seen.__context__
    return None


def socketcan_hint(channel: str, exc: BaseException) -> str:
    """One line saying why SocketCAN ``channel`` would not open, and what does work here.

    No AF_CAN at all (EAFNOSUPPORT): this kernel has no SocketCAN, and `make vcan` cannot
    help; only a tools/vcan-run guest can. No such interface (ENODEV): a missing vcan if
    the name is one (`make vcan`), else most likely a typo (the CAN interfaces there are
    named).
    """
    reason = getattr(exc, "strerror", None) or str(exc)
    number = _errno_of(exc)
    if number == errno.EAFNOSUPPORT:
        return (
            f"this kernel has no SocketCAN ({reason}), so there is no {channel} here and "
            f"`make vcan` cannot make one: run the robot and ddrive together inside a guest "
            f"with vcan0, e.g. `{IN_A_GUEST}`"
        )
    if number == errno.ENODEV:
        present = can_interfaces()
        here = (
            f"the CAN interfaces here are {', '.join(present)}"
            if present
            else "this machine has no CAN interface at all"
        )
        if re.fullmatch(r"vcan\d+", channel):
            make = (
                "`make vcan`"
                if channel == "vcan0"
                else f"`sudo ip link add dev {channel} type vcan && sudo ip link set up {channel}`"
            )
            return f"no CAN interface {channel} ({reason}); {here}: bring it up with {make}"
        return f"no CAN interface {channel} ({reason}); {here}: is -c {channel} a typo?"
    return f"cannot open CAN interface {channel} ({reason}): check -c"


#: Seconds a command waits for a response (a heartbeat, a PARAM_RESPONSE): generous, so
#: that a loaded host is not taken for a robot that has gone away.
RESPONSE_TIMEOUT_S = 5.0

#: Wall seconds ``--lockstep`` listens for a heartbeat of a simulator that is not in
#: lockstep (one in lockstep sends nothing until granted, docs/lockstep.md).
FREE_RUNNING_S = 0.25


@contextmanager
def connect(args: argparse.Namespace) -> Iterator[Robot]:
    """A ``Robot`` for ``-n`` on the bus of ``-i/-c``; both closed on exit. With
    ``--lockstep`` the Robot runs on a ``SimClock`` of that node (docs/lockstep.md), once
    no heartbeat says the simulator runs without it."""
    from ..clock import Clock, SimClock
    from ..errors import NoResponse
    from ..robot import Robot

    with open_bus(args) as bus:
        if args.lockstep:
            refuse_free_running(bus, args.node)
        clock = SimClock(bus, nodes=(args.node,)) if args.lockstep else Clock()
        wall0 = time.perf_counter()
        try:
            # a command leaves the robot in the state it put it in (`ddrive enable`)
            with Robot(
                bus, node_id=args.node, clock=clock, response_timeout=RESPONSE_TIMEOUT_S,
                disable_on_close=False,
            ) as robot:
                try:
                    yield robot
                except NoResponse as exc:
                    if args.lockstep or robot.heartbeat is not None:
                        raise
                    raise NoResponse(
                        f"{exc} (a simulator started with --lockstep sends nothing until it "
                        "is granted time: then add --lockstep)"
                    ) from exc
        finally:
            if isinstance(clock, SimClock):
                clock.close()
        if isinstance(clock, SimClock) and clock.steps:
            summary = lockstep_summary(clock.steps, time.perf_counter() - wall0, clock.grants)
            print(summary, file=sys.stderr)


def refuse_free_running(bus: can.BusABC, node: int) -> None:
    """``NoResponse`` at once if node ``node`` sends heartbeats ungranted: its simulator
    is not in lockstep (instead of waiting for a SIM_CLOCK that never comes)."""
    from ..dbc import Protocol
    from ..errors import NoResponse

    heartbeat = Protocol.load().frame_id("HEARTBEAT", node)
    deadline = time.monotonic() + FREE_RUNNING_S
    while (left := deadline - time.monotonic()) > 0:
        msg = bus.recv(timeout=left)
        if msg is not None and msg.arbitration_id == heartbeat and not msg.is_extended_id:
            raise NoResponse(
                f"node {node} sends heartbeats without being granted time: its simulator "
                "runs without --lockstep, so drop --lockstep (or start ddrive-sim with it)"
            )


def lockstep_summary(steps: int, wall_s: float, grants: int) -> str:
    """The line a ``--lockstep`` command ends with on stderr: how fast simulated time ran
    (the command's own work, from opening the bus; Python's start-up is not in it)."""
    from ..clock import STEP_US

    sim_s = steps * STEP_US * 1e-6
    return (
        f"lockstep: {sim_s:.3f} s of simulated time in {wall_s:.3f} s of wall time "
        f"({sim_s / wall_s:.1f} x real time, {grants} grants)"
    )


def format_pose(pose: Pose | None) -> str:
    """``x 0.1234 m  y -0.0012 m  theta 0.7854 rad (45.00 deg)``, or ``-``."""
    if pose is None:
        return "-"
    return (
        f"x {pose.x:.4f} m  y {pose.y:.4f} m  "
        f"theta {pose.theta:.4f} rad ({math.degrees(pose.theta):.2f} deg)"
    )


def settle(robot: Robot, timeout: float = 2.0) -> bool:
    """Wait until a fresh ``ODOM_TWIST`` says the robot is at rest; ``False`` on timeout."""
    from ..errors import NoResponse
    from ..square import REST_M_S, REST_RAD_S

    before = robot.twist

    def at_rest(r: Robot) -> bool:
        t = r.twist
        return (
            t is not None
            and t is not before
            and abs(t.linear) < REST_M_S
            and abs(t.angular) < REST_RAD_S
        )

    try:
        robot.wait_for(at_rest, timeout, "the robot to stop")
    except NoResponse:
        return False
    return True


@contextmanager
def progress(
    description: str, total: float | None, unit: str = "s"
) -> Iterator[ProgressUpdate]:
    """A rich progress bar on stderr; yields ``update(done, description=None)``. Without a
    ``total`` (a run until Ctrl-C) it shows what is done, with no bar to fill."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    amount = (
        f"{{task.completed:.2f}} {unit}"
        if total is None
        else f"{{task.completed:.2f}}/{{task.total:.2f}} {unit}"
    )
    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn(amount))
    with Progress(*columns, TimeElapsedColumn(), console=Console(stderr=True)) as bar:
        task = bar.add_task(description, total=total)

        def update(done: float, text: str | None = None) -> None:
            shown = max(0.0, done if total is None else min(done, total))
            bar.update(task, completed=shown + 0.0, description=text or description)

        yield update
