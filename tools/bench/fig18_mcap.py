"""Figure 18 (issue 27, docs/foxglove.md §6): the MCAP recorder and the live Foxglove server.

  18a  MCAP write rate through host/src/ddrive/mcap_log.py (`write_mcap`, the writer of
       `ddrive record FILE.mcap`: every channel of docs/foxglove.md §1) against python-can's
       `can.Logger` .blf on the same frames in the same run: the frames of a bus-free replay
       that drives (its input and its --tx-log, merged by time, as
       tests/replay/test_mcap_roundtrip.py), CPU time (`time.process_time`, every thread of
       this process), median of several repeats, the two writers alternating;
  18b  the live server's added latency: `ddrive-sim --socketcand 0 --speed 1 --truth`,
       `ddrive -i socketcand foxglove --ws-port 0` on it, a Foxglove WebSocket client
       (tests/support/foxglove_ws.py, the one tests/socketcand/test_foxglove.py uses)
       subscribed to /ddrive/ODOM_POSE and /ddrive/HEARTBEAT, and beside it a plain
       python-can socketcand client on the same simulator (a process of its own: this script
       with --reader). Per frame: when the WebSocket message arrived at the client minus when
       the python-can client received the frame, both `time.monotonic()` (CLOCK_MONOTONIC,
       one clock for every process on this host); frames and messages are matched by
       message and bus timestamp (the server's log time is the frame's socketcand stamp).

    .venv/bin/python tools/bench/fig18_mcap.py [--quick]
"""
from __future__ import annotations

import math
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
from common import ROOT, SIM, CandumpLog, Ctx, Row, main_for, median, msg_id, percentile, run
from fig15_socketcand import Served, client
from foxglove_ws import Fox  # tests/support (common puts it on sys.path)

DDRIVE = Path(sys.executable).parent / "ddrive"
TOPICS = ("ODOM_POSE", "HEARTBEAT")  # decoded channels: /ddrive/<NAME>
WARM_S = 1.5  # the relay holds its first 1 s of bus time (lockstep detection): skipped
GRACE_S = 1.0  # a frame the reader got in the last GRACE_S of the run is not counted


# ---------------------------------------------------------------------------------- 18a
def replay_frames(ctx: Ctx, seconds: float) -> tuple[list[can.Message], float]:
    """The frames of a bus-free replay that drives (ENABLE, then CMD_VELOCITY 0.3 m/s and
    0.5 rad/s every 20 ms for `seconds`; --truth): its input and its --tx-log, merged by time
    (stable: rx before tx); and the simulated seconds they span."""
    log = CandumpLog()
    log.add(0.0, "SET_STATE", request=1)
    t = 0.1
    while t < seconds:
        log.add(t, "CMD_VELOCITY", linear=0.3, angular=0.5)
        t = round(t + 0.02, 6)
    src, tx = log.write(ctx.path("drive.log")), ctx.path("tx.log")
    run([SIM, "--replay", src, "--speed", "0", "--truth", "--tx-log", tx, "--log", ctx.path("drive.csv")])
    with can.LogReader(src) as a, can.LogReader(tx) as b:
        rx = list(a)
        t0 = rx[0].timestamp  # candump logs of common start at its T0; the tx log at 0
        for m in rx:
            m.timestamp -= t0
        frames = sorted([*rx, *b], key=lambda m: m.timestamp)
    return frames, frames[-1].timestamp - frames[0].timestamp


