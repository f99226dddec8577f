"""SimClock and the wall Clock against a fake lockstepped simulator (no thread, no socket).

The fake bus answers a SIM_STEP the way ddrive-sim --lockstep does (docs/lockstep.md):
it runs the granted 1 ms steps, queueing a HEARTBEAT every ``hb_period_ms`` of simulated
time and, when the grant is run out, one SIM_CLOCK of the time now. Frames are packed
with struct from the protocol's tables, independently of cantools.
"""

from __future__ import annotations

import struct
import threading
from collections import deque
from typing import Any

import can
import pytest

from ddrive import Clock, DdriveError, NoResponse, Robot, SimClock

SIM_STEP, SIM_CLOCK, HEARTBEAT = 0x1D, 0x1E, 0x01


class FakeLockstepBus(can.BusABC):
    """Lockstepped simulators on one bus, answering in the sender's thread."""

    def __init__(self, nodes: tuple[int, ...] = (1,), hb_period_ms: int = 100, mute: bool = False):
        self.nodes = nodes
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
            self.rx.append(can.Message(arbitration_id=n << 5 | SIM_CLOCK,
                                       data=struct.pack("<Q", self.time_us[n]),
                                       is_extended_id=False))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.rx:
            return self.rx.popleft(), False
        if timeout:
            threading.Event().wait(min(timeout, 0.01))
        return None, False

    def grants(self) -> list[tuple[int, int, int]]:
        """(id, steps, seq) of every SIM_STEP sent."""
        out = []
        for m in self.sent:
            if m.arbitration_id & 0x1F == SIM_STEP:
                steps, seq = struct.unpack("<HB", bytes(m.data))
                out.append((m.arbitration_id, steps, seq))
        return out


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
    bus = FakeLockstepBus(mute=True)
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
    # the one Robot.close() sends
    assert kinds == ["cmd", SIM_STEP] * 5 + ["cmd", "cmd"]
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


def test_raw_frame_is_python_can_s_can_frame() -> None:
    from can.interfaces.socketcan.socketcan import build_can_frame

    from ddrive.clock import _raw_frame

    msg = can.Message(arbitration_id=0x03D, data=b"\x14\x00\x07", is_extended_id=False)
    assert _raw_frame(msg) == build_can_frame(msg)
