"""Clocks: the wall clock, and ``SimClock``, the simulated time of ``ddrive-sim --lockstep``.

Every sleep, period and timeout of ``Robot``, ``run_square`` and the CLI goes through one
of these, so the same host code runs in real time or in simulated time. Both have the
same interface: ``now()`` (monotonic seconds), ``sleep(seconds)``, ``sleep_until(t)``,
``deadline(timeout)``, ``expired(deadline)`` and ``wait(cond, timeout)``.

With a ``SimClock``, simulated time passes only while the clock sleeps: ``sleep(dt)``
sends one ``SIM_STEP`` granting ``dt`` of control periods and returns when the simulator
answers with the ``SIM_CLOCK`` that ends the grant, after the telemetry of its last step.
The grant protocol is described in docs/lockstep.md.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Final

from .errors import DdriveError, NoResponse

if TYPE_CHECKING:
    import can

    from .dbc import Protocol

__all__ = ["Clock", "SimClock"]

#: The simulator's control period (the firmware's 1 kHz step), us.
STEP_US: Final = 1000
#: Most steps one ``SIM_STEP`` grants (its ``steps`` signal is 16 bits).
MAX_STEPS: Final = 65535


class Clock:
    """The wall clock (``time.monotonic``), with the interface ``SimClock`` shares."""

    #: True for a clock whose time passes only while it sleeps.
    simulated: bool = False

    def now(self) -> float:
        """Monotonic time, seconds."""
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass (none if <= 0)."""
        if seconds > 0:
            time.sleep(seconds)

    def sleep_until(self, t: float) -> None:
        """Let time pass until ``now() >= t``."""
        self.sleep(t - self.now())

    def deadline(self, timeout: float) -> float:
        """The time ``timeout`` seconds from now."""
        return self.now() + timeout

    def expired(self, deadline: float) -> bool:
        """True once ``deadline`` has passed."""
        return self.now() >= deadline

    def wait(self, cond: threading.Condition, timeout: float) -> None:
        """Wait on ``cond`` (held by the caller) for a notification, or ``timeout`` s."""
        cond.wait(timeout)

    def attach(self, notifier: can.Notifier) -> None:
        """Called by ``Robot`` with the notifier that reads its bus (nothing to do here)."""