def write_rates(ctx: Ctx) -> list[Row]:
    from ddrive.mcap_log import write_mcap

    seconds, repeats = (10.0, 3) if ctx.quick else (30.0, 5)
    frames, span = replay_frames(ctx, seconds)
    n = len(frames)
    mcap_s, blf_s = [], []
    mcap_path, blf_path = ctx.path("run.mcap"), ctx.path("run.blf")
    for i in range(repeats):
        for which in (("mcap", "blf") if i % 2 == 0 else ("blf", "mcap")):
            t = time.process_time()
            if which == "mcap":
                written = write_mcap(iter(frames), mcap_path)
                mcap_s.append(time.process_time() - t)
                if written != n:
                    raise RuntimeError(f"write_mcap wrote {written} of {n} frames")
            else:
                with can.Logger(blf_path) as logger:
                    for m in frames:
                        logger.on_message_received(m)
                blf_s.append(time.process_time() - t)
    mcap_rate, blf_rate = n / median(mcap_s), n / median(blf_s)
    bus_rate = n / span
    how = (f"{n} frames: a {span:.0f} s bus-free replay (`ddrive-sim --replay --speed 0 --truth --tx-log`, "
           f"ENABLE then CMD_VELOCITY 0.3 m/s, 0.5 rad/s every 20 ms), input and --tx-log merged by time, "
           f"{bus_rate:.0f} frames/s of bus time; each written {repeats} times by "
           f"`ddrive.mcap_log.write_mcap` (every channel of docs/foxglove.md §1, the writer of `ddrive record "
           f"FILE.mcap`) and by python-can's `can.Logger(FILE.blf)`, alternating which goes first; CPU time "
           f"(`time.process_time`, every thread of the process), median; MCAP "
           f"{', '.join(f'{n / s:,.0f}' for s in mcap_s)} frames/s, .blf {', '.join(f'{n / s:,.0f}' for s in blf_s)} "
           f"frames/s; files {mcap_path.stat().st_size / 1e6:.2f} MB MCAP, {blf_path.stat().st_size / 1e6:.2f} MB "
           f".blf; the MCAP writer keeps up with {mcap_rate / bus_rate:.0f} x this bus's rate")
    return [Row("18a MCAP write rate (`ddrive record FILE.mcap`'s writer) against python-can .blf, CPU time",
                f"{mcap_rate:,.0f} frames/s MCAP, {blf_rate:,.0f} frames/s .blf (.blf {blf_rate / mcap_rate:.1f} x "
                f"faster)", "none (report; issue 27: against .blf)", None, how,
                {"frames": n, "mcap_s": mcap_s, "blf_s": blf_s, "bus_rate": bus_rate})]


# ---------------------------------------------------------------------------------- 18b
def reader(port: int, out: Path) -> int:
    """--reader PORT FILE: a python-can socketcand client on the simulator; until SIGTERM,
    each frame's id, bus stamp (ns) and `time.monotonic()` as recv returned it; then FILE."""
    stop = [False]
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__(0, True))
    got: list[tuple[int, int, float]] = []
    bus = client(port)
    print("ready", flush=True)
    try:
        while not stop[0]:
            try:
                m = bus.recv(timeout=0.1)
            except can.CanError:
                break  # the server closed the connection
            if m is not None:
                got.append((m.arbitration_id, round(m.timestamp * 1e9), time.monotonic()))
    finally:
        bus.shutdown()
    out.write_text("".join(f"{i} {ns} {t!r}\n" for i, ns, t in got))
    return 0


def line_of(p: subprocess.Popen[str], prefix: str, timeout: float) -> str:
    """The first stdout line of `p`, which must start with `prefix`, within `timeout`."""
    assert p.stdout is not None
    r, _, _ = select.select([p.stdout], [], [], timeout)
    line = p.stdout.readline() if r else ""
    if not line.startswith(prefix):
        p.kill()
        _, err = p.communicate(timeout=10)
        raise RuntimeError(f"{' '.join(map(str, p.args))}: no {prefix!r} line ({line!r}): {err.strip()}")
    return line


def ended(p: subprocess.Popen[str] | None, sig: int) -> tuple[str, str]:
    """Stop `p` with `sig` (kill after 20 s); its stdout and stderr."""
    if p is None:
        return "", ""
    if p.poll() is None:
        p.send_signal(sig)
    try:
        return p.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate(timeout=10)


def ms(x: float) -> str:
    return "miss" if math.isinf(x) else f"{x * 1e3:.2f}"


