"""SPEC §6 figure 1: simulator speed at --speed 0, closed loop, 60 s simulated.

Row 1 (the figure): `ddrive-sim --replay LOG --speed 0 --duration 60`, LOG enabling
the robot and streaming CMD_VELOCITY every 20 ms (replay mode opens no bus: no CAN
traffic, no socket syscalls). Row 2 (for honesty): the same 60 s on the live bus,
`--channel vcan0 --speed 0`, nobody sending (the firmware's telemetry still goes
out, and every step polls the socket). Real-time factor = 60 s / wall time of the
whole process (start-up included), median of the runs.
"""
from __future__ import annotations

import math

from common import SIM, CandumpLog, Ctx, Row, main_for, median, timed_run

DURATION_S = 60.0
TARGET = 1000.0


def make_log(ctx: Ctx) -> str:
    log = CandumpLog()
    log.add(0.0, "SET_STATE", request=1)
    k = 0
    t = 0.02
    while t < DURATION_S:
        log.add(t, "CMD_VELOCITY", linear=round(0.6 * math.sin(k / 40), 3),
                angular=round(1.5 * math.cos(k / 25), 3))
        k += 1
        t = 0.02 + k * 0.02
    return str(log.write(ctx.path("rtf_drive.log")))


def measure(ctx: Ctx) -> list[Row]:
    runs = 3 if ctx.quick else 9
    log = make_log(ctx)
    replay = [SIM, "--replay", log, "--speed", "0", "--duration", f"{DURATION_S:g}"]
    # the start-up baseline: the same process, log and exit, with 1 ms of simulated time
    start = [SIM, "--replay", log, "--speed", "0", "--duration", "0.001"]
    timed_run(replay)  # warm-up (page cache), not counted
    timed_run(start)
    walls, starts = [], []
    for _ in range(runs):  # interleaved, so both see the same machine
        walls.append(timed_run(replay))
        starts.append(timed_run(start))
    whole = median(walls)
    loop = whole - median(starts)
    rtf_loop = DURATION_S / loop if loop > 0 else float("inf")
    rtf_whole = DURATION_S / whole
    rtf = [DURATION_S / w for w in walls]
    rows = [
        Row("1 simulator speed, --speed 0, closed loop, no CAN traffic (replay; loop)",
            f"{rtf_loop:,.0f} x real time", f">= {TARGET:,.0f} x", rtf_loop >= TARGET,
            f"`ddrive-sim --replay drive.log --speed 0 --duration 60` (drive.log: ENABLE + CMD_VELOCITY every "
            f"20 ms, 3000 frames), {runs} runs interleaved with {runs} start-up baseline runs (`--duration 0.001`: "
            f"exec, log parse, exit) after 1 warm-up each; 60 s / (median wall {whole * 1e3:.1f} ms - median "
            f"start-up {median(starts) * 1e3:.1f} ms)",
            {"walls": walls, "starts": starts}),
        Row("1a the same, whole process (start-up included)", f"{rtf_whole:,.0f} x real time", f">= {TARGET:,.0f} x",
            rtf_whole >= TARGET,
            f"60 s / median process wall time of the same {runs} runs (per run {min(rtf):,.0f}..{max(rtf):,.0f} x); "
            f"process start-up is slow in the user-mode Linux guest (page faults go through the UML kernel)"),
    ]

    live = [SIM, "--channel", "vcan0", "--speed", "0", "--duration", f"{DURATION_S:g}"]
    lruns = 3 if ctx.quick else 5
    lw = [timed_run(live, timeout=600) for _ in range(lruns)]
    lr = [DURATION_S / w for w in lw]
    lm = median(lr)
    rows.append(Row("1b the same on the live bus (vcan0, nobody sending)",
                    f"{lm:,.0f} x real time", f"none (SPEC's {TARGET:,.0f} x is without CAN traffic)", None,
                    f"`ddrive-sim --channel vcan0 --speed 0 --duration 60`, robot idle, its telemetry "
                    f"(~250 frames/s of sim time) sent, one non-blocking read() per step; {lruns} runs, "
                    f"median (min {min(lr):,.0f}, max {max(lr):,.0f}); {'below' if lm < TARGET else 'above'} {TARGET:,.0f} x: "
                    f"at least one syscall per 1 ms step, each costly in a user-mode Linux guest",
                    {"rtf": lr}))
    return rows


if __name__ == "__main__":
    main_for(measure)
