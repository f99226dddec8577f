"""The ddrive subcommands, one module each, and what they share.

Importing this package (and each module's ``add_subparser``) loads nothing heavier than
argparse; ``open_bus``/``connect`` load python-can when a command runs.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from ..errors import BusError

if TYPE_CHECKING:
    import can

    from ..robot import Robot
    from ..telemetry import Pose


ProgressUpdate = Callable[..., None]


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text} is not > 0")
    return value


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} is negative")
    return value


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    return value


@contextmanager
def open_bus(args: argparse.Namespace) -> Iterator[can.BusABC]:
    """The bus named by ``-i/-c``, as python-can's own tools build it; shut down on exit."""
    import can

    try:
        bus = can.Bus(interface=args.interface, channel=args.channel)
    except can.CanInterfaceNotImplementedError as exc:
        raise BusError(
            f"CAN interface type {args.interface!r} is not available ({exc}): "
            "use -i socketcan (or -i virtual for tests)"
        ) from exc
    except (OSError, can.CanError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        if args.interface == "socketcan":
            raise BusError(f"no CAN interface {args.channel} ({reason}): run `make vcan`") from exc
        raise BusError(
            f"cannot open {args.interface} channel {args.channel} ({reason}): check -i/-c"
        ) from exc
    try:
        yield bus
    finally:
        bus.shutdown()


@contextmanager
def connect(args: argparse.Namespace) -> Iterator[Robot]:
    """A ``Robot`` for ``-n`` on the bus of ``-i/-c``; both closed on exit. With
    ``--lockstep`` the Robot runs on a ``SimClock`` of that node (docs/lockstep.md)."""
    from ..clock import Clock, SimClock
    from ..robot import Robot

    with open_bus(args) as bus:
        clock = SimClock(bus, nodes=(args.node,)) if args.lockstep else Clock()
        try:
            with Robot(bus, node_id=args.node, clock=clock) as robot:
                yield robot
        finally:
            if isinstance(clock, SimClock):
                clock.close()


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

    before = robot.twist

    def at_rest(r: Robot) -> bool:
        t = r.twist
        return (
            t is not None and t is not before and abs(t.linear) < 0.002 and abs(t.angular) < 0.005
        )

    try:
        robot.wait_for(at_rest, timeout, "the robot to stop")
    except NoResponse:
        return False
    return True


@contextmanager
def progress(description: str, total: float, unit: str = "s") -> Iterator[ProgressUpdate]:
    """A rich progress bar on stderr; yields ``update(done, description=None)``."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn(f"{{task.completed:.2f}}/{{task.total:.2f}} {unit}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=Console(stderr=True)) as bar:
        task = bar.add_task(description, total=total)

        def update(done: float, text: str | None = None) -> None:
            bar.update(task, completed=min(done, total), description=text or description)

        yield update
