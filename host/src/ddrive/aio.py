"""``AsyncRobot``: the Robot for asyncio programs (as moteus offers).

Telemetry reaches the event loop through python-can's ``Notifier`` with ``loop=`` (on a
bus with a file descriptor, SocketCAN, it reads in the loop itself with ``add_reader``: no
thread); ``async for name, value in robot.telemetry()`` yields each decoded frame. The
requests (state changes, goals, parameters, drives) are the ``Robot``'s, each run in one
worker thread of the AsyncRobot, one at a time and in order, and awaited. Under lockstep
(``clock=SimClock(bus)``) that worker is the thread that sleeps on the clock, so the
rule of docs/lockstep.md holds; telemetry then comes as the clock reads it.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import functools
from collections.abc import AsyncIterator, Callable
from typing import Any, TypeVar

import can

from .clock import POLL_S, Clock
from .robot import Robot
from .telemetry import Telemetry

__all__ = ["AsyncRobot"]

T = TypeVar("T")

#: Robot methods an AsyncRobot offers as coroutines (same arguments, same results).
ASYNC_METHODS = (
    "enable", "disable", "estop", "clear_faults", "calibrate", "goto", "follow",
    "drive", "drive_wheels", "set_velocity", "set_wheels", "stop", "set_pose",
    "wait_heartbeat", "wait_for", "param_get", "param_set", "param_list", "param_save",
    "param_defaults", "configure", "configure_from_file",
)


class _LoopClock(Clock):
    """The wall clock, with the Robot's frames handed over in the event loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop

    def feed(self, bus: can.BusABC, listener: can.Listener) -> can.Notifier | None:
        return can.Notifier(bus, [listener], timeout=POLL_S, loop=self.loop)


class AsyncRobot:
    """A ``Robot`` for asyncio: create it inside a running event loop (``async with
    AsyncRobot(bus) as robot``). Its coroutines ``enable()``, ``goto(...)``,
    ``param_get(...)``, ... are the Robot's methods (``ASYNC_METHODS``), awaited; ``robot``
    is the Robot itself, for its latest telemetry (``pose``, ``state``, ...)."""

    def __init__(self, bus: can.BusABC, node_id: int = 1, **kwargs: Any) -> None:
        self.loop = asyncio.get_running_loop()
        clock = kwargs.pop("clock", None)
        #: The Robot (telemetry attributes, everything not offered as a coroutine).
        self.robot = Robot(
            bus, node_id, clock=clock if clock is not None else _LoopClock(self.loop), **kwargs
        )
        self._worker = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix=f"ddrive async node {node_id}"
        )
        self._queues: list[asyncio.Queue[tuple[str, Telemetry]]] = []
        self.robot.add_listener(self._on_frame)

    def _on_frame(self, name: str, value: Telemetry) -> None:
        """A decoded frame (any thread): to every ``telemetry()`` iterator, in the loop."""
        for queue in list(self._queues):
            if self.loop.is_closed():
                return
            self.loop.call_soon_threadsafe(queue.put_nowait, (name, value))

    async def call(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``fn(*args, **kwargs)`` in the worker thread, awaited."""
        return await self.loop.run_in_executor(self._worker, functools.partial(fn, *args, **kwargs))

    def __getattr__(self, name: str) -> Any:
        if name in ASYNC_METHODS:
            method = getattr(self.robot, name)

            async def call(*args: Any, **kwargs: Any) -> Any:
                return await self.call(method, *args, **kwargs)

            call.__name__ = name
            call.__doc__ = method.__doc__
            return call
        raise AttributeError(f"AsyncRobot has no attribute {name!r}")

    async def telemetry(self) -> AsyncIterator[tuple[str, Telemetry]]:
        """Every decoded frame of the node from now on, as ``(message name, value)``."""
        queue: asyncio.Queue[tuple[str, Telemetry]] = asyncio.Queue()
        self._queues.append(queue)
        try:
            while True:
                yield await queue.get()
        finally:
            self._queues.remove(queue)

    async def close(self) -> None:
        """Close the Robot (in the worker, after what is queued there), then the worker."""
        await self.call(self.robot.close)
        self._worker.shutdown(wait=True)

    async def __aenter__(self) -> AsyncRobot:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()