class SimClock(Clock):
    """Simulated time of lockstepped simulators (``ddrive-sim --lockstep``) on ``bus``.

    ``nodes`` are the simulators' node ids: with one, ``SIM_STEP`` goes to that node; with
    several, one ``SIM_STEP`` to node 0 (id 0x01D) grants every lockstepped simulator on
    the bus, and a sleep ends when each listed node has answered. ``now()`` is the time of
    the slowest of them, in seconds; the first call learns it by granting one step.

    Give ``Robot`` the clock with the Robot's own bus (``Robot(bus, clock=SimClock(bus))``):
    the Robot's notifier then feeds the clock, right after the Robot has taken each frame,
    so when a sleep returns the Robot has seen all the telemetry of the grant. Used alone
    (a plain python-can script), the clock reads ``bus`` itself while it sleeps; give it a
    bus of its own on the channel, and the script's bus sees every frame as usual.

    ``reply_timeout`` is the wall time to wait for a ``SIM_CLOCK`` before ``NoResponse``;
    ``wait_step`` is the simulated time granted at a time while ``wait()`` waits for a
    reply (its granularity: a reply is seen at most that long after it was sent).
    """

    simulated = True

    def __init__(
        self,
        bus: can.BusABC,
        nodes: Iterable[int] = (1,),
        *,
        reply_timeout: float = 10.0,
        wait_step: float = 0.005,
        protocol: Protocol | None = None,
    ) -> None:
        from .dbc import Protocol, check_node, frame_id_for

        self.bus = bus
        self.nodes = tuple(check_node(n) for n in nodes)
        if not self.nodes:
            raise DdriveError("SimClock needs at least one simulator node id")
        self.protocol = protocol if protocol is not None else Protocol.load()
        self.reply_timeout = reply_timeout
        self.wait_step = wait_step
        #: SIM_STEP frames sent, and steps granted in all.
        self.grants = 0
        self.steps = 0
        clock_id = self.protocol.message("SIM_CLOCK").frame_id
        self._ids = {frame_id_for(clock_id, n): n for n in self.nodes}
        self._step_node = self.nodes[0] if len(self.nodes) == 1 else 0
        self._cond = threading.Condition()
        self._times: dict[int, int] = {}
        self._seq = 0
        self._attached = False

    # ------------------------------------------------------------------ feed
    def attach(self, notifier: can.Notifier) -> None:
        """Be fed by ``notifier`` (a ``Robot``'s) instead of reading the bus."""
        notifier.add_listener(self)
        self._attached = True

    def __call__(self, msg: can.Message) -> None:
        """A received frame (a ``can.Notifier`` listener): takes the ``SIM_CLOCK`` ones."""
        node = self._ids.get(msg.arbitration_id)
        if node is None or msg.is_extended_id or msg.is_error_frame:
            return
        frame = self.protocol.decode(msg)
        if frame is None:
            return
        with self._cond:
            self._times[node] = max(self._times.get(node, 0), int(frame.signals["time_us"]))
            self._cond.notify_all()

    # ------------------------------------------------------------------ time
    def now_us(self) -> int:
        """Simulated time, us (of the slowest node)."""
        with self._cond:
            known = self._known_us()
        if known is None:
            self._grant(1)  # nothing heard yet: one step makes every node say its time
            known = self._await(self._known_us, "the first SIM_CLOCK")
        return known

    def now(self) -> float:
        return self.now_us() * 1e-6

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.sleep_until(self.now() + seconds)

    def sleep_until(self, t: float) -> None:
        """Grant the steps up to ``t`` (rounded up to a whole step) and wait for them."""
        if not math.isfinite(t):
            raise DdriveError(f"cannot sleep until {t} s of simulated time")
        target = round(t * 1e6)
        now = self.now_us()
        while now < target:
            steps = min(MAX_STEPS, -(-(target - now) // STEP_US))
            goal = now + steps * STEP_US
            self._grant(steps)
            now = self._await(lambda goal=goal: self._reached(goal), f"SIM_CLOCK {goal} us")

    def wait(self, cond: threading.Condition, timeout: float) -> None:
        """Release ``cond``, let up to ``wait_step`` of simulated time pass, take it back."""
        cond.release()
        try:
            self.sleep(min(timeout, self.wait_step))
        finally:
            cond.acquire()

    # ------------------------------------------------------------------ protocol
    def _known_us(self) -> int | None:
        if len(self._times) < len(self.nodes):
            return None
        return min(self._times.values())

    def _reached(self, goal: int) -> int | None:
        known = self._known_us()
        return known if known is not None and known >= goal else None

    def _grant(self, steps: int) -> None:
        import can

        self._seq = (self._seq + 1) & 0xFF
        msg = self.protocol.encode(
            "SIM_STEP", self._step_node, {"steps": steps, "seq": self._seq}
        )
        try:
            self.bus.send(msg)
        except (can.CanError, OSError) as exc:
            raise NoResponse(f"cannot send SIM_STEP on {self.bus.channel_info}: {exc}") from exc
        self.grants += 1
        self.steps += steps

    def _await(self, ready: Callable[[], int | None], what: str) -> int:
        """Wait (wall clock, ``reply_timeout``) until ``ready()`` gives a time."""
        deadline = time.monotonic() + self.reply_timeout
        while True:
            with self._cond:
                value = ready()
                if value is not None:
                    return int(value)
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise NoResponse(
                        f"no {what} from node(s) {', '.join(map(str, self.nodes))} within "
                        f"{self.reply_timeout:g} s of wall time: is ddrive-sim running with "
                        "--lockstep on this bus, with this node id?"
                    )
                if self._attached:
                    self._cond.wait(remaining)
                    continue
            msg = self.bus.recv(timeout=remaining)  # alone: read the bus ourselves
            if msg is not None:
                self(msg)

    def __repr__(self) -> str:
        return f"SimClock(nodes={self.nodes}, bus={self.bus.channel_info!r})"
