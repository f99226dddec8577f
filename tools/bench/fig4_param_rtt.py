"""docs/targets.md figure 4: PARAM_REQUEST READ round trip over vcan0 at --speed 1.

`ddrive-sim --channel vcan0 --speed 1` (real time); a python-can SocketCAN bus
(kernel filters: this node's PARAM_REQUEST and PARAM_RESPONSE; our own requests come
back through receive_own_messages with their kernel timestamps) sends READ requests
one at a time, cycling through the 16 indices, and waits for the PARAM_RESPONSE with
the matching op and index (decoded with cantools). Round trip = time.perf_counter()
before bus.send() to after the matching bus.recv(). Per batch: 20 warm-up requests,
then 1000 counted; p50 / p99 are nearest-rank percentiles. Three batches; the
figure is the median batch's p50 and p99 (all three are listed). An unanswered
request (100 ms) counts as lost, and as 100 ms.

Two things say where the time goes, measured in the same run:
  - the simulator's share: kernel timestamp of the request (its echo to us) to the
    kernel timestamp of the response;
  - a baseline: the same client against build/rel/canecho (a C program that echoes
    each frame at once with id + 1: PARAM_REQUEST 0x028 comes back as 0x029, same
    data, so the client's matching is unchanged). That is the bus + OS + client
    floor of this machine, without the simulator's 1 ms step;
  - a baseline paced like the simulator: tools/bench/paced_echo.c answers the same
    way but only at 1 ms clock_nanosleep deadlines, as sim/closedloop.c paces its
    steps; the floor for any 1 kHz timer-paced responder here;
  - the timer wake-up latency of this machine (the simulator at --speed 1 sleeps on
    clock_nanosleep until each step's deadline): 1000 sleeps of 1 ms, how late each
    woke, p50 / p99.
"""
from __future__ import annotations

import subprocess
import time
from typing import Any, cast

import can
from common import (
    CHANNEL,
    MSG,
    ROOT,
    SIM,
    Ctx,
    Row,
    index_choices,
    main_for,
    median,
    msg_id,
    percentile,
    run,
)
from sim_proc import SimProc

COUNT = 1000
BATCHES = 3
WARMUP = 20
TIMEOUT_S = 0.1
ECHO = ROOT / "build" / "rel" / "canecho"


def open_bus() -> can.BusABC:
    return can.Bus(interface="socketcan", channel=CHANNEL, receive_own_messages=True,
                   can_filters=[{"can_id": msg_id("PARAM_RESPONSE"), "can_mask": 0x7FF, "extended": False},
                                {"can_id": msg_id("PARAM_REQUEST"), "can_mask": 0x7FF, "extended": False}])


def batch(bus: can.BusABC, n: int) -> tuple[list[float], list[float], int, int]:
    """(round trips, simulator shares, lost, late) of WARMUP + n requests (the warm-up not returned).
    lost: no matching response within TIMEOUT_S; late: responses found afterwards."""
    req, resp = MSG["PARAM_REQUEST"], MSG["PARAM_RESPONSE"]
    qid = msg_id("PARAM_REQUEST")
    choices = index_choices()
    # READ carries no value: 0 (strict=False, as some indices' ranges exclude 0)
    datas = [req.encode({"op": 0, "index": i, f"value_{choices[i]}": 0}, strict=False) for i in range(16)]
    rtts: list[float] = []
    share: list[float] = []
    lost = 0
    late = 0
    for k in range(WARMUP + n):
        idx = k % 16
        while (old := bus.recv(timeout=0)) is not None:
            if old.arbitration_id != qid:
                late += 1  # a response that came after its request's timeout
        m = can.Message(arbitration_id=qid, data=datas[idx], is_extended_id=False)
        t0 = time.perf_counter()
        bus.send(m)
        got = None
        echo_ts = None
        while True:
            left = t0 + TIMEOUT_S - time.perf_counter()
            if left <= 0:
                break
            r = bus.recv(timeout=left)
            if r is None:
                continue
            if r.arbitration_id == qid:
                echo_ts = r.timestamp
                continue
            d = cast("dict[str, Any]", resp.decode(bytes(r.data), decode_choices=False))
            if d["op"] == 0 and d["index"] == idx:
                got = time.perf_counter() - t0
                if echo_ts is not None and k >= WARMUP:
                    share.append(r.timestamp - echo_ts)
                break
        if k >= WARMUP:
            if got is None:
                lost += 1
            rtts.append(TIMEOUT_S if got is None else got)
    return rtts, share, lost, late


