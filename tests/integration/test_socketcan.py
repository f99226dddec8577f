"""The real SocketCAN path: python-can on vcan0 <-> a C program on a raw AF_CAN socket."""
from __future__ import annotations

import statistics
import time

import can
from conftest import BUILD, CHANNEL


def test_vcan0_frame_echoed_by_raw_socket_program(spawn, bus):
    echo = spawn([BUILD / "canecho", "-n", "100", "-t", "10", CHANNEL])
    echo.wait_line("ready")
    rtts = []
    for i in range(100):
        data = bytes([i, 0xA5, 0x5A, 255 - i])
        t0 = time.perf_counter()
        bus.send(can.Message(arbitration_id=0x120, data=data, is_extended_id=False))
        reply = bus.recv(timeout=2.0)
        rtts.append(time.perf_counter() - t0)
        assert reply is not None, "no echo within 2 s"
        assert reply.arbitration_id == 0x121
        assert bytes(reply.data) == data
        assert not reply.is_extended_id
    assert echo.p.wait(5) == 0
    print(f"\nvcan0 echo round trip over {len(rtts)} frames: "
          f"median {statistics.median(rtts) * 1e6:.0f} us, max {max(rtts) * 1e6:.0f} us")


def test_canecho_missing_interface_says_how_to_fix(spawn):
    pr = spawn([BUILD / "canecho", "nosuchcan0"])
    rc = pr.p.wait(5)
    assert rc == 1
    assert "make vcan" in pr.p.stderr.read()
