"""SimClock and the wall Clock against a fake lockstepped simulator (no thread, no socket).

The fake bus answers a SIM_STEP the way ddrive-sim --lockstep does (docs/lockstep.md):
it runs the granted 1 ms steps, queueing a HEARTBEAT every ``hb_period_ms`` of simulated
time and, when the grant is run out, one SIM_CLOCK of the time now. Frames are packed
with struct from the protocol's tables, independently of cantools.
"""

from __future__ import annotations

import math
import struct
import threading
from collections import deque
from typing import Any

import can
import pytest

from ddrive import BusError, Clock, DdriveError, NoResponse, OutOfRange, Robot, SimClock

SIM_STEP, SIM_CLOCK, HEARTBEAT = 0x1D, 0x1E, 0x01


class QueueBus(can.BusABC):
    """A bus whose received frames wait in ``rx`` (no thread, no socket)."""

    rx: deque[can.Message]

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.rx:
            return self.rx.popleft(), False
        if timeout:
            threading.Event().wait(min(timeout, 0.01))
        return None, False


class FakeLockstepBus(QueueBus):
    """Lockstepped simulators on one bus, answering in the sender's thread."""

    def __init__(self, nodes: tuple[int, ...] = (1,), hb_period_ms: int = 100, mute: bool = False,
                 wake: FakeWakeBus | None = None):
        self.nodes = nodes
        self.wake = wake
        self.hb_period_ms = hb_period_ms
        self.mute = mute
        self.time_us = dict.fromkeys(nodes, 0)
        self.rx: deque[can.Message] = deque()
        self.sent: list[can.Message] = []
        self.channel_info = "fake lockstep bus"
        super().__init__(channel="fake")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:  # noqa: ARG002
        self.sent.append(msg)
        node, number = msg.arbitration_id >> 5, msg.arbitration_id & 0x1F
        if number != SIM_STEP or self.mute:
            return
        steps, _seq = struct.unpack("<HB", bytes(msg.data))
        for n in self.nodes:
            if node not in (0, n) or steps == 0:
                continue
            for _ in range(steps):
                t = self.time_us[n]
                if t % (self.hb_period_ms * 1000) == 0:  # ACTIVE, counter = t / period
                    counter = (t // (self.hb_period_ms * 1000)) & 0xFF
                    data = struct.pack("<BBBHB", 2, 0, 0, 0, counter)
                    self.rx.append(can.Message(arbitration_id=n << 5 | HEARTBEAT, data=data,
                                               is_extended_id=False))
                self.time_us[n] = t + 1000
            clock = can.Message(arbitration_id=n << 5 | SIM_CLOCK,
                                data=struct.pack("<Q", self.time_us[n]), is_extended_id=False)
            self.rx.append(clock)
            if self.wake is not None:
                self.wake.rx.append(clock)

    def grants(self) -> list[tuple[int, int, int]]:
        """(id, steps, seq) of every SIM_STEP sent."""
        out = []
        for m in self.sent:
            if m.arbitration_id & 0x1F == SIM_STEP:
                steps, seq = struct.unpack("<HB", bytes(m.data))
                out.append((m.arbitration_id, steps, seq))
        return out


class FakeWakeBus(QueueBus):
    """The SIM_CLOCK-only bus a SimClock sleeps on (SocketCAN: a filtered socket)."""

    def __init__(self) -> None:
        self.rx: deque[can.Message] = deque()
        self.channel_info = "fake wake bus"
        super().__init__(channel="wake")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:  # noqa: ARG002
        raise AssertionError("nothing is sent on the wake bus")


@pytest.fixture
def fakebus() -> Any:
    b = FakeLockstepBus()
    yield b
    b.shutdown()


def test_simclock_first_now_grants_one_step(fakebus: FakeLockstepBus) -> None:
    clock = SimClock(fakebus)
    assert clock.now() == pytest.approx(0.001)
    assert fakebus.grants() == [(0x03D, 1, 1)]
    assert clock.now() == pytest.approx(0.001)  # known now: no more grants
    assert len(fakebus.grants()) == 1


def test_simclock_sleep_grants_whole_steps_and_waits_for_sim_clock(
    fakebus: FakeLockstepBus,
) -> None:
    clock = SimClock(fakebus)
    clock.now()
    clock.sleep(0.02)
    assert clock.now_us() == 21000
    clock.sleep(0.0004)  # rounded up to a whole step
    assert clock.now_us() == 22000
    clock.sleep(0)
    clock.sleep(-1)
    assert [g[1] for g in fakebus.grants()] == [1, 20, 1]
    assert [g[2] for g in fakebus.grants()] == [1, 2, 3]  # seq counts grants


def test_simclock_sleep_until_past_does_not_grant(fakebus: FakeLockstepBus) -> None:
    clock = SimClock(fakebus)
    t = clock.now()
    clock.sleep_until(t - 1.0)
    assert len(fakebus.grants()) == 1


def test_simclock_long_sleep_is_split_into_16_bit_grants(fakebus: FakeLockstepBus) -> None:
    clock = SimClock(fakebus, max_grant=1000.0)
    clock.now()
    clock.sleep(70.0)
    assert [g[1] for g in fakebus.grants()] == [1, 65535, 70000 - 65535]
    assert clock.now_us() == 70_001_000


def test_simclock_grants_at_most_max_grant(fakebus: FakeLockstepBus) -> None:
    clock = SimClock(fakebus, max_grant=0.1)
    clock.now()
    clock.sleep(0.25)
    assert [g[1] for g in fakebus.grants()] == [1, 100, 100, 50]


def test_simclock_several_nodes_grant_at_node_0_and_wait_for_each() -> None:
    bus = FakeLockstepBus(nodes=(1, 2))
    try:
        clock = SimClock(bus, nodes=(1, 2))
        clock.sleep(0.05)
        assert {g[0] for g in bus.grants()} == {0x01D}
        assert bus.time_us == {1: 51000, 2: 51000}
        assert clock.now_us() == 51000
    finally:
        bus.shutdown()


def test_simclock_silent_simulator_is_no_response() -> None:
    assert_no_response(FakeLockstepBus(mute=True))


def assert_no_response(bus: FakeLockstepBus) -> None:
    """A SimClock on ``bus`` times out with NoResponse naming --lockstep."""
    try:
        clock = SimClock(bus, reply_timeout=0.05)
        with pytest.raises(NoResponse, match="--lockstep"):
            clock.sleep(0.01)
    finally:
        bus.shutdown()


def test_robot_wait_runs_in_simulated_time(fakebus: FakeLockstepBus) -> None:
    """A 0.35 s heartbeat wait is 0.35 s of simulated time, granted while waiting."""
    clock = SimClock(fakebus, wait_step=0.005)
    with Robot(fakebus, node_id=1, clock=clock) as robot:
        hb = robot.wait_heartbeat(timeout=0.35)
        assert hb.counter == 0
        t0 = clock.now()
        with pytest.raises(NoResponse):
            robot.wait_for(lambda r: False, 0.35, "nothing")
        assert clock.now() - t0 == pytest.approx(0.35, abs=0.0051)
        assert robot.heartbeat is not None and robot.heartbeat.counter == 3  # 0.1, 0.2, 0.3 s


def test_robot_stream_period_is_simulated(fakebus: FakeLockstepBus) -> None:
    """drive() at 50 Hz for 0.1 s: five commands, one 20 ms grant between each."""
    clock = SimClock(fakebus)
    with Robot(fakebus, node_id=1, clock=clock) as robot:
        robot.wait_heartbeat(timeout=0.2)
        fakebus.sent.clear()
        robot.drive(0.1, 0.0, duration=0.1)
    kinds = ["cmd" if m.arbitration_id & 0x1F == 0x04 else m.arbitration_id & 0x1F
             for m in fakebus.sent]
    steps = [s for _, s, _ in fakebus.grants()]
    # a command, then 20 ms granted before the next one; the stop at 0.1 s, and
    # the stop and the DISABLE (disable_on_close) Robot.close() sends
    assert kinds == ["cmd", SIM_STEP] * 5 + ["cmd", "cmd", 0x02]
    assert steps == [20] * 5


def test_robot_with_simclock_on_another_bus_is_refused(fakebus: FakeLockstepBus) -> None:
    other = FakeLockstepBus()
    try:
        with pytest.raises(DdriveError, match="share one bus"):
            Robot(fakebus, node_id=1, clock=SimClock(other))
    finally:
        other.shutdown()


def test_wall_clock_interface() -> None:
    clock = Clock()
    assert not clock.simulated
    t = clock.now()
    d = clock.deadline(10.0)
    assert d >= t + 10.0 and not clock.expired(d)
    assert clock.expired(t)
    clock.sleep(-1)
    clock.sleep_until(t)


def test_simclock_wait_doubles_its_grant_up_to_max_wait_step(fakebus: FakeLockstepBus) -> None:
    """A reply that comes in the next step costs one 1 ms grant; a long wait doubles."""
    clock = SimClock(fakebus, wait_step=0.001, max_wait_step=0.032)
    with Robot(fakebus, node_id=1, clock=clock) as robot:
        robot.wait_heartbeat(timeout=0.2)
        fakebus.sent.clear()
        with pytest.raises(NoResponse):
            robot.wait_for(lambda r: False, 0.1, "nothing")
    assert [s for _, s, _ in fakebus.grants()] == [1, 2, 4, 8, 16, 32, 32, 5]


def test_repeat_period_wall_50_hz_simulated_half_the_watchdog(fakebus: FakeLockstepBus) -> None:
    assert Clock().repeat_period(0.25) == pytest.approx(0.02)
    clock = SimClock(fakebus, max_grant=0.5)
    assert clock.repeat_period(0.25) == pytest.approx(0.125)
    assert clock.repeat_period(0.0031) == pytest.approx(0.001)  # whole steps, rounded down
    assert clock.repeat_period(0.0) == pytest.approx(0.5)  # watchdog off: one full grant
    assert clock.repeat_period(60.0) == pytest.approx(0.5)


def test_batch_receive_reads_every_queued_frame_in_order() -> None:
    """recvmmsg through ctypes (used on SocketCAN) on a datagram socket pair: more frames
    than one batch, each 16 bytes, in order, then nothing."""
    import socket

    from ddrive.clock import _Batch

    try:
        batch = _Batch(size=3)
    except (OSError, AttributeError):
        pytest.skip("libc has no recvmmsg")
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        # 8 frames: a unix datagram socket queues 10 at most (max_dgram_qlen)
        frames = [struct.pack("=IB3x8s", i, 8, i.to_bytes(8, "little")) for i in range(8)]
        for f in frames:
            a.send(f)
        assert batch.read(b.fileno()) == frames
        assert batch.read(b.fileno()) == []
    finally:
        a.close()
        b.close()


def test_raw_frames_parse_as_python_can_builds_them() -> None:
    """The batch reader's can_frame parsing (Linux ABI) against python-can's own packing:
    classic data frames kept, RTR, error and extended frames skipped."""
    from can.interfaces.socketcan.socketcan import build_can_frame

    from ddrive.clock import _frames

    data = can.Message(arbitration_id=0x03D, data=b"\x14\x00\x07", is_extended_id=False)
    ext = can.Message(arbitration_id=0x1234567, data=b"\x01", is_extended_id=True)
    rtr = can.Message(arbitration_id=0x021, is_remote_frame=True, is_extended_id=False)
    out = _frames([build_can_frame(m) for m in (data, ext, rtr)], FakeLockstepBus())
    assert [(m.arbitration_id, bytes(m.data), m.dlc) for m in out] == [(0x03D, b"\x14\x00\x07", 3)]


# ---------------------------------------------------------------- interruptions (issue 28.1)
@pytest.fixture
def wakebus() -> Any:
    wake = FakeWakeBus()
    b = FakeLockstepBus(hb_period_ms=10, wake=wake)
    yield b
    b.shutdown()
    wake.shutdown()


def test_callback_interrupt_leaves_the_clock_granting_and_loses_no_frame(
    wakebus: FakeLockstepBus,
) -> None:
    """KeyboardInterrupt from a telemetry callback in the middle of a grant's frames: it
    reaches the caller, the Robot has taken every frame of the grant, the clock's time is
    the grant's end, and the next sleeps grant and return as before."""
    assert wakebus.wake is not None
    clock = SimClock(wakebus, wake=wakebus.wake, reply_timeout=5.0)
    with Robot(wakebus, node_id=1, clock=clock) as robot:
        clock.now()
        calls = []

        def boom(name: str, value: object) -> None:
            calls.append(name)
            if len(calls) == 2:
                raise KeyboardInterrupt

        robot.add_listener(boom)
        with pytest.raises(KeyboardInterrupt):
            clock.sleep(0.1)
        robot.remove_listener(boom)
        assert clock.now_us() == 101_000  # the grant's SIM_CLOCK was counted
        assert robot._heartbeats == 11  # every heartbeat of 0..100 ms reached the Robot
        assert len(calls) == 10  # ... and the callback saw each (10..100 ms), after raising too
        for _ in range(3):
            clock.sleep(0.25)
        assert clock.now_us() == 851_000
        assert robot.heartbeat is not None and robot.heartbeat.counter == 85


def test_every_listener_gets_every_frame_when_one_raises(wakebus: FakeLockstepBus) -> None:
    assert wakebus.wake is not None
    clock = SimClock(wakebus, wake=wakebus.wake)
    clock.now()  # 1 ms
    got: list[int] = []

    class Raises(can.Listener):
        def on_message_received(self, msg: can.Message) -> None:  # noqa: ARG002
            raise RuntimeError("a broken listener")

    class Counts(can.Listener):
        def on_message_received(self, msg: can.Message) -> None:
            got.append(msg.arbitration_id)

    clock.feed(wakebus, Raises())
    clock.feed(wakebus, Counts())
    with pytest.raises(RuntimeError, match="broken"):
        clock.sleep(0.05)
    assert got.count(0x021) == 5 and got[-1] == 0x03E  # heartbeats 10..50 ms, SIM_CLOCK last
    assert clock.now_us() == 51_000


def test_an_exception_in_the_wait_before_reading_loses_nothing(wakebus: FakeLockstepBus) -> None:
    """An interrupt while the clock blocks (here: the wake bus's recv raises once) leaves
    the grant's frames where they are: the next sleep reads them and goes on."""
    wake = wakebus.wake
    assert wake is not None
    clock = SimClock(wakebus, wake=wake)
    with Robot(wakebus, node_id=1, clock=clock) as robot:
        clock.now()
        real = wake._recv_internal
        state = {"raised": False}

        def once(timeout: float | None) -> tuple[can.Message | None, bool]:
            if not state["raised"]:
                state["raised"] = True
                raise KeyboardInterrupt
            return real(timeout)

        wake._recv_internal = once  # type: ignore[method-assign]
        with pytest.raises(KeyboardInterrupt):
            clock.sleep(0.05)
        clock.sleep(0.05)
        assert clock.now_us() == 101_000
        assert robot._heartbeats == 11


def test_wake_before_bus_waits_for_the_bus(wakebus: FakeLockstepBus) -> None:
    """The SIM_CLOCK on the wake bus before the grant's frames reach the bus's socket:
    the clock waits for them on the bus, and the sleep returns with all of them seen."""
    wake = wakebus.wake
    assert wake is not None
    held: deque[can.Message] = deque()
    real_send = wakebus.send

    def send(msg: can.Message, timeout: float | None = None) -> None:
        real_send(msg, timeout)
        held.extend(wakebus.rx)  # the bus's copies come only when the clock looks there
        wakebus.rx.clear()

    real_recv = wakebus._recv_internal

    def recv(timeout: float | None) -> tuple[can.Message | None, bool]:
        if timeout and held:
            wakebus.rx.extend(held)
            held.clear()
        return real_recv(timeout)

    wakebus.send = send  # type: ignore[method-assign]
    wakebus._recv_internal = recv  # type: ignore[method-assign]
    clock = SimClock(wakebus, wake=wake)
    with Robot(wakebus, node_id=1, clock=clock) as robot:
        clock.sleep(0.05)
        assert clock.now_us() == 51_000
        assert robot._heartbeats == 6


class ChattyBus(FakeLockstepBus):
    """A busy bus (not SocketCAN) with no lockstepped simulator: a frame at every read.
    It counts reads and gives up (AssertionError) long after any timeout should have hit."""

    def __init__(self) -> None:
        super().__init__(mute=True)
        self.reads = 0

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:  # noqa: ARG002
        self.reads += 1
        assert self.reads < 3_000_000, "SimClock never looked at its deadline on a busy bus"
        return can.Message(arbitration_id=0x7FF, data=b"\x00", is_extended_id=False), False


def test_busy_bus_without_simulator_is_no_response() -> None:
    """Issue 22.13: frames that keep coming do not keep the clock from timing out."""
    assert_no_response(ChattyBus())


class SocketBus(FakeLockstepBus):
    """A lockstep fake with a real socket behind ``fileno()`` (a unix datagram pair)."""

    def __init__(self) -> None:
        import socket

        super().__init__()
        self.pair = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)

    def fileno(self) -> int:
        return self.pair[0].fileno()

    def shutdown(self) -> None:
        super().shutdown()
        for s in self.pair:
            s.close()