def baseline(argv: list[str], n: int) -> tuple[list[float], list[float], int, int] | None:
    """The same client against a responder that prints "ready" once bound."""
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert p.stdout is not None
        if "ready" not in p.stdout.readline():
            return None
        bus = open_bus()
        try:
            return batch(bus, n)
        finally:
            bus.shutdown()
    finally:
        p.terminate()
        p.wait(5)


def timer_lateness(n: int = 1000) -> list[float]:
    late = []
    for _ in range(n):
        t = time.perf_counter()
        time.sleep(0.001)
        late.append(time.perf_counter() - t - 0.001)
    return late


def ms(x: float) -> str:
    return f"{x * 1e3:.2f}"


def measure(ctx: Ctx) -> list[Row]:
    n = 200 if ctx.quick else COUNT
    base = baseline([str(ECHO), "-t", "5", CHANNEL], n) if ECHO.exists() else None
    paced_exe = str(ctx.path("paced_echo"))
    run(["cc", "-O2", "-Wall", "-Wextra", "tools/bench/paced_echo.c", "-o", paced_exe])
    paced = baseline([paced_exe, CHANNEL, "60"], n)
    late = timer_lateness()
    results = []
    with SimProc([SIM, "--channel", CHANNEL, "--speed", "1"]) as sim:
        bus = open_bus()
        try:
            sim.wait_alive()
            for _ in range(BATCHES):
                results.append(batch(bus, n))
        finally:
            bus.shutdown()
    p50s = [percentile(r[0], 50) for r in results]
    p99s = [percentile(r[0], 99) for r in results]
    p50, p99 = median(p50s), median(p99s)
    share = [x for r in results for x in r[1]]
    allr = [x for r in results for x in r[0]]
    lost = sum(r[2] for r in results)
    late_n = sum(r[3] for r in results)
    base_s = "baseline against canecho: n/a"
    if base:
        base_s = (f"baseline, the same client against build/rel/canecho (no simulator): p50 {ms(percentile(base[0], 50))} "
                  f"ms, p99 {ms(percentile(base[0], 99))} ms, max {ms(max(base[0]))} ms")
    if paced:
        base_s += (f"; baseline paced like the simulator (tools/bench/paced_echo.c: answers at 1 ms "
                   f"clock_nanosleep deadlines, no simulator): p50 {ms(percentile(paced[0], 50))} ms, "
                   f"p99 {ms(percentile(paced[0], 99))} ms, max {ms(max(paced[0]))} ms")
    how = (f"`ddrive-sim --channel vcan0 --speed 1`; python-can socketcan + cantools client, {BATCHES} batches of "
           f"{n} READs (each after {WARMUP} warm-up), one at a time, perf_counter send→matching PARAM_RESPONSE; "
           f"median of the batches' nearest-rank percentiles; p50 per batch {', '.join(ms(x) for x in p50s)} ms; "
           f"all {len(allr)}: min {ms(min(allr))}, p90 {ms(percentile(allr, 90))}, max {ms(max(allr))} ms, lost {lost} "
           f"(unanswered within {TIMEOUT_S * 1e3:.0f} ms; of those, {late_n} answered later); "
           f"the simulator's share (kernel timestamps request→response): p50 {ms(percentile(share, 50))} ms, "
           f"p99 {ms(percentile(share, 99))} ms; {base_s}; timer wake-up lateness of a 1 ms sleep here: p50 "
           f"{ms(percentile(late, 50))} ms, p99 {ms(percentile(late, 99))} ms")
    return [
        Row("4 param READ round trip over vcan0, --speed 1: p50", f"{ms(p50)} ms", "<= 2 ms", p50 <= 0.002, how,
            {"p50s": p50s, "p99s": p99s}),
        Row("4 ... p99", f"{ms(p99)} ms", "<= 5 ms", p99 <= 0.005,
            f"p99 per batch {', '.join(ms(x) for x in p99s)} ms; same requests"),
    ]


if __name__ == "__main__":
    main_for(measure)
