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

import contextlib
import functools
import logging
import math
import os
import select
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TYPE_CHECKING, Final

import can

from .errors import BusError, DdriveError, NoResponse, OutOfRange

if TYPE_CHECKING:
    from .dbc import Protocol

__all__ = ["Clock", "SimClock", "held_signals"]

log = logging.getLogger(__name__)

#: The simulator's control period (the firmware's 1 kHz step), us.
STEP_US: Final = 1000
#: Most steps one ``SIM_STEP`` grants (its ``steps`` signal is 16 bits).
MAX_STEPS: Final = 65535
#: How often a command that feeds the watchdog repeats on the wall clock, Hz.
WALL_REPEAT_HZ: Final = 50.0
#: How often a notifier thread wakes to look for a failed bus, s (wall clock).
POLL_S: Final = 0.1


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

    def repeat_period(self, watchdog_s: float) -> float:  # noqa: ARG002
        """How often to repeat a command that must reach a watchdog of ``watchdog_s``.

        A sleep on the wall clock can come late on a loaded machine, and a loaded
        simulator that catches up on its schedule sees the gap between two repeats as a
        whole: 50 Hz, whatever the watchdog (the CLI's rate since the start).
        """
        return 1.0 / WALL_REPEAT_HZ

    def deadline(self, timeout: float) -> float:
        """The time ``timeout`` seconds from now."""
        if not math.isfinite(timeout):
            raise OutOfRange(f"timeout {timeout} s: give a finite number of seconds")
        return self.now() + timeout

    def received(self) -> Callable[[float], float]:
        """For a batch of frames just read: a function from python-can's bus timestamp
        to when the frame was received in this clock's time: now, read once for the
        batch (a kernel's receive stamps need not agree with ``time.time()``: inside a
        user-mode Linux guest they lag it by seconds)."""
        now = self.now()
        return lambda _bus_timestamp: now

    def expired(self, deadline: float) -> bool:
        """True once ``deadline`` has passed."""
        return self.now() >= deadline

    def wait(self, cond: threading.Condition, timeout: float, attempt: int = 0) -> None:  # noqa: ARG002
        """Wait on ``cond`` (held by the caller) for a notification, or ``timeout`` s.
        ``attempt`` counts the caller's earlier waits for the same thing (0 first)."""
        cond.wait(timeout)

    def feed(self, bus: can.BusABC, listener: can.Listener) -> can.Notifier | None:
        """Have every frame received on ``bus`` handed to ``listener``, as ``Robot`` needs.

        The wall clock starts a ``can.Notifier`` thread and returns it (its owner stops
        it); a ``SimClock`` hands frames over itself while it sleeps and returns ``None``.
        """
        import can

        return can.Notifier(bus, [listener], timeout=POLL_S)

    def unfeed(self, listener: can.Listener) -> None:
        """Stop handing frames to ``listener`` (the notifier ``feed`` returned is stopped
        by its owner)."""