def latency(ctx: Ctx) -> list[Row]:
    measure_s = 5.0 if ctx.quick else 15.0
    names = {msg_id(n): n for n in TOPICS}
    ref_file = ctx.path("reader.txt")
    sim = Served("--speed", "1", "--truth")
    rd = fox_server = None
    fox: Fox | None = None
    arrivals: dict[tuple[str, int], float] = {}
    try:
        rd = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--reader", str(sim.port),
                               str(ref_file)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line_of(rd, "ready", 30)
        fox_server = subprocess.Popen([str(DDRIVE), "-i", "socketcand", "--host", "127.0.0.1", "--port",
                                       str(sim.port), "foxglove", "--ws-port", "0", "-d", "120"], cwd=ROOT,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        url = line_of(fox_server, "foxglove ws://127.0.0.1:", 30).split()[1]
        fox = Fox(url)
        fox.subscribe(*(f"/ddrive/{n}" for n in TOPICS))
        first: int | None = None
        end = time.monotonic() + 30.0  # until the first message, then WARM_S + measure_s + GRACE_S
        while time.monotonic() < end:
            try:
                got = fox.received(end)
            except TimeoutError:
                break
            if got is None:
                continue
            if first is None:
                first = got.log_time_ns
                end = time.monotonic() + WARM_S + measure_s + GRACE_S
            arrivals.setdefault((got.topic.removeprefix("/ddrive/"), got.log_time_ns), got.arrived)
        stopped_at = time.monotonic()
        if first is None:
            raise RuntimeError("no message on " + ", ".join(TOPICS) + " over the WebSocket in 30 s")
    finally:
        if fox is not None:
            fox.ws.close()
        out, err = ended(fox_server, signal.SIGINT)
        _, rd_err = ended(rd, signal.SIGTERM)
        sim.stop()
    if fox_server is not None and fox_server.returncode != 0:
        raise RuntimeError(f"ddrive foxglove: exit {fox_server.returncode}: {err.strip()}")
    if (rd is not None and rd.returncode != 0) or not ref_file.exists():
        raise RuntimeError(f"the python-can reader failed: {rd_err.strip()}")
    # the reader's frames of those messages in the window: after the relay's held first second
    # (bus time), and received at least GRACE_S before the client stopped listening
    start_ns = first + round(WARM_S * 1e9)
    seen: list[tuple[str, int, float]] = []
    for line in ref_file.read_text().splitlines():
        fid, ns, t = line.split()
        name = names.get(int(fid))
        if name is not None and int(ns) >= start_ns and float(t) <= stopped_at - GRACE_S:
            seen.append((name, int(ns), float(t)))
    if not seen:
        raise RuntimeError("the python-can reader received none of " + ", ".join(TOPICS) + " in the window")
    lat = [arrivals[(n, ns)] - t if (n, ns) in arrivals else math.inf for n, ns, t in seen]
    missed = sum(math.isinf(x) for x in lat)
    keys = {(n, ns) for n, ns, _ in seen}
    lo, hi = min(ns for _, ns, _ in seen), max(ns for _, ns, _ in seen)
    extra = sum(1 for (n, ns) in arrivals if lo <= ns <= hi and (n, ns) not in keys)
    per = ", ".join(f"{sum(1 for n, _, _ in seen if n == name)} {name}" for name in TOPICS)
    finite = [x for x in lat if not math.isinf(x)]
    span = max(t for _, _, t in seen) - min(t for _, _, t in seen)
    served = out.strip().splitlines()[-1] if out.strip() else "?"
    p50, p99, worst = percentile(lat, 50), percentile(lat, 99), max(lat)
    how = ("`ddrive-sim --socketcand 0 --speed 1 --truth` (127.0.0.1, a free port), `ddrive -i socketcand "
           "--host 127.0.0.1 --port P foxglove --ws-port 0`; a Foxglove WebSocket client "
           "(tests/support/foxglove_ws.py) subscribed to " + ", ".join(f"/ddrive/{n}" for n in TOPICS) +
           ", and a python-can socketcand client (default options, its own process) on the same simulator. "
           "Per frame: `time.monotonic()` when the client's `recv` returned the WebSocket message minus "
           "`time.monotonic()` when the python-can client's `recv` returned the frame (CLOCK_MONOTONIC, the "
           f"same for both processes), matched by message and socketcand stamp (the server's log time); "
           f"so what the server adds over a bare python-can client: its own client, decoding, every channel "
           f"of docs/foxglove.md §1, the SDK's WebSocket (a negative value: the python-can client's process "
           f"was scheduled after the server's). The frames of those messages the python-can client received "
           f"from {WARM_S:g} s of bus time after the first message's (the relay holds its first 1 s for "
           f"lockstep detection) to {GRACE_S:g} s before the WebSocket client stopped, {span:.1f} s: "
           f"{len(seen)} ({per}); nearest-rank percentiles over all of them, a frame whose message had not "
           f"arrived {GRACE_S:g} s or more later counted as a miss (infinite): {missed} missed; messages the "
           f"python-can client did not see: {extra}; of those that arrived min "
           f"{ms(min(finite)) if finite else '-'}, p90 {ms(percentile(finite, 90)) if finite else '-'} ms; "
           f"server: {served}")
    return [Row("18b live Foxglove server's added latency, CAN frame → WebSocket message: p50 / p99 / max",
                f"{ms(p50)} / {ms(p99)} / {ms(worst)} ms ({len(seen)} frames, {missed} missed)",
                "none (report)", None, how, {"latency": lat, "missed": missed})]


def measure(ctx: Ctx) -> list[Row]:
    return write_rates(ctx) + latency(ctx)


if __name__ == "__main__":
    if "--reader" in sys.argv:
        i = sys.argv.index("--reader")
        sys.exit(reader(int(sys.argv[i + 1]), Path(sys.argv[i + 2])))
    main_for(measure)
