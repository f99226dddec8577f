"""Issue 3's figure (no target in docs/targets.md): the plant's cost per simulated millisecond.

tools/bench/plant_bench.c steps sim/plant.c in 1 ms calls (straight, arc, spin,
reversal), built -O2 like build/rel; median of 7 runs of 20 s simulated time.
"""
from __future__ import annotations

import re

from common import Ctx, Row, main_for, run


def measure(ctx: Ctx) -> list[Row]:
    exe = str(ctx.path("plant_bench"))
    run(["cc", "-std=c99", "-O2", "-D_DEFAULT_SOURCE", "-D_POSIX_C_SOURCE=200809L", "-Isim",
         "-Ifirmware/include", "-Ibuild/gen", "tools/bench/plant_bench.c", "sim/plant.c",
         "sim/plant_rough.c", "sim/robot.c", "build/gen/default_robot.c",
         "-linih", "-lm", "-o", exe], timeout=120)
    rows = []
    for ind in ("0.001", "0"):
        runs, secs = ("3", "5") if ctx.quick else ("7", "20")
        out = run([exe, runs, secs, ind], timeout=300).stdout
        m = re.search(r"median (\S+) ns per simulated ms \(min (\S+), max (\S+)", out)
        if not m:
            rows.append(Row(f"9 plant cost per simulated ms, L = {ind} H", "no figure printed", "none",
                            None, "tools/bench/plant_bench.c printed no median"))
            continue
        rows.append(Row(f"9 plant cost per simulated ms (issue 3), L = {ind} H", f"{m.group(1)} ns",
                        "none (the whole loop must reach 1,000 x real time)", None,
                        f"`plant_bench {runs} {secs} {ind}` (tools/bench/plant_bench.c, -O2): {runs} runs of "
                        f"{secs} s simulated in 1 ms plant_step calls, median; min {m.group(2)}, "
                        f"max {m.group(3)} ns"))
    return rows


if __name__ == "__main__":
    main_for(measure)