def test_receive_buffer_too_small_for_any_grant_is_a_bus_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Issue 22.14: a receive buffer the kernel keeps small is not accepted silently."""
    import ddrive.clock

    monkeypatch.setattr(ddrive.clock, "RECEIVE_BUFFER_BYTES", 4096)
    bus = SocketBus()
    try:
        with pytest.raises(BusError, match="receive buffer"):
            SimClock(bus)
    finally:
        bus.shutdown()


def test_receive_buffer_smaller_than_a_grant_shortens_grants(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import ddrive.clock

    monkeypatch.setattr(ddrive.clock, "RECEIVE_BUFFER_BYTES", 256 * 1024)
    bus = SocketBus()
    try:
        import socket

        got = bus.pair[0].getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        clock = SimClock(bus, max_grant=0.5)
        fits = max(got, 512 * 1024) // 1024 // 8  # the kernel may double what it is asked
        assert 20 <= clock.max_steps < 500
        assert clock.max_steps <= fits
    finally:
        bus.shutdown()


def test_nan_times_are_refused(fakebus: FakeLockstepBus) -> None:
    clock = SimClock(fakebus)
    for bad in (math.nan, math.inf):
        with pytest.raises(OutOfRange):
            clock.sleep_until(bad)
        with pytest.raises(OutOfRange):
            clock.deadline(bad)
    with pytest.raises(OutOfRange):
        SimClock(fakebus, reply_timeout=math.nan)


def test_lockstep_fixture_outside_a_can_kernel_skips_saying_how() -> None:
    """Issue 28.10: no raw OSError 97 traceback, one line naming tools/vcan-run."""
    import socket

    from ddrive.pytest_plugin import _bus_or_skip

    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        pass
    else:
        pytest.skip("this kernel has SocketCAN: the fixture opens the bus")
    with pytest.raises(pytest.skip.Exception, match="vcan-run"):
        _bus_or_skip("socketcan", "vcan0")
