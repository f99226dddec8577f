"""Start ``ddrive-sim --lockstep`` and connect a ``Robot`` on a ``SimClock`` to it.

One place for what the pytest fixture ``ddrive_lockstep`` (``ddrive.pytest_plugin``) and a
campaign's host-script runs (``ddrive.campaign.hostscript``) both do: start the simulator,
wait for its lockstep line (and, served over socketcand, its ``socketcand HOST:PORT`` line,
then open the bus there), and at the end close the Robot, the clock and the bus and stop
the simulator with SIGTERM (SIGKILL after ``STOP_TIMEOUT_S``).
"""

from __future__ import annotations

import signal
import subprocess
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import DdriveError

if TYPE_CHECKING:
    import can

    from .clock import SimClock
    from .robot import Robot

#: Seconds of wall time the simulator gets to exit after SIGTERM.
STOP_TIMEOUT_S = 10.0


class SimStartError(DdriveError):
    """The simulator exited or said something else before its lockstep line."""


@dataclass
class Lockstep:
    """A started simulator and what talks to it; ``returncode`` and ``stderr`` are set
    once it has stopped (``returncode`` None: it ignored SIGTERM and was killed)."""

    robot: Robot
    clock: SimClock
    bus: can.BusABC
    sim: subprocess.Popen[str]
    returncode: int | None = None
    stderr: str = ""


@contextmanager
def lockstep_sim(
    sim_path: str | Path,
    args: Sequence[str],
    *,
    node: int = 1,
    channel: str = "vcan0",
    bus: can.BusABC | None = None,
) -> Iterator[Lockstep]:
    """``ddrive-sim --lockstep --channel CHANNEL [--node N] ARGS`` and a Robot on it.

    With ``bus`` None the simulator serves its bus over socketcand on an ephemeral loopback
    port (``--socketcand 0``) and the bus is opened there; otherwise ``bus`` is the bus
    (e.g. vcan0) the simulator opens too; either way it is shut down at the end. Raises
    ``SimStartError`` if the simulator does not start.
    """
    from .clock import SimClock
    from .robot import Robot
    from .transport import SOCKETCAND, open_bus, parse_socketcand

    served = bus is None
    argv = [str(sim_path), "--lockstep", "--channel", channel]
    if node != 1:
        argv += ["--node", str(node)]
    if served:
        argv += ["--socketcand", "0"]
    argv += [str(a) for a in args]
    with tempfile.TemporaryFile("w+") as err_file:
        sim = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=err_file, text=True)
        robot = None
        clock = None
        ls: Lockstep | None = None
        try:
            # its lockstep line says the socket is bound: no grant sent from now on is lost
            assert sim.stdout is not None
            ready = sim.stdout.readline()
            if served and ready.startswith(SOCKETCAND):
                host, port = parse_socketcand(ready)
                ready = sim.stdout.readline()
                bus = open_bus(SOCKETCAND, channel, host, port)
            if "waiting for SIM_STEP" not in ready or bus is None:
                with suppress(subprocess.TimeoutExpired):
                    sim.wait(STOP_TIMEOUT_S)
                err_file.seek(0)
                raise SimStartError(
                    f"ddrive-sim --lockstep did not start: {err_file.read().strip()}"
                )
            clock = SimClock(bus, nodes=(node,))
            robot = Robot(bus, node_id=node, clock=clock)
            ls = Lockstep(robot, clock, bus, sim)
            yield ls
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
            if ls is not None:
                ls.returncode, ls.stderr = rc, err_file.read().strip()


__all__ = ["STOP_TIMEOUT_S", "Lockstep", "SimStartError", "lockstep_sim"]
