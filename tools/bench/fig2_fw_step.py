"""docs/targets.md figure 2: instructions per firmware control step, x86-64 -O2, telemetry included.

tools/bench/fw_step_bench.c (its own HAL; fw_init, ENABLE, CMD_VELOCITY every 20 ms,
default telemetry) is compiled here with `cc -O2` against build/rel/libfw.a (the
Makefile's -O2 release archive) and run under `valgrind --tool=callgrind` for N and
2N steps, counting only inside fw_step and fw_can_rx_isr (--toggle-collect; the HAL
calls they make are counted, the harness's plant model is not). The figure is
(Ir(2N) - Ir(N)) / N: the steady-state average, with init and the first steps
cancelled out. Instruction counts do not depend on machine load.
"""
from __future__ import annotations

import re
import shutil
import statistics
from pathlib import Path

from common import Ctx, Row, main_for, run

TARGET = 2000
N = 10000


def callgrind_ir(exe: str, steps: int, out: str, toggle: bool = True, check: bool = False) -> int:
    argv = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}"]
    if toggle:
        argv += ["--toggle-collect=fw_step", "--toggle-collect=fw_can_rx_isr"]
    r = run(argv + [exe, str(steps)] + (["check"] if check else []), timeout=300)
    m = re.search(r"Collected\s*:\s*([0-9]+)", r.stderr)
    if not m:
        raise RuntimeError(f"callgrind printed no total:\n{r.stderr}")
    return int(m.group(1))


def top_functions(out: str, n: int = 6) -> list[tuple[str, int]]:
    """Self cost (inlined code included) of the heaviest functions (callgrind_annotate)."""
    if not shutil.which("callgrind_annotate"):
        return []
    r = run(["callgrind_annotate", "--auto=no", out], check=False)
    acc: dict[str, int] = {}
    for line in r.stdout.splitlines():
        m = re.match(r"^\s*([0-9,]+)\s+\([^)]*\)\s+(\S+)", line)
        if m and ":" in m.group(2):
            name = m.group(2).split(":")[-1]  # inlined code (fx.h:f) counts for its function f
            acc[name] = acc.get(name, 0) + int(m.group(1).replace(",", ""))
    return sorted(acc.items(), key=lambda kv: -kv[1])[:n]


def per_step(exe: str, steps: int, out: str) -> list[int]:
    """Instructions of each fw_step call: --dump-after=fw_step writes one profile per call."""
    run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", "--toggle-collect=fw_step",
         "--dump-after=fw_step", exe, str(steps)], timeout=300)
    costs = []
    for k in range(1, steps + 1):
        txt = Path(f"{out}.{k}").read_text()
        m = re.search(r"^summary:\s*([0-9]+)", txt, re.MULTILINE)
        costs.append(int(m.group(1)) if m else 0)
    return costs


def measure(ctx: Ctx) -> list[Row]:
    exe = str(ctx.path("fw_step_bench"))
    cmd = ["cc", "-O2", "-std=c99", "-Wall", "-Wextra", "-D_DEFAULT_SOURCE", "-Ifirmware/include",
           "-Ibuild/gen", "tools/bench/fw_step_bench.c", "build/rel/libfw.a", "-lm", "-o", exe]
    run(cmd)
    check = run([exe, str(N)])  # the harness exits non-zero unless ACTIVE without faults
    a = callgrind_ir(exe, N, str(ctx.path("cg.n.out")))
    b = callgrind_ir(exe, 2 * N, str(ctx.path("cg.2n.out")))
    per = (b - a) / N
    wa = callgrind_ir(exe, N, str(ctx.path("cg.wn.out")), toggle=False)
    wb = callgrind_ir(exe, 2 * N, str(ctx.path("cg.w2n.out")), toggle=False)
    whole = (wb - wa) / N
    top = top_functions(str(ctx.path("cg.2n.out")))
    top_s = ", ".join(f"{name} {ir / (2 * N):.0f}" for name, ir in top) if top else "n/a"
    how = (f"`cc -O2` tools/bench/fw_step_bench.c + build/rel/libfw.a; `valgrind --tool=callgrind "
           f"--toggle-collect=fw_step --toggle-collect=fw_can_rx_isr` for N={N} and 2N steps: "
           f"Ir {a:,} and {b:,}, (2N-N)/N; CMD_VELOCITY every 20 ms, default telemetry "
           f"({check.stdout.split(' tx ')[-1].strip()} frames sent in N steps); whole process incl. "
           f"the harness's double plant model: {whole:,.0f}/step; heaviest (self Ir/step): {top_s}")
    # e2e_mode CHECK (docs/protocol.md "End-to-end protection"): the same run, every
    # CMD_VELOCITY checked (CRC-8 over 7 bytes, counter); the difference is its cost
    ca = callgrind_ir(exe, N, str(ctx.path("cg.cn.out")), check=True)
    cb = callgrind_ir(exe, 2 * N, str(ctx.path("cg.c2n.out")), check=True)
    e2e = (cb - ca) / N - per
    steps = per_step(exe, 200, str(ctx.path("cg.step")))
    worst = max(steps)
    at = steps.index(worst) + 1
    return [Row("2 firmware control step, x86-64 -O2, telemetry included", f"{per:,.0f} instructions/step",
                f"<= {TARGET:,} on average", per <= TARGET, how, {"per_step": per, "whole": whole}),
            Row("2b added cost of E2E checking (e2e_mode CHECK)", f"{e2e:,.1f} instructions/step",
                "none", None,
                f"same harness with `check` (PARAM_REQUEST WRITE e2e_mode CHECK first), N and 2N steps: Ir "
                f"{ca:,} and {cb:,}, (2N-N)/N minus figure 2; one checked CMD_VELOCITY per 20 steps, so "
                f"{e2e * 20:,.0f} instructions per checked frame",
                {"per_step": e2e, "per_frame": e2e * 20}),
            Row("2a heaviest single step (of the first 200)", f"{worst:,} instructions",
                f"none (the target's {TARGET:,} is the average)", None,
                f"same harness, `--toggle-collect=fw_step --dump-after=fw_step` for 200 steps, one profile per "
                f"call: step {at} (t = {at} ms; the odometry telemetry group falls on steps 10, 30, ..., the "
                f"heartbeat group on 1, 101, ..., CMD_VELOCITY arrives before steps 1, 21, ...); median step "
                f"{statistics.median(steps):,.0f}, lightest {min(steps):,}",
                {"steps": steps})]


if __name__ == "__main__":
    main_for(measure)
