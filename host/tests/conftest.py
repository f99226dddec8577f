"""Fixtures: a unique virtual channel per test, a fake robot on it, a bus, a Robot.

Every test is checked for leaks: no thread it started (a can.Notifier's, a fake
robot's) may outlive it, and no virtual bus may stay open.
"""

from __future__ import annotations

import itertools
import os
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import can
import can.interfaces.virtual
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from ddrive import Robot
from fakebot import FakeRobot

_ids = itertools.count()


@pytest.fixture(autouse=True)
def no_leaks() -> Iterator[None]:
    """Fail a test that leaves a thread running or a virtual bus open."""
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 30.0  # threads told to stop end soon: wait, do not guess
    while True:
        extra = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not extra or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not extra, f"threads left running: {[t.name for t in extra]}"
    assert not can.interfaces.virtual.channels, (
        f"virtual buses left open on {list(can.interfaces.virtual.channels)}"
    )


@pytest.fixture
def channel(request: pytest.FixtureRequest) -> str:
    """A virtual channel no other test uses."""
    return f"ddrive-{os.getpid()}-{next(_ids)}-{request.node.name}"


@pytest.fixture
def fake(channel: str) -> Iterator[FakeRobot]:
    with FakeRobot(channel) as bot:
        yield bot


@pytest.fixture
def bus(channel: str) -> Iterator[can.BusABC]:
    b = can.Bus(interface="virtual", channel=channel)
    yield b
    b.shutdown()


@pytest.fixture
def robot(bus: can.BusABC, fake: FakeRobot) -> Iterator[Robot]:
    with Robot(bus, node_id=1, response_timeout=10.0) as r:
        r.wait_heartbeat()
        yield r
