"""docs/targets.md figure 1: simulator speed at --speed 0, closed loop, 60 s simulated.

Row 1 (the figure, `measure`): `ddrive-sim --replay LOG --speed 0 --duration 60`, LOG enabling
the robot and streaming CMD_VELOCITY every 20 ms (replay mode opens no bus: no CAN
traffic, no socket syscalls). Row 1b (for honesty, `measure_live`, needs vcan0): the same 60 s on the live bus,
`--channel vcan0 --speed 0`, nobody sending (the firmware's telemetry still goes
out, and every step polls the socket). Real-time factor = 60 s / wall time of the
whole process (start-up included), median of the runs.
"""
from __future__ import annotations

import math

from common import SIM, CandumpLog, Ctx, Row, main_for, median, timed_run

DURATION_S = 60.0
TARGET = 1000.0


def make_log(ctx: Ctx, duration_s: float = DURATION_S) -> str:
    log = CandumpLog()
    log.add(0.0, "SET_STATE", request=1)
    k = 0
    t = 0.02
    while t < duration_s:
        log.add(t, "CMD_VELOCITY", linear=round(0.6 * math.sin(k / 40), 3),
                angular=round(1.5 * math.cos(k / 25), 3))
        k += 1
        t = 0.02 + k * 0.02
    return str(log.write(ctx.path(f"rtf_drive_{duration_s:g}.log")))


def measure(ctx: Ctx) -> list[Row]:
    runs = 3 if ctx.quick else 21
    log = make_log(ctx)
    replay = [SIM, "--replay", log, "--speed", "0", "--duration", f"{DURATION_S:g}"]
    # ten times as long in one process: the start-up (exec, page faults, log parse) amortised
    long_s = 10 * DURATION_S
    long_log = make_log(ctx, long_s)
    longer = [SIM, "--replay", long_log, "--speed", "0", "--duration", f"{long_s:g}"]
    # the start-up alone: the same process and log with 1 ms of simulated time
    start = [SIM, "--replay", log, "--speed", "0", "--duration", "0.001"]
    for argv in (replay, longer, start):
        timed_run(argv)  # warm-up (page cache), not counted
    walls, longs, starts = [], [], []
    for i in range(runs):  # interleaved, so all three see the same machine
        walls.append(timed_run(replay))
        starts.append(timed_run(start))
        if i % 3 == 0:
            longs.append(timed_run(longer))
    whole = median(walls)
    rtf = [DURATION_S / w for w in walls]
    rtf_whole = DURATION_S / whole
    rtf_long = long_s / median(longs)
    rows = [
        Row("1 simulator speed, --speed 0, closed loop, no CAN traffic (replay, 60 s)",
            f"{rtf_whole:,.0f} x real time", f">= {TARGET:,.0f} x", rtf_whole >= TARGET,
            f"`ddrive-sim --replay drive.log --speed 0 --duration 60` (drive.log: ENABLE + CMD_VELOCITY every "
            f"20 ms, 3000 frames; replay opens no bus); {runs} runs after 1 warm-up, median of 60 s / process wall "
            f"time, start-up included (median {whole * 1e3:.1f} ms; per run {min(rtf):,.0f}..{max(rtf):,.0f} x, "
            f"best {DURATION_S / min(walls):,.0f} x); "
            f"start-up alone (`--duration 0.001`, interleaved): median {median(starts) * 1e3:.1f} ms, slow in the "
            f"user-mode Linux guest (every page fault goes through the UML kernel)",
            {"walls": walls, "starts": starts}),
        Row("1a the same for 600 s in one process (start-up amortised)", f"{rtf_long:,.0f} x real time",
            f">= {TARGET:,.0f} x", rtf_long >= TARGET,
            f"`--duration 600` with a 600 s drive log, {len(longs)} runs interleaved with the above, median "
            f"{median(longs) * 1e3:.0f} ms; the loop's own speed, near enough",
            {"walls": longs}),
    ]

    return rows


def measure_live(ctx: Ctx) -> list[Row]:
    """Row 1b: needs vcan0 (run.py runs it through tools/vcan-run when vcan0 is not here)."""
    rows: list[Row] = []
    live = [SIM, "--channel", "vcan0", "--speed", "0", "--duration", f"{DURATION_S:g}"]
    lruns = 3 if ctx.quick else 5
    lw = [timed_run(live, timeout=600) for _ in range(lruns)]
    lr = [DURATION_S / w for w in lw]
    lm = median(lr)
    rows.append(Row("1b the same on the live bus (vcan0, nobody sending)",
                    f"{lm:,.0f} x real time", f"none (the target's {TARGET:,.0f} x is without CAN traffic)", None,
                    f"`ddrive-sim --channel vcan0 --speed 0 --duration 60`, robot idle, its telemetry "
                    f"(~250 frames/s of sim time) sent, one non-blocking read() per step; {lruns} runs, "
                    f"median (min {min(lr):,.0f}, max {max(lr):,.0f}); {'below' if lm < TARGET else 'above'} {TARGET:,.0f} x: "
                    f"at least one syscall per 1 ms step, each costly in a user-mode Linux guest",
                    {"rtf": lr}))
    return rows


if __name__ == "__main__":
    main_for(lambda ctx: measure(ctx) + measure_live(ctx))
