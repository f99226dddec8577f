"""A ddrive-sim process on the live bus for the benchmarks that need one: started,
waited for (its first HEARTBEAT), and always stopped (SIGTERM, then SIGKILL)."""
from __future__ import annotations

import signal
import subprocess
import time
from typing import Any

import can
from common import CHANNEL, ROOT, msg_id


class SimProc:
    def __init__(self, argv: list[Any]):
        self.argv = [str(a) for a in argv]
        self.p: subprocess.Popen | None = None

    def __enter__(self) -> SimProc:  # noqa: PYI034
        self.p = subprocess.Popen(self.argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        return self

    def wait_alive(self, bus_for_heartbeat: can.BusABC | None = None, timeout: float = 5.0) -> None:
        """Wait for the simulator's first HEARTBEAT (on its own bus if none is given)."""
        bus = bus_for_heartbeat or can.Bus(interface="socketcan", channel=CHANNEL,
                                           can_filters=[{"can_id": msg_id("HEARTBEAT"), "can_mask": 0x7FF,
                                                         "extended": False}])
        try:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                assert self.p is not None
                if self.p.poll() is not None:
                    raise RuntimeError(f"{' '.join(self.argv)} exited {self.p.returncode}: "
                                       f"{self.p.stderr.read() if self.p.stderr else ''}")
                m = bus.recv(timeout=0.1)
                if m is not None and m.arbitration_id == msg_id("HEARTBEAT"):
                    return
            raise RuntimeError(f"{' '.join(self.argv)}: no HEARTBEAT within {timeout} s")
        finally:
            if bus_for_heartbeat is None:
                bus.shutdown()

    def __exit__(self, *exc: object) -> None:
        assert self.p is not None
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(5)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        if self.p.stderr:
            self.p.stderr.close()
