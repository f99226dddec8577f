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

import functools
import math
import os
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from typing import TYPE_CHECKING, Any, Final

from .errors import BusError, DdriveError, NoResponse

if TYPE_CHECKING:
    import can

    from .dbc import Protocol

__all__ = ["Clock", "SimClock"]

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
        return self.now() + timeout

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
    On a SocketCAN bus the clock sleeps on a socket of its own that passes only SIM_CLOCK
    (``close()`` it, or use ``with``); the simulator's frames wait in the bus's socket.

    ``reply_timeout`` is the wall time to wait for a ``SIM_CLOCK`` before ``NoResponse``;
    ``wait_step`` is the simulated time the first ``wait()`` for a reply grants; each
    further wait for the same reply grants twice as much, up to ``max_wait_step``: a
    reply to a request (the next step) is seen after one short grant, and a reply that
    takes long (a heartbeat, a state change) after a few grants, at most about twice as
    late as it came.
    ``max_grant`` bounds one grant (a long sleep is several): the frames of a grant wait
    in the socket's receive buffer until the clock reads them, and a frame the buffer
    has no room for is lost, the SIM_CLOCK included. The clock asks for a large buffer.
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
    ) -> None:
        from .dbc import Protocol, check_node, frame_id_for

        self.bus = bus
        self.nodes = tuple(check_node(n) for n in nodes)
        if not self.nodes:
            raise DdriveError("SimClock needs at least one simulator node id")
        self.protocol = protocol if protocol is not None else Protocol.load()
        self.reply_timeout = reply_timeout
        self.wait_step = wait_step
        self.max_wait_step = max(wait_step, max_wait_step)
        self.max_steps = max(1, min(MAX_STEPS, round(max_grant * 1e6) // STEP_US))
        _grow_receive_buffer(bus)
        #: SIM_STEP frames sent, and steps granted in all.
        self.grants = 0
        self.steps = 0
        clock_id = self.protocol.message("SIM_CLOCK").frame_id
        self._ids = {frame_id_for(clock_id, n): n for n in self.nodes}
        self._wake = _open_wake_socket(bus, list(self._ids))
        self._clocks_woken = 0  # SIM_CLOCKs the wake socket has seen
        self._clocks_read = 0  # ... and the bus
        self._step_node = self.nodes[0] if len(self.nodes) == 1 else 0
        # SIM_CLOCK times per node, written by the thread that sleeps under _lock; the
        # slowest, _known, is read without it (one attribute: in a guest kernel every
        # lock operation is a system call)
        self._lock = threading.Lock()
        self._times: dict[int, int] = {}
        self._known: int | None = None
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
        """A received frame: to the listeners, then taken if it is a ``SIM_CLOCK``."""
        self._take((msg,))

    def _take(self, msgs: Sequence[can.Message]) -> None:
        """Frames in arrival order: to the listeners (a batch to those that take one,
        ``on_messages_received``), then the ``SIM_CLOCK`` among them."""
        for listener in self._listeners:
            batch = getattr(listener, "on_messages_received", None)
            if batch is not None:
                batch(msgs)
            else:
                for msg in msgs:
                    listener(msg)
        times: list[tuple[int, int]] = []
        for msg in msgs:
            node = self._ids.get(msg.arbitration_id)
            if node is None or msg.is_extended_id or msg.is_error_frame:
                continue
            self._clocks_read += 1
            frame = self.protocol.decode(msg)
            if frame is not None:
                times.append((node, int(frame.signals["time_us"])))
        if times:
            with self._lock:
                for node, t in times:
                    self._times[node] = max(self._times.get(node, 0), t)
                if len(self._times) == len(self.nodes):
                    self._known = min(self._times.values())

    # ------------------------------------------------------------------ time
    def now_us(self) -> int:
        """Simulated time, us (of the slowest node)."""
        known = self._known
        if known is None:
            self._grant(1)  # nothing heard yet: one step makes every node say its time
            known = self._await(self._known_us, "SIM_CLOCK for the first SIM_STEP")
        return known

    def now(self) -> float:
        return self.now_us() * 1e-6

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.sleep_until(self.now() + seconds)

    def deadline(self, timeout: float) -> float:
        """The time ``timeout`` from now, in whole microseconds like ``now()``, so that
        ``deadline - now()`` is exactly 0 when it comes."""
        return (self.now_us() + round(timeout * 1e6)) * 1e-6

    def sleep_until(self, t: float) -> None:
        """Grant the steps up to ``t`` (rounded up to a whole step) and wait for them."""
        if not math.isfinite(t):
            raise DdriveError(f"cannot sleep until {t} s of simulated time")
        target = round(t * 1e6)
        now = self.now_us()
        while now < target:
            steps = min(self.max_steps, -(-(target - now) // STEP_US))
            goal = now + steps * STEP_US
            self._grant(steps)
            now = self._await(functools.partial(self._reached, goal), f"SIM_CLOCK {goal} us")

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
    def _known_us(self) -> int | None:
        return self._known

    def _reached(self, goal: int) -> int | None:
        known = self._known_us()
        return known if known is not None and known >= goal else None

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
        try:
            if self._wake is not None:
                # SocketCAN: the frame straight to the bus's socket, one system call
                # (python-can's send adds a clock read and a select)
                self.bus.socket.send(_raw_frame(msg))  # type: ignore[attr-defined]
            else:
                self.bus.send(msg)
        except (can.CanError, OSError) as exc:
            raise NoResponse(f"cannot send SIM_STEP on {self.bus.channel_info}: {exc}") from exc
        self.grants += 1
        self.steps += steps

    def _await(self, ready: Callable[[], int | None], what: str) -> int:
        """Read the bus until ``ready()`` gives a time (``reply_timeout`` of wall time).

        With a wake socket, the clock sleeps on it (it passes SIM_CLOCK only) and reads
        the bus, where the grant's frames are waiting, once per SIM_CLOCK: the
        simulator's frames then wake nobody while it runs the grant.
        """
        import can

        deadline = time.monotonic() + self.reply_timeout
        quiet = True  # the last pass brought nothing: time to look at the wall clock
        while True:
            value = ready()
            if value is not None:
                return value
            # the wall clock is read only when nothing came: in a guest kernel each read
            # is a system call
            if quiet and time.monotonic() >= deadline:
                raise NoResponse(
                    f"no {what} from node(s) {', '.join(map(str, self.nodes))} within "
                    f"{self.reply_timeout:g} s of wall time: is ddrive-sim running with "
                    "--lockstep on this bus, with this node id?"
                )
            if self._wake is not None:
                woken = 0
                if self._clocks_read >= self._clocks_woken:
                    woken = self._wake_wait(deadline)
                    self._clocks_woken += woken
                # the grant's frames are queued: read them without python-can's select()
                # and clock reads per frame (each a system call, dear in a guest kernel)
                queued = _drain_socketcan(self.bus)
                self._take(queued)
                quiet = not queued and not woken
                if self._clocks_read >= self._clocks_woken:
                    continue
            try:
                msg = self.bus.recv(timeout=self.reply_timeout)
            except (can.CanError, OSError) as exc:
                raise BusError(f"receiving from {self.bus.channel_info} failed: {exc}") from exc
            quiet = msg is None
            if msg is not None:
                self(msg)

    def _wake_wait(self, deadline: float) -> int:
        """Block on the wake socket until SIM_CLOCKs come (or ``deadline``); how many."""
        import select
        import socket

        assert self._wake is not None
        count = 0
        try:
            while True:  # what is there already, without select()
                self._wake.recv(16, socket.MSG_DONTWAIT)
                count += 1
        except BlockingIOError:
            pass
        if count:
            return count
        r, _, _ = select.select([self._wake], [], [], max(0.0, deadline - time.monotonic()))
        while r:
            try:
                self._wake.recv(16, socket.MSG_DONTWAIT)
            except BlockingIOError:
                break
            count += 1
        return count

    def close(self) -> None:
        """Close the wake socket (the bus is its owner's)."""
        if self._wake is not None:
            self._wake.close()
            self._wake = None

    def __enter__(self) -> SimClock:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"SimClock(nodes={self.nodes}, bus={self.bus.channel_info!r})"


#: Receive buffer a SimClock asks for on a SocketCAN bus, bytes (a frame takes ~1 KiB).
RECEIVE_BUFFER_BYTES: Final = 4 << 20


def _grow_receive_buffer(bus: can.BusABC) -> None:
    """Best effort: a larger receive buffer on a SocketCAN bus's socket (the kernel caps
    SO_RCVBUF at net.core.rmem_max; SO_RCVBUFFORCE, for root, does not)."""
    import socket

    sock = getattr(bus, "socket", None)
    if not isinstance(sock, socket.socket):
        return
    force = getattr(socket, "SO_RCVBUFFORCE", 33)
    for option in (force, socket.SO_RCVBUF):
        try:
            sock.setsockopt(socket.SOL_SOCKET, option, RECEIVE_BUFFER_BYTES)
            return
        except OSError:
            continue


def _open_wake_socket(bus: can.BusABC, clock_ids: list[int]) -> Any:
    """A raw CAN socket on a SocketCAN bus's interface that passes only ``clock_ids``
    (the kernel filters), or ``None`` for any other bus: the clock then reads the bus."""
    import socket
    import struct

    sock = getattr(bus, "socket", None)
    channel = getattr(bus, "channel", None)
    if not isinstance(sock, socket.socket) or not isinstance(channel, str):
        return None
    wake = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    try:
        mask = socket.CAN_SFF_MASK | socket.CAN_EFF_FLAG | socket.CAN_RTR_FLAG
        filters = b"".join(struct.pack("=II", cid, mask) for cid in clock_ids)
        wake.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, filters)
        wake.bind((channel,))
    except OSError:
        wake.close()
        return None
    return wake


def _raw_frame(msg: can.Message) -> bytes:
    """``struct can_frame`` of a classic data frame, built by python-can."""
    from can.interfaces.socketcan.socketcan import build_can_frame

    return build_can_frame(msg)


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


def _queued_raw(sock: Any) -> list[bytes]:
    """The raw frames queued in a CAN socket now: in batches where libc allows."""
    import socket

    batch = _Batch.get()
    if batch is not None:
        return batch.read(sock.fileno())
    out: list[bytes] = []
    while True:
        try:
            out.append(sock.recv(16, socket.MSG_DONTWAIT))
        except BlockingIOError:
            return out


def _drain_socketcan(bus: can.BusABC) -> list[can.Message]:
    """Every classic frame queued in a SocketCAN bus's socket, read without blocking, as
    python-can would build them (receive time from the wall clock, once for the batch)."""
    import socket
    import struct

    import can

    sock: socket.socket = bus.socket  # type: ignore[attr-defined]
    out: list[can.Message] = []
    stamp = time.time()
    channel = getattr(bus, "channel", None)
    for raw in _queued_raw(sock):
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
