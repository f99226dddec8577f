"""Figure 15: the bus over socketcand (`ddrive-sim --socketcand 0`, TCP on loopback), natively,
beside figures 4, 10 and 1b (vcan0; in the guest where the kernel has no SocketCAN).

  15a  param READ round trip at --speed 1, python-can's socketcand client with its default
       options (no tcp_tune): figure 4's client and method (tools/bench/fig4_param_rtt.py
       `batch`: 3 batches of 1000 READs after 20 warm-up, median of the batches' p50/p99);
  15b  `ddrive --lockstep square 1` over socketcand, default telemetry: the command's own
       lockstep line (figure 10's judge), median of 3 runs;
  15c  the same with telemetry at 10 Hz (odom_period 100 ms);
  15d  the free-running bus: `--speed 0 --duration 300 --truth` with nobody connected, and with
       one python-can client reading every frame (simulated s / process wall s; the frames the
       client read of those the simulator sent, from its --tx-log; a client that cannot keep
       up is dropped by the server, never slows it).

    .venv/bin/python tools/bench/fig15_socketcand.py [--quick]
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import can
from common import ROOT, SIM, Ctx, Row, main_for, median, msg_id, percentile
from fig4_param_rtt import BATCHES, COUNT, batch, ms

DDRIVE = Path(sys.executable).parent / "ddrive"
SUMMARY = re.compile(r"lockstep: ([0-9.]+) s of simulated time in ([0-9.]+) s of wall time")
FREE_S = 300.0


class Served:
    """A ddrive-sim --socketcand 0; .port once it listens (its first stdout line)."""

    def __init__(self, *args: str) -> None:
        self.t0 = time.perf_counter()
        self.p = subprocess.Popen([str(SIM), "--socketcand", "0", *args], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert self.p.stdout is not None
        line = self.p.stdout.readline()
        if not line.startswith("socketcand "):
            raise RuntimeError(f"ddrive-sim --socketcand did not start: {self.p.stderr.read() if self.p.stderr else ''}")
        self.port = int(line.rsplit(":", 1)[1])
        if "--lockstep" in args:
            self.p.stdout.readline()  # "waiting for SIM_STEP"

    def stop(self) -> str:
        if self.p.poll() is None:
            self.p.terminate()
        self.p.wait(60)
        err = self.p.stderr.read() if self.p.stderr else ""
        for f in (self.p.stdout, self.p.stderr):
            if f:
                f.close()
        return err


def client(port: int, **kw: Any) -> can.BusABC:
    from ddrive.transport import quiet_socketcand_client

    quiet_socketcand_client()  # its WARNING per TCP read that ends inside a frame's text
    return can.Bus(interface="socketcand", channel="vcan0", host="127.0.0.1", port=port, **kw)


def rtt(ctx: Ctx) -> list[Row]:
    n = 200 if ctx.quick else COUNT
    sim = Served("--speed", "1")
    try:
        # python-can's own (software) filters: figure 4's client sees the same two ids
        bus = client(sim.port, can_filters=[{"can_id": msg_id(n), "can_mask": 0x7FF, "extended": False}
                                            for n in ("PARAM_REQUEST", "PARAM_RESPONSE")])
        try:
            results = [batch(bus, n) for _ in range(BATCHES)]
        finally:
            bus.shutdown()
    finally:
        sim.stop()
    p50s = [percentile(r[0], 50) for r in results]
    p99s = [percentile(r[0], 99) for r in results]
    allr = [x for r in results for x in r[0]]
    lost = sum(r[2] for r in results)
    how = (f"`ddrive-sim --socketcand 0 --speed 1`; python-can's socketcand client, default options, + cantools; "
           f"{BATCHES} batches of {n} READs (figure 4's client); p50 per batch {', '.join(ms(x) for x in p50s)} ms, "
           f"p99 per batch {', '.join(ms(x) for x in p99s)} ms; all {len(allr)}: min {ms(min(allr))}, max "
           f"{ms(max(allr))} ms, lost {lost}")
    return [Row("15a param READ round trip over socketcand, --speed 1: p50 / p99",
                f"{ms(median(p50s))} / {ms(median(p99s))} ms", "p99 <= 1.5 ms", median(p99s) <= 0.0015, how,
                {"p50s": p50s, "p99s": p99s})]


def ddrive(port: int, *args: str) -> str:
    r = subprocess.run([str(DDRIVE), "-i", "socketcand", "--port", str(port), "--lockstep", *args], cwd=ROOT,
                       capture_output=True, text=True, timeout=600, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"ddrive {' '.join(args)}: exit {r.returncode}: {r.stderr.strip()}")
    return r.stderr


def square(ctx: Ctx, tag: str, odom_ms: int | None) -> tuple[float, float]:
    """(the command's own speed, process wall speed) of one `ddrive --lockstep square 1`."""
    sim = Served("--lockstep", "--truth", "--nvm", str(ctx.path(f"nvm-{tag}.bin")))
    try:
        if odom_ms is not None:
            ddrive(sim.port, "param", "set", "odom_period", str(odom_ms))
        ddrive(sim.port, "enable")
        out = ctx.path(f"sq-{tag}.json")
        t = time.perf_counter()
        err = ddrive(sim.port, "square", "1", "--json", str(out))
        wall = time.perf_counter() - t
    finally:
        sim.stop()
    m = SUMMARY.search(err)
    if m is None:
        raise RuntimeError(f"no lockstep line: {err}")
    return float(m.group(1)) / float(m.group(2)), float(json.loads(out.read_text())["seconds"]) / wall


def lockstep(ctx: Ctx) -> list[Row]:
    runs = 1 if ctx.quick else 3
    rows = []
    for sub, label, odom, target in (("b", "default telemetry", None, 200.0),
                                     ("c", "telemetry at 10 Hz (odom_period 100 ms)", 100, 500.0)):
        res = [square(ctx, f"{sub}{i}", odom) for i in range(runs)]
        own = median([o for o, _ in res])
        proc = median([p for _, p in res])
        rows.append(Row(f"15{sub} `ddrive --lockstep square 1` over socketcand, {label}",
                        f"{own:.1f} x real time (process {proc:.1f} x)", f">= {target:.0f} x", own >= target,
                        f"`ddrive-sim --socketcand 0 --lockstep --truth`, `ddrive -i socketcand --port P --lockstep "
                        f"square 1`; {runs} runs, median of the command's own lockstep line "
                        f"({', '.join(f'{o:.1f}' for o, _ in res)}); process wall (Python start-up included) {proc:.1f} x",
                        {"runs": res}))
    return rows


def free(ctx: Ctx) -> list[Row]:
    runs = 1 if ctx.quick else 3
    alone, read = [], []
    for i in range(runs):
        sim = Served("--speed", "0", "--duration", f"{FREE_S:g}", "--truth")
        sim.p.wait(600)
        alone.append(FREE_S / (time.perf_counter() - sim.t0))
        sim.stop()
        tx = ctx.path(f"free-{i}.log")
        sim = Served("--speed", "0", "--duration", f"{FREE_S:g}", "--truth", "--tx-log", str(tx))
        bus = client(sim.port)
        got = [0]

        def drain(b: can.BusABC = bus, got: list[int] = got) -> None:
            try:
                while b.recv(timeout=5.0) is not None:
                    got[0] += 1
            except can.CanError:
                pass  # the server closed the connection

        th = threading.Thread(target=drain, daemon=True)
        th.start()
        sim.p.wait(600)
        wall = time.perf_counter() - sim.t0
        err = sim.stop()
        th.join(60)
        bus.shutdown()
        sent = sum(1 for _ in tx.open())
        read.append((FREE_S / wall, got[0], sent, "dropped" in err))
    a = median(alone)
    r = median([x[0] for x in read])
    kept = [f"{g}/{s}{' (dropped)' if d else ''}" for _, g, s, d in read]
    return [Row("15d free-running bus over socketcand (--speed 0, --truth)",
                f"{a:,.0f} x alone, {r:,.0f} x with one python-can client reading", "none (report)", None,
                f"`ddrive-sim --socketcand 0 --speed 0 --duration {FREE_S:g} --truth`, simulated s / process wall s, "
                f"{runs} runs, medians; nobody connected: {', '.join(f'{x:,.0f}' for x in alone)} x; one python-can "
                f"client reading every frame: {', '.join(f'{x[0]:,.0f}' for x in read)} x, frames it read of those sent: "
                f"{', '.join(kept)}", {"alone": alone, "read": read})]


def measure(ctx: Ctx) -> list[Row]:
    return rtt(ctx) + lockstep(ctx) + free(ctx)


if __name__ == "__main__":
    main_for(measure)
