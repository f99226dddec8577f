"""Figure 10: lockstep speed, `ddrive square 1` in simulated time (docs/lockstep.md).

In one run, the wall-clock speed (simulated s / wall s) of `ddrive square 1`:
  10a  against `ddrive-sim --speed 1` (the baseline: the wall clock sets the pace);
  10b  `ddrive --lockstep square 1` against `ddrive-sim --lockstep`, default telemetry;
  10c  the same with telemetry at 10 Hz (odom_period 100 ms).
Simulated seconds are the square's own duration (its --json `seconds`, on the clock it
ran on); wall seconds are the whole `ddrive square` process, Python start-up included,
and, for the lockstep rows, also the square's loop alone (the same run through the API
in this process, timed with perf_counter). Cost per frame = loop wall time / frames on
the bus (every frame the simulator sent, from its --tx-log, plus the host's commands and
grants). Needs vcan0 (run.py runs it in the guest where the kernel has none).
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from common import CHANNEL, ROOT, SIM, Ctx, Row, main_for, median

DDRIVE = Path(sys.executable).parent / "ddrive"
TARGET_DEFAULT = 20.0
TARGET_10HZ = 100.0


def _start(ctx: Ctx, tag: str, lockstep: bool) -> tuple[subprocess.Popen[str], Path]:
    tx = ctx.path(f"tx-{tag}.log")
    argv = [str(SIM), "--channel", CHANNEL, "--truth", "--nvm", str(ctx.path(f"nvm-{tag}.bin")),
            "--tx-log", str(tx)] + (["--lockstep"] if lockstep else [])
    sim = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if lockstep:
        assert sim.stdout is not None
        if "waiting for SIM_STEP" not in sim.stdout.readline():
            raise RuntimeError(f"ddrive-sim --lockstep did not start: {sim.stderr.read() if sim.stderr else ''}")
    else:
        time.sleep(0.5)  # its socket is bound well before the first `ddrive` heartbeat wait ends
    return sim, tx


def _stop(sim: subprocess.Popen[str]) -> None:
    sim.terminate()
    sim.wait(30)
    for f in (sim.stdout, sim.stderr):
        if f:
            f.close()


def _ddrive(lockstep: bool, *args: str, timeout: float = 600) -> float:
    argv = [str(DDRIVE)] + (["--lockstep"] if lockstep else []) + ["-c", CHANNEL, *args]
    t = time.perf_counter()
    r = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: exit {r.returncode}: {r.stderr.strip()}")
    return time.perf_counter() - t


def cli_run(ctx: Ctx, tag: str, lockstep: bool, odom_ms: int | None) -> tuple[float, float]:
    """(simulated s, process wall s) of one `ddrive square 1`."""
    sim, _ = _start(ctx, tag, lockstep)
    try:
        if odom_ms is not None:
            _ddrive(lockstep, "param", "set", "odom_period", str(odom_ms))
        _ddrive(lockstep, "enable")
        out = ctx.path(f"sq-{tag}.json")
        wall = _ddrive(lockstep, "square", "1", "--json", str(out))
        return float(json.loads(out.read_text())["seconds"]), wall
    finally:
        _stop(sim)


def api_run(ctx: Ctx, tag: str, odom_ms: int | None) -> tuple[float, float, int]:
    """(simulated s, loop wall s, frames on the bus) of run_square(1 m) in lockstep."""
    import can
    import ddrive
    from ddrive.square import run_square

    sim, tx = _start(ctx, tag, True)
    try:
        with can.Bus(interface="socketcan", channel=CHANNEL) as bus, \
                ddrive.SimClock(bus) as clock, ddrive.Robot(bus, clock=clock) as robot:
            if odom_ms is not None:
                robot.param_set("odom_period", odom_ms)
            robot.enable()
            grants0 = clock.grants
            t = time.perf_counter()
            res = run_square(robot, 1.0)
            wall = time.perf_counter() - t
            grants = clock.grants - grants0
    finally:
        _stop(sim)
    sim_frames = sum(1 for _ in tx.read_text().splitlines())
    host_frames = 2 * grants  # one CMD_VELOCITY and one SIM_STEP a tick
    return res.seconds, wall, sim_frames + host_frames


def measure(ctx: Ctx) -> list[Row]:
    runs = 1 if ctx.quick else 3
    rows: list[Row] = []
    base = [cli_run(ctx, f"rt{i}", False, None) for i in range(runs)]
    b_rtf = median([s / w for s, w in base])
    rows.append(Row("10a `ddrive square 1`, simulator at --speed 1 (baseline)", f"{b_rtf:.2f} x real time",
                    "none (the wall clock sets the pace)", None,
                    f"{runs} runs, median of simulated s / process wall s "
                    f"(square {median([s for s, _ in base]):.1f} s, process {median([w for _, w in base]):.1f} s, "
                    "Python start-up included)", {"runs": base}))
    for label, odom, target in (("default telemetry", None, TARGET_DEFAULT),
                                ("telemetry at 10 Hz (odom_period 100 ms)", 100, TARGET_10HZ)):
        tag = "def" if odom is None else "10hz"
        cli = [cli_run(ctx, f"ls-{tag}{i}", True, odom) for i in range(runs)]
        api = [api_run(ctx, f"api-{tag}{i}", odom) for i in range(runs)]
        c_rtf = median([s / w for s, w in cli])
        a_rtf = median([s / w for s, w, _ in api])
        per_frame_us = median([w / n * 1e6 for _, w, n in api])
        frames = median([float(n) for _, _, n in api])
        sim_s = median([s for s, _, _ in api])
        rows.append(Row(f"10{'b' if odom is None else 'c'} `ddrive --lockstep square 1`, {label}",
                        f"{c_rtf:.1f} x real time (loop alone {a_rtf:.1f} x)", f">= {target:.0f} x",
                        c_rtf >= target,
                        f"{runs} runs each, medians: whole `ddrive --lockstep square 1` process (start-up "
                        f"included) {c_rtf:.1f} x; the square loop alone through the API {a_rtf:.1f} x "
                        f"({sim_s:.1f} s simulated, {frames:.0f} frames on the bus, {per_frame_us:.0f} us of wall "
                        f"time per frame, one 20 ms grant per 50 Hz command tick)",
                        {"cli": cli, "api": api}))
    return rows


if __name__ == "__main__":
    main_for(measure)