class SimClock(Clock):
    """Simulated time of lockstepped simulators (``ddrive-sim --lockstep``) on ``bus``.

    ``nodes`` are the simulators' node ids: with one, ``SIM_STEP`` goes to that node; with
    several, one ``SIM_STEP`` to node 0 (id 0x01D) grants every lockstepped simulator on
    the bus, and a sleep ends when each listed node has answered. ``now()`` is the time of
    the slowest of them, in seconds; the first call learns it by granting one step.

    The clock reads ``bus`` itself, in the thread that sleeps: no notifier thread, so
    nothing depends on how threads are scheduled. Give ``Robot`` the clock with the
    Robot's own bus (``Robot(bus, clock=SimClock(bus))``): the clock hands every frame to
    the Robot, so when a sleep returns the Robot has seen all the telemetry of the grant.
    A plain python-can script that reads frames with ``recv`` gives the clock a bus of its
    own on the same channel (two sockets on one interface each see every frame).

    ``wake`` is a bus that passes only ``SIM_CLOCK`` (python-can ``can_filters``): the
    clock sleeps on it, so the simulator's frames wake nobody while a grant runs. On a
    SocketCAN bus the clock opens one itself (``close()`` it, or use ``with``); on any
    other bus, without ``wake``, it reads the bus.

    Interruptions: an exception raised while the clock waits (Ctrl-C, a signal handler's,
    a listener's) leaves it usable. It holds asynchronous signals while it reads and hands
    frames over (a signal raises before or after a batch, never within it), every
    listener gets every frame once even when another raises (the first exception is
    re-raised after), and no count links the two sockets: the next wait goes on from
    what has arrived. Every wait ends within ``reply_timeout`` of wall time.

    ``reply_timeout`` is the wall time to wait for a ``SIM_CLOCK`` before ``NoResponse``;
    ``wait_step`` is the simulated time the first ``wait()`` for a reply grants; each
    further wait for the same reply grants twice as much, up to ``max_wait_step``: a
    reply to a request (the next step) is seen after one short grant, and a reply that
    takes long (a heartbeat, a state change) after a few grants, at most about twice as
    late as it came.
    ``max_grant`` bounds one grant (a long sleep is several): the frames of a grant wait
    in the socket's receive buffer until the clock reads them, and a frame the buffer
    has no room for is lost, the SIM_CLOCK included. The clock asks for a buffer of
    ``RECEIVE_BUFFER_BYTES`` and, when the kernel gives less, shortens its grants to what
    fits (``BusError`` when not even ``MIN_GRANT_STEPS`` fit).
    """

    simulated = True

    def __init__(
        self,
        bus: can.BusABC,
        nodes: Iterable[int] = (1,),
        *,
        reply_timeout: float = 10.0,
        wait_step: float = 0.001,
        max_wait_step: float = 0.032,
        max_grant: float = 0.5,
        protocol: Protocol | None = None,
        wake: can.BusABC | None = None,
    ) -> None:
        from .dbc import Protocol, check_node, frame_id_for

        self.bus = bus
        self.nodes = tuple(check_node(n) for n in nodes)
        if not self.nodes:
            raise DdriveError("SimClock needs at least one simulator node id")
        for name, value in (("reply_timeout", reply_timeout), ("wait_step", wait_step),
                            ("max_wait_step", max_wait_step), ("max_grant", max_grant)):
            if not (math.isfinite(value) and value > 0):
                raise OutOfRange(f"SimClock {name} = {value}: give a finite number > 0")
        self.protocol = protocol if protocol is not None else Protocol.load()
        self.reply_timeout = reply_timeout
        self.wait_step = wait_step
        self.max_wait_step = max(wait_step, max_wait_step)
        self.max_steps = max(1, min(MAX_STEPS, round(max_grant * 1e6) // STEP_US))
        self._fd = _fileno(bus)
        if self._fd is not None:
            self.max_steps = _fit_receive_buffer(self._fd, self.max_steps)
        #: SIM_STEP frames sent, and steps granted in all.
        self.grants = 0
        self.steps = 0
        clock_id = self.protocol.message("SIM_CLOCK").frame_id
        self._ids = {frame_id_for(clock_id, n): n for n in self.nodes}
        self._own_wake = wake is None
        self._wake = wake if wake is not None else _open_wake_bus(bus, list(self._ids))
        self._wake_fd = None if self._wake is None else _fileno(self._wake)
        self._batch = _Batch.get() if self._fd is not None and _is_socketcan(bus) else None
        self._step_node = self.nodes[0] if len(self.nodes) == 1 else 0
        # SIM_CLOCK times per node seen on the bus (the frames before them have been
        # read) and on the wake bus (they are on their way); the slowest node's, _known
        # and _wake_known, are read without a lock (in a guest kernel every lock
        # operation is a system call); only the thread that sleeps writes them
        self._times: dict[int, int] = {}
        self._known: int | None = None
        self._wake_times: dict[int, int] = {}
        self._wake_known: int | None = None
        #: Frames read from the bus and not yet handed to every listener.
        self._pending: list[can.Message] = []
        self._seq = 0
        self._listeners: list[Callable[[can.Message], None]] = []
        self._step_msgs: dict[tuple[int, int], can.Message] = {}

    # ------------------------------------------------------------------ feed
    def feed(self, bus: can.BusABC, listener: can.Listener) -> None:
        """Hand every frame read from ``bus`` (which must be this clock's) to ``listener``,
        in order, before the ``SIM_CLOCK`` that ends a sleep."""
        if bus is not self.bus:
            raise DdriveError(
                "a Robot and its SimClock must share one bus: Robot(bus, clock=SimClock(bus))"
            )
        self._listeners.append(listener)

    def unfeed(self, listener: can.Listener) -> None:
        if listener in self._listeners:
            self._listeners.remove(listener)

    def __call__(self, msg: can.Message) -> None:
        """A received frame: taken if it is a ``SIM_CLOCK``, then to the listeners."""
        with held_signals():
            self._take((msg,))
            self._deliver()

    def _take(self, msgs: Sequence[can.Message]) -> None:
        """Frames read from the bus, in arrival order: the ``SIM_CLOCK`` among them
        counted at once, every frame queued for the listeners."""
        self._pending.extend(msgs)
        self._note(msgs, self._times, wake=False)

    def _note(self, msgs: Iterable[can.Message], times: dict[int, int], wake: bool) -> None:
        """The SIM_CLOCK times among ``msgs`` into ``times`` (per node: the latest)."""
        changed = False
        for msg in msgs:
            node = self._ids.get(msg.arbitration_id)
            if node is None or msg.is_extended_id or msg.is_error_frame:
                continue
            try:
                frame = self.protocol.decode(msg)
            except Exception:
                continue
            if frame is None:
                continue
            t = int(frame.signals["time_us"])
            if t > times.get(node, -1):
                times[node] = t
                changed = True
        if changed and len(times) == len(self.nodes):
            if wake:
                self._wake_known = min(times.values())
            else:
                self._known = min(times.values())

    def _deliver(self) -> None:
        """Hand the pending frames to every listener (a batch to those that take one,
        ``on_messages_received``). Each listener gets each frame once; the first
        exception a listener raises is raised after all of them have had the frames."""
        while self._pending:
            batch, self._pending = self._pending, []
            first: BaseException | None = None
            for listener in list(self._listeners):
                try:
                    on_batch = getattr(listener, "on_messages_received", None)
                    if on_batch is not None:
                        on_batch(batch)
                    else:
                        for msg in batch:
                            listener(msg)
                except BaseException as exc:
                    if first is None:
                        first = exc
            if first is not None:
                raise first

    # ------------------------------------------------------------------ time
    def now_us(self) -> int:
        """Simulated time, us (of the slowest node)."""
        known = self._known
        if known is None:
            self._grant(1)  # nothing heard yet: one step makes every node say its time
            known = self._await(None, "SIM_CLOCK for the first SIM_STEP")
        return known

    def now(self) -> float:
        return self.now_us() * 1e-6

    def received(self) -> Callable[[float], float]:
        """For a batch of frames just read: the simulated time at which the host received
        them, the end of the grant that brought them (the SIM_CLOCK read with them)."""
        known = self._known
        t = 0.0 if known is None else known * 1e-6
        return lambda _bus_timestamp: t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.sleep_until(self.now() + seconds)

    def deadline(self, timeout: float) -> float:
        """The time ``timeout`` from now, in whole microseconds like ``now()``, so that
        ``deadline - now()`` is exactly 0 when it comes."""
        if not math.isfinite(timeout):
            raise OutOfRange(f"timeout {timeout} s: give a finite number of seconds")
        return (self.now_us() + round(timeout * 1e6)) * 1e-6

    def sleep_until(self, t: float) -> None:
        """Grant the steps up to ``t`` (rounded up to a whole step) and wait for them."""
        if not math.isfinite(t):
            raise OutOfRange(f"cannot sleep until {t} s of simulated time")
        target = round(t * 1e6)
        now = self.now_us()
        while now < target:
            steps = min(self.max_steps, -(-(target - now) // STEP_US))
            goal = now + steps * STEP_US
            self._grant(steps)
            now = self._await(goal, f"SIM_CLOCK {goal} us")

    def repeat_period(self, watchdog_s: float) -> float:
        """Half of ``watchdog_s``, in whole steps (one grant at most when the watchdog is
        off, 0): a sleep in simulated time is exact, so the repeats reach the firmware
        exactly that far apart, whatever the machine does."""
        half = round(watchdog_s * 1e6) // (2 * STEP_US)
        return (min(half, self.max_steps) if half > 0 else self.max_steps) * STEP_US * 1e-6

    def wait(self, cond: threading.Condition, timeout: float, attempt: int = 0) -> None:
        """Release ``cond``, let ``wait_step`` x 2^attempt of simulated time pass (at most
        ``max_wait_step`` and ``timeout``, at least one step so that time moves), take it
        back."""
        step = min(self.wait_step * 2.0 ** min(attempt, 30), self.max_wait_step, timeout)
        cond.release()
        try:
            self.sleep_until(self.now() + max(step, STEP_US * 1e-6))
        finally:
            cond.acquire()

    # ------------------------------------------------------------------ protocol
    def _grant(self, steps: int) -> None:
        import can

        self._seq = (self._seq + 1) & 0xFF
        key = (steps, self._seq)
        msg = self._step_msgs.get(key)
        if msg is None:  # a loop grants the same few sizes: encode each once
            if len(self._step_msgs) > 4096:
                self._step_msgs.clear()
            msg = self._step_msgs[key] = self.protocol.encode(
                "SIM_STEP", self._step_node, {"steps": steps, "seq": self._seq}
            )
        # held: an exception from a signal handler inside python-can's send (which takes
        # the logging module's lock) would leave that lock taken, for every thread
        with held_signals():
            try:
                self.bus.send(msg)
            except (can.CanError, OSError, ValueError) as exc:
                raise BusError(f"cannot send SIM_STEP on {self.bus.channel_info}: {exc}") from exc
            self.grants += 1
            self.steps += steps

    def _await(self, goal: int | None, what: str) -> int:
        """Read until the bus has brought a SIM_CLOCK (at or after ``goal`` us, any one
        for ``None``), within ``reply_timeout`` of wall time.

        With a wake bus the clock blocks on it until the SIM_CLOCK is on its way, then
        reads the bus, where the grant's frames wait. Blocking consumes nothing (a
        select on the socket where there is one): an interruption there loses no frame.
        """
        import can

        deadline = time.monotonic() + self.reply_timeout
        while True:
            with held_signals():
                self._deliver()  # frames an interrupted wait left behind
            known = self._known
            if known is not None and (goal is None or known >= goal):
                return known
            remaining = deadline - time.monotonic()  # each pass: a busy bus times out too
            if remaining <= 0:
                raise NoResponse(self._silent(what))
            wake = self._wake
            coming = self._wake_known is not None and (goal is None or self._wake_known >= goal)
            try:
                if wake is not None and not coming:
                    first = _block(wake, self._wake_fd, remaining)
                    with held_signals():
                        self._note(_drain(wake, None, first), self._wake_times, wake=True)
                        self._read_bus(None)
                        self._deliver()
                else:
                    first = _block(self.bus, self._fd, remaining)
                    with held_signals():
                        self._read_bus(first)
                        self._deliver()
            except (can.CanError, OSError, ValueError) as exc:
                raise BusError(f"receiving from {self.bus.channel_info} failed: {exc}") from exc

    def _read_bus(self, first: can.Message | None) -> None:
        """Take what the bus holds now (``first``: a frame a blocking read brought)."""
        if self._batch is not None and self._fd is not None:
            self._take(_frames(self._batch.read(self._fd), self.bus))
        else:
            self._take(_drain(self.bus, None, first))

    def _silent(self, what: str) -> str:
        return (
            f"no {what} from node(s) {', '.join(map(str, self.nodes))} within "
            f"{self.reply_timeout:g} s of wall time: is ddrive-sim running with --lockstep "
            "on this bus, with this node id?"
        )

    def close(self) -> None:
        """Close the wake bus the clock opened (the bus is its owner's)."""
        wake, self._wake = self._wake, None
        if wake is not None and self._own_wake:
            wake.shutdown()

    def __enter__(self) -> SimClock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SimClock(nodes={self.nodes}, bus={self.bus.channel_info!r})"


#: Receive buffer a SimClock asks for on a bus with a socket, bytes.
RECEIVE_BUFFER_BYTES: Final = 4 << 20
#: What one received frame takes of a socket's receive buffer, bytes (the kernel counts
#: the whole socket buffer, about 1 KiB for a CAN frame).
FRAME_BYTES: Final = 1024
#: Most frames one control step of the simulator sends (every telemetry message of the
#: DBC at 1 kHz, SIM_TRUTH included, and a reply): the room a granted step needs.
FRAMES_PER_STEP: Final = 8
#: The shortest grant a SimClock accepts to fit its receive buffer, steps (one 50 Hz tick).
MIN_GRANT_STEPS: Final = 20

#: Signals a SimClock holds while it reads and hands frames over (the asynchronous ones).
_HELD: Final = frozenset(
    getattr(signal, name)
    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGALRM", "SIGVTALRM", "SIGPROF",
                 "SIGUSR1", "SIGUSR2", "SIGCHLD", "SIGQUIT", "SIGWINCH")
    if hasattr(signal, name)
)


@contextlib.contextmanager
def held_signals() -> Iterator[None]:
    """Hold the asynchronous signals (SIGINT, SIGALRM, ...) in the main thread for a
    block: a signal that comes meanwhile is handled (its handler runs, and may raise)
    right after it. Elsewhere (signals are handled in the main thread only) a no-op."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "pthread_sigmask"
    ):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _fileno(bus: can.BusABC) -> int | None:
    """The bus's file descriptor (python-can ``BusABC.fileno``), or ``None``."""
    try:
        fd = bus.fileno()
    except (NotImplementedError, AttributeError, OSError, ValueError):
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None


def _is_socketcan(bus: can.BusABC) -> bool:
    from can.interfaces.socketcan import SocketcanBus

    return isinstance(bus, SocketcanBus)


def _fit_receive_buffer(fd: int, max_steps: int) -> int:
    """Ask for ``RECEIVE_BUFFER_BYTES`` of receive buffer on ``fd`` (SO_RCVBUFFORCE for
    root, else SO_RCVBUF, which the kernel caps at net.core.rmem_max), read back what it
    gave, and return the most steps a grant may run so that its frames fit."""
    import socket

    sock = socket.socket(fileno=os.dup(fd))
    try:
        force = getattr(socket, "SO_RCVBUFFORCE", 33)
        for option in (force, socket.SO_RCVBUF):
            try:
                sock.setsockopt(socket.SOL_SOCKET, option, RECEIVE_BUFFER_BYTES)
                break
            except OSError:
                continue
        got = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    finally:
        sock.close()
    fits = got // FRAME_BYTES // FRAMES_PER_STEP
    if fits < MIN_GRANT_STEPS:
        raise BusError(
            f"the bus's receive buffer holds {got} bytes, room for {fits} simulated steps of "
            f"frames: a SimClock needs {MIN_GRANT_STEPS} at least; raise net.core.rmem_max "
            f"(sysctl -w net.core.rmem_max={RECEIVE_BUFFER_BYTES}) or run as root"
        )
    if fits < max_steps:
        log.warning(
            "receive buffer of %d bytes: SimClock grants shortened to %d steps", got, fits
        )
    return min(max_steps, fits)


def _open_wake_bus(bus: can.BusABC, clock_ids: list[int]) -> can.BusABC | None:
    """A python-can bus on a SocketCAN bus's channel that passes only ``clock_ids`` (the
    kernel filters them), or ``None`` for any other bus: the clock then reads the bus."""
    import can

    channel = getattr(bus, "channel", None)
    if not _is_socketcan(bus) or not isinstance(channel, str):
        return None
    try:
        return can.Bus(
            interface="socketcan",
            channel=channel,
            can_filters=[{"can_id": cid, "can_mask": 0x7FF, "extended": False}
                         for cid in clock_ids],
        )
    except (can.CanError, OSError):
        return None


def _block(bus: can.BusABC, fd: int | None, timeout: float) -> can.Message | None:
    """Wait up to ``timeout`` s for ``bus`` to have a frame. With a file descriptor it is
    a select, which reads nothing; without, ``recv``, whose frame is returned."""
    if fd is not None:
        select.select([fd], [], [], max(0.0, timeout))
        return None
    return bus.recv(timeout=max(0.0, timeout))


#: Most frames one pass reads from a bus without a socket (a busy bus: then the deadline).
_DRAIN_MAX: Final = 4096


def _drain(bus: can.BusABC, fd: int | None, first: can.Message | None) -> list[can.Message]:  # noqa: ARG001
    """``first`` and what ``bus`` holds now (python-can ``recv(0)``), at most
    ``_DRAIN_MAX`` frames."""
    out = [] if first is None else [first]
    while len(out) < _DRAIN_MAX:
        msg = bus.recv(timeout=0.0)
        if msg is None:
            break
        out.append(msg)
    return out


class _Batch:
    """``recvmmsg(2)`` through ctypes: every frame queued in a socket in one system call
    per ``size`` frames, where python-can (and ``socket.recv``) spend one a frame: in a
    guest kernel each costs tens of microseconds. ``None`` where libc has no recvmmsg."""

    FRAME: Final = 16  # struct can_frame

    def __init__(self, size: int = 256) -> None:
        import ctypes

        self.size = size

        class _Iovec(ctypes.Structure):
            _fields_ = [("base", ctypes.c_void_p), ("len", ctypes.c_size_t)]

        class _Msghdr(ctypes.Structure):
            _fields_ = [
                ("name", ctypes.c_void_p),
                ("namelen", ctypes.c_uint32),
                ("iov", ctypes.POINTER(_Iovec)),
                ("iovlen", ctypes.c_size_t),
                ("control", ctypes.c_void_p),
                ("controllen", ctypes.c_size_t),
                ("flags", ctypes.c_int),
            ]

        class _Mmsghdr(ctypes.Structure):
            _fields_ = [("hdr", _Msghdr), ("len", ctypes.c_uint)]

        libc = ctypes.CDLL(None, use_errno=True)
        self._recvmmsg = libc.recvmmsg
        self._recvmmsg.argtypes = [
            ctypes.c_int,
            ctypes.POINTER(_Mmsghdr),
            ctypes.c_uint,
            ctypes.c_int,
            ctypes.c_void_p,
        ]
        self._recvmmsg.restype = ctypes.c_int
        self._buf = ctypes.create_string_buffer(size * self.FRAME)
        self._iov = (_Iovec * size)()
        self._msgs = (_Mmsghdr * size)()
        base = ctypes.addressof(self._buf)
        for i in range(size):
            self._iov[i].base = base + i * self.FRAME
            self._iov[i].len = self.FRAME
            self._msgs[i].hdr.iov = ctypes.pointer(self._iov[i])
            self._msgs[i].hdr.iovlen = 1
        self._get_errno = ctypes.get_errno

    def read(self, fd: int) -> list[bytes]:
        """The raw frames queued in ``fd`` now, oldest first (none: empty)."""
        import errno
        import socket

        out: list[bytes] = []
        while True:
            n = self._recvmmsg(fd, self._msgs, self.size, socket.MSG_DONTWAIT, None)
            if n < 0:
                err = self._get_errno()
                if err in (errno.EAGAIN, errno.EWOULDBLOCK):
                    return out
                raise OSError(err, os.strerror(err))
            raw = self._buf.raw
            out.extend(
                raw[i * self.FRAME : (i + 1) * self.FRAME]
                for i in range(n)
                if self._msgs[i].len == self.FRAME
            )
            if n < self.size:
                return out

    @staticmethod
    @functools.cache
    def get() -> _Batch | None:
        try:
            return _Batch()
        except (OSError, AttributeError):
            return None


def _frames(raws: list[bytes], bus: can.BusABC) -> list[can.Message]:
    """Raw ``struct can_frame``s (Linux ABI) as python-can builds them: classic data
    frames only, receive time from the wall clock once for the batch."""
    import socket
    import struct

    import can

    out: list[can.Message] = []
    stamp = time.time()
    channel = getattr(bus, "channel", None)
    for raw in raws:
        if len(raw) != 16:
            continue
        can_id, dlc = struct.unpack_from("=IB", raw)
        if can_id & (socket.CAN_EFF_FLAG | socket.CAN_RTR_FLAG | socket.CAN_ERR_FLAG):
            continue
        out.append(
            can.Message(
                timestamp=stamp,
                arbitration_id=can_id & socket.CAN_SFF_MASK,
                is_extended_id=False,
                dlc=dlc,
                data=raw[8 : 8 + min(dlc, 8)],
                channel=channel,
                is_rx=True,
            )
        )
    return out
