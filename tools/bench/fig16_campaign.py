"""Figure 16: campaigns (docs/campaigns.md) on this machine's cores and on Dask.

One bench campaign (a 2 s drive, with and without a battery sag, the robot's mass
dispersed; about 15 ms of simulator per run), in `sample` mode:

- 16a: `ddrive campaign run` of 10,000 runs on every core (`--engine local`), runs per
  second (the CLI's own count, spec checks aside) against the single-process rate (300
  runs, one worker) x cores; target >= 90 %;
- 16b: the Dask engine's per-task overhead: 400 runs in tasks of one run, on a LocalCluster
  of as many single-threaded workers as cores, started before the clock, against the local
  engine on the same 400 runs: (T_dask - T_local) / 400;
- 16c: memory against the number of runs: the peak RSS of the largest process of a
  1,000-run and of the 10,000-run campaign (`getrusage(RUSAGE_CHILDREN)` after each);
  flat when within 10 %.

    .venv/bin/python tools/bench/fig16_campaign.py
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

from common import ROOT, Ctx, Row, main_for

CAMPAIGN_TOML = """
[campaign]
name = "bench"
seed = 15
mode = "sample"
runs = {runs}
{batch}
robots = ["{robot}"]

[dispersion."body.mass_kg"]
dist = "uniform"
min = 3.5
max = 4.5

[[scenario]]
name = "drive"
duration_s = 2.0
frames = [
  {{ t = 0.002, msg = "SET_STATE", request = "ENABLE" }},
  {{ t = 0.01, every = 0.02, until = 1.5, msg = "CMD_VELOCITY", linear = 0.4, angular = 0.5 }},
]

[[fault]]
kind = "none"
[[fault]]
kind = "battery-sag"
at = 1.0
arg = "8.5"

[[expect]]
name = "moved_m"
value = "travel()"
faults = ["none"]
min = 0.3
"""
DDRIVE = Path(sys.executable).parent / "ddrive"


def spec(ctx: Ctx, name: str, runs: int, batch: int | None = None) -> Path:
    p = ctx.path(f"{name}.toml")
    p.write_text(CAMPAIGN_TOML.format(runs=runs, robot=ROOT / "robots" / "default.ini",
                             batch=f"batch = {batch}" if batch else ""))
    return p


#: runs a command and prints the peak RSS (kB) of the largest process of its tree
PEAK_RSS = ("import resource, subprocess, sys; r = subprocess.run(sys.argv[1:]); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr); "
            "sys.exit(r.returncode)")


def cli_run(ctx: Ctx, name: str, runs: int, workers: int) -> tuple[float, float, int]:
    """(runs/s, wall s, peak RSS kB of the largest process) of `ddrive campaign run`."""
    r = subprocess.run([sys.executable, "-c", PEAK_RSS, DDRIVE, "campaign", "run",
                        spec(ctx, name, runs), "-o", ctx.path(name), "--workers", str(workers)],
                       capture_output=True, text=True, check=True)
    m = re.search(r"in ([0-9.]+) s \(([0-9.]+) runs/s\)", r.stdout)
    assert m, r.stdout
    return float(m.group(2)), float(m.group(1)), int(r.stderr.strip().splitlines()[-1])


def overhead(ctx: Ctx, cores: int) -> tuple[float, float, float]:
    """(T_local, T_dask, per-task overhead ms) for 400 one-run tasks."""
    from dask.distributed import LocalCluster
    from ddrive.campaign.engine import run_campaign

    n = 400
    t = time.perf_counter()
    run_campaign(spec(ctx, "ovl", n, batch=1), ctx.path("ovl"), workers=cores)
    t_local = time.perf_counter() - t
    with LocalCluster(n_workers=cores, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None, silence_logs=50) as cluster:
        t = time.perf_counter()
        run_campaign(spec(ctx, "ovd", n, batch=1), ctx.path("ovd"), engine="dask",
                     scheduler=cluster.scheduler_address)
        t_dask = time.perf_counter() - t
    return t_local, t_dask, (t_dask - t_local) / n * 1000


def measure(ctx: Ctx) -> list[Row]:
    cores = os.cpu_count() or 1
    big = 1000 if ctx.quick else 10_000
    rate1, wall1, _ = cli_run(ctx, "one", 300, 1)
    rate_1k, _, rss_1k = cli_run(ctx, "k1", 1000, cores)
    rate_n, wall_n, rss_big = cli_run(ctx, "big", big, cores)
    eff = rate_n / (rate1 * cores)
    t_local, t_dask, per_task = overhead(ctx, cores)
    flat = rss_big <= 1.1 * rss_1k
    return [
        Row(f"16a campaign of {big:,} runs on {cores} cores, runs/s vs single-process x cores",
            f"{rate_n:.1f} runs/s = {eff * 100:.0f} % of {rate1:.1f} x {cores}", ">= 90 %", eff >= 0.9,
            f"`ddrive campaign run bench.toml -o DIR` (local engine, {cores} workers): {big:,} runs "
            f"of a 2 s drive (with/without a battery sag, mass dispersed) in {wall_n:.1f} s; the "
            f"single-process rate from 300 runs with `--workers 1` ({wall1:.1f} s); the 1,000-run "
            f"campaign ran at {rate_1k:.1f} runs/s"),
        Row("16b Dask per-task overhead vs local", f"{per_task:.1f} ms per task", "info", None,
            f"400 one-run tasks: local engine {t_local:.1f} s, Dask LocalCluster ({cores} single-"
            f"threaded workers on 127.0.0.1, started before the clock) {t_dask:.1f} s; a run is "
            f"{1000 * wall1 / 300:.1f} ms, so batches of 50 (the default for large campaigns) "
            f"make it {per_task / 50:.2f} ms per run"),
        Row("16c memory vs number of runs (peak RSS, largest process)",
            f"{rss_1k / 1024:.0f} MiB at 1,000 runs, {rss_big / 1024:.0f} MiB at {big:,}", "flat (<= +10 %)",
            flat, "getrusage(RUSAGE_CHILDREN).ru_maxrss after each `ddrive campaign run`: the "
            "campaign process writes each batch's rows to Parquet and keeps only counts"),
    ]


if __name__ == "__main__":
    main_for(measure)
