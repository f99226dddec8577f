"""Figure 17 (docs/targets.md, docs/pil.md): processor in the loop.

17a: closed loop --speed 0 on a 10 s drive replay, the PIL images against the host build in the
     same run (wall clock, median of 3), and the channel's own round trip (--pil-stats' PINGs).
17b: instructions per control step on the M0 and M4 images, per path, over the PIL corpus
     (tests/pil/corpus.py), counted by QEMU's -icount through SysTick (docs/pil.md), against 50 %
     of the 1 ms period under the stated cycle model.
17c: stack high-water mark, flash and RAM per image.
"""
from __future__ import annotations

import csv
import re
import subprocess
import sys
from pathlib import Path

from common import ROOT, SIM, Ctx, Row, main_for, median, msg_id, percentile, rel, run, timed_run

sys.path.insert(0, str(ROOT / "tests" / "pil"))
from corpus import BY_NAME, SCENARIOS, Scenario  # noqa: E402

ELFS = {"M0": ROOT / "build" / "pil-m0" / "ddrive-fw.elf", "M4": ROOT / "build" / "pil-m4" / "ddrive-fw.elf"}
# The cycle model: cycles = CPI x instructions, at the part's clock. ARMv6-M on the M0+: 1 cycle
# for ALU ops, 2 for loads, stores and taken branches, 3 for BL, 1+N for PUSH/POP of N registers
# (Cortex-M0+ TRM, table 3.1): 2.0 is a pessimistic mean for this mix of loads, calls and
# 64-bit helpers, with zero-wait-state flash at 32 MHz. The M4 at 80 MHz: 1.5 (its
# pipeline issues most instructions in one cycle; the rest covers flash wait states behind a
# prefetch/cache such as STM32L4's ART).
MODEL = {"M0": (32e6, 2.0, "Cortex-M0+ at 32 MHz, CPI 2.0"), "M4": (80e6, 1.5, "Cortex-M4 at 80 MHz, CPI 1.5")}
PERIOD_S = 1e-3
SUMMARY = re.compile(r"stack high-water mark (\d+) of (\d+) bytes")
PING = re.compile(r"exchange round trip ([\d.]+) us")


def _replay_args(sc: Scenario, work: Path) -> list[str]:
    log = sc.build().write(work / f"{sc.name}.log")
    args = ["--replay", str(log), "--speed", "0", *sc.args]
    if sc.nvm:
        nvm = work / f"{sc.name}.nvm"
        nvm.unlink(missing_ok=True)
        if sc.nvm == "saved":  # the store the host build leaves after "save"
            run([SIM, *_replay_args(BY_NAME["save"], work)])
            nvm.write_bytes((work / "save.nvm").read_bytes())
        args += ["--nvm", str(nvm)]
    return args


def _frame_steps(log: Path) -> dict[int, list[str]]:
    """Step time (us) -> the ids (hex) of the frames the replay delivers then."""
    out: dict[int, list[str]] = {}
    t0 = None
    for line in log.read_text().splitlines():
        ts, _ch, frame = line.split()[:3]
        t = float(ts.strip("()"))
        t0 = t if t0 is None else t0
        us = -(-round((t - t0) * 1e6) // 1000) * 1000  # the first step at or after it
        out.setdefault(us, []).append(frame.split("#")[0])
    return out


def _pil_run(ctx: Ctx, elf: Path, sc: Scenario) -> tuple[list[tuple[int, int]], dict[int, int], str]:
    """(t_us, instructions) per step, the state at each logged step, and the stderr summary."""
    work = ctx.path(f"{elf.parent.name}-{sc.name}")
    work.mkdir(parents=True, exist_ok=True)
    stats, logp = work / "stats.csv", work / "log.csv"
    r = run([SIM, *_replay_args(sc, work), "--pil", elf, "--pil-stats", stats, "--log", logp], timeout=600)
    steps = []
    with open(stats) as f:
        rd = csv.reader(f)
        next(rd)
        for i, (t, n) in enumerate(rd):
            if i > 0:  # the first line is fw_init, not a control step
                steps.append((int(t), int(n)))
    states = {}
    with open(logp) as f:
        rd = csv.DictReader(f)
        for row in rd:
            states[round(float(row["t"]) * 1e6)] = int(row["state"])
    return steps, states, r.stderr


def _paths(ctx: Ctx, elf: Path) -> tuple[dict[str, list[int]], list[str], tuple[int, str, int]]:
    """Instructions per step by path over the corpus, and the runs' stderr summaries."""
    idle, active, calib = 1, 2, 5
    p: dict[str, list[int]] = {k: [] for k in ("idle", "drive", "goto", "calibration", "checked E2E frame",
                                               "PARAM WRITE", "PARAM SAVE", "whole corpus")}
    notes = []
    worst_at = (0, "", 0)  # (instructions, scenario, t_us) of the corpus' heaviest step
    req = f"{msg_id('PARAM_REQUEST'):03X}"
    for sc in SCENARIOS:
        steps, states, err = _pil_run(ctx, elf, sc)
        notes.append(err.strip())
        work = ctx.path(f"{elf.parent.name}-{sc.name}")
        frames = _frame_steps(work / f"{sc.name}.log")
        prev = None
        for t, n in steps:
            p["whole corpus"].append(n)
            worst_at = max(worst_at, (n, sc.name, t))
            st = states.get(t)
            got = frames.get(t, [])
            if sc.name == "idle" and not got and st == idle:
                p["idle"].append(n)
            elif sc.name in ("drive-watchdog", "wheel-step") and st == active and not any(g == req for g in got):
                p["drive"].append(n)
            elif sc.name == "goto" and st == active:
                p["goto"].append(n)
            elif sc.name == "calibration" and calib in (st, prev):  # and the step that ends it
                p["calibration"].append(n)
            elif sc.name == "e2e" and got and t > 10_000:
                p["checked E2E frame"].append(n)
            if sc.name == "save" and req in got and t in (10_000, 30_000):
                p["PARAM SAVE"].append(n)
            elif req in got and sc.name in ("wheel-step", "save") and t not in (10_000, 30_000):
                p["PARAM WRITE"].append(n)
            prev = st
    return p, notes, worst_at


def _size(elf: Path) -> tuple[int, int, int]:
    out = subprocess.run(["arm-none-eabi-size", "-B", str(elf)], capture_output=True, text=True, check=True).stdout
    text, data, bss = (int(x) for x in out.splitlines()[1].split()[:3])
    return text, data, bss


def measure(ctx: Ctx) -> list[Row]:
    rows: list[Row] = []
    # ---- 17a speed
    work = ctx.path("rtf")
    work.mkdir(parents=True, exist_ok=True)
    drive = BY_NAME["drive-watchdog"]
    log = drive.build()
    t = 2.0
    while t < 10.0:  # 10 s of driving
        log.add(t, "CMD_VELOCITY", linear=0.3, angular=0.5)
        t = round(t + 0.02, 6)
    lp = log.write(work / "drive10.log")
    sim_s = 11.0
    reps = 1 if ctx.quick else 3
    wall = {k: median([timed_run([SIM, "--replay", lp, "--speed", "0", *(["--pil", e] if e else [])])
                       for _ in range(reps)]) for k, e in (("host", None), ("M0", ELFS["M0"]), ("M4", ELFS["M4"]))}
    rtf = {k: sim_s / v for k, v in wall.items()}
    pings = {}
    for k, e in ELFS.items():
        r = run([SIM, "--replay", lp, "--speed", "0", "--duration", "0.01", "--pil", e, "--pil-stats",
                 work / f"ping-{k}.csv"])
        m = PING.search(r.stderr)
        pings[k] = float(m.group(1)) if m else float("nan")
    rows.append(Row("17a PIL closed loop --speed 0 (10 s drive replay)",
                    f"M0 {rtf['M0']:.1f} x, M4 {rtf['M4']:.1f} x real time (host build {rtf['host']:.0f} x)",
                    ">= 50 x", min(rtf["M0"], rtf["M4"]) >= 50.0,
                    f"`ddrive-sim --replay drive10.log --speed 0 [--pil build/pil-m0|m4/ddrive-fw.elf]`, "
                    f"{sim_s:.0f} s simulated, wall clock median of {reps}, side by side in one run; "
                    f"QEMU start included (about 0.1 s)"))
    rows.append(Row("17a PIL exchange round trip per step (the channel alone)",
                    f"M0 {pings['M0']:.1f} us, M4 {pings['M4']:.1f} us", "none (inside 17a's 20 us a step)", None,
                    "--pil-stats: 2000 PING/PONG round trips (a semihosting SYS_WRITE and SYS_READ on each "
                    "side, a pipe each way) before fw_init, mean wall clock"))
    # ---- 17b instructions per step
    for core, elf in ELFS.items():
        hz, cpi, model = MODEL[core]
        budget = 0.5 * PERIOD_S * hz / cpi  # instructions in half a period
        paths, notes, worst_at = _paths(ctx, elf)
        for name, xs in paths.items():
            if not xs:
                rows.append(Row(f"17b {core} instructions per step: {name}", "no steps", "-", False,
                                "the corpus had no step on this path"))
                continue
            mean = sum(xs) / len(xs)
            p99, worst = percentile(xs, 99), max(xs)
            rows.append(Row(f"17b {core} instructions per step: {name}",
                            f"mean {mean:,.0f}, p99 {p99:,}, worst {worst:,} ({len(xs):,} steps); "
                            f"worst {worst * cpi / hz * 1e6:.0f} us"
                            + (f" (at t={worst_at[2] / 1e6:.3f} s of {worst_at[1]})" if name == "whole corpus" else ""),
                            f"worst < 50 % of 1 ms = {budget:,.0f} instructions ({model})",
                            worst < budget,
                            "QEMU -icount (1 instruction = 128 ns virtual), SysTick on that clock read at the "
                            "step's start and end, scaled by a calibration loop of known length (docs/pil.md); "
                            f"corpus tests/pil/corpus.py on {rel(elf)}; fw_init excluded"))
        # ---- 17c stack, flash, RAM
        text, data, bss = _size(elf)
        used = [int(m.group(1)) for n in notes for m in [SUMMARY.search(n)] if m]
        size = [int(m.group(2)) for n in notes for m in [SUMMARY.search(n)] if m]
        rows.append(Row(f"17c {core} PIL image: stack high-water mark, flash, RAM",
                        f"stack {max(used)} of {size[0]} B; flash {text + data:,} B; RAM {data + bss:,} B "
                        f"+ {size[0] + 32:,} B stack",
                        "none (the PIL board's buffers are in RAM; docs/targets.md fig 3 judges the product images)",
                        None,
                        f"stack: the painted stack's high-water mark over the whole corpus; "
                        f"`arm-none-eabi-size {rel(elf)}` (text+data flash, data+bss RAM, of which about 6 KiB "
                        f"are the channel's buffers)"))
    return rows


if __name__ == "__main__":
    main_for(measure)
