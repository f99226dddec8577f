"""Figure 10: lockstep speed, `ddrive square 1` in simulated time (docs/lockstep.md).

In one run, the wall-clock speed (simulated s / wall s) of `ddrive square 1`:
  10a  against `ddrive-sim --speed 1` (the baseline: the wall clock sets the pace);
  10b  `ddrive --lockstep square 1` against `ddrive-sim --lockstep`, default telemetry;
  10c  the same with telemetry at 10 Hz (odom_period 100 ms).
The lockstep rows are judged on the command's own speed: the line `ddrive --lockstep`
ends with on stderr (simulated time granted / wall time from opening the bus to the end,
docs/lockstep.md "Speed"). They also give the whole process (Python start-up included:
simulated s of the square / process wall s) and the square's loop alone (the same run
through the API in this process, timed with perf_counter). The baseline row is simulated
s / process wall s. Cost per frame = loop wall time / frames on the bus (every frame the
simulator sent, from its --tx-log, plus the host's commands and grants). Needs vcan0
(run.py runs it in the guest where the kernel has none).
"""
from __future__ import annotations

import json
import re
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


SUMMARY = re.compile(r"lockstep: ([0-9.]+) s of simulated time in ([0-9.]+) s of wall time")


def _ddrive(lockstep: bool, *args: str, timeout: float = 600) -> tuple[float, float | None]:
    """(process wall s, the command's own speed from its lockstep line or None)."""
    argv = [str(DDRIVE)] + (["--lockstep"] if lockstep else []) + ["-c", CHANNEL, *args]
    t = time.perf_counter()
    r = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: exit {r.returncode}: {r.stderr.strip()}")
    m = SUMMARY.search(r.stderr)
    if lockstep and m is None:
        raise RuntimeError(f"{' '.join(argv)}: no lockstep line on stderr: {r.stderr.strip()}")
    return wall, (float(m.group(1)) / float(m.group(2)) if m else None)


def cli_run(ctx: Ctx, tag: str, lockstep: bool, odom_ms: int | None) -> tuple[float, float, float | None]:
    """(simulated s, process wall s, the command's own speed) of one `ddrive square 1`."""
    sim, _ = _start(ctx, tag, lockstep)
    try:
        if odom_ms is not None:
            _ddrive(lockstep, "param", "set", "odom_period", str(odom_ms))
        _ddrive(lockstep, "enable")
        out = ctx.path(f"sq-{tag}.json")
        wall, own = _ddrive(lockstep, "square", "1", "--json", str(out))
        return float(json.loads(out.read_text())["seconds"]), wall, own
    finally:
        _stop(sim)


def api_run(ctx: Ctx, tag: str, odom_ms: int | None) -> tuple[float, float, int]:
    """(simulated s, loop wall s, frames on the bus during the loop) of run_square(1 m)
    in lockstep: the simulator's from its --tx-log (stamped in simulated time), the
    host's counted as they are sent."""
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
            sent = [0]
            send = bus.send

            def counting_send(msg: can.Message, timeout: float | None = None) -> None:
                sent[0] += 1
                send(msg, timeout)

            bus.send = counting_send  # type: ignore[method-assign]
            t0_sim = clock.now()
            t = time.perf_counter()
            res = run_square(robot, 1.0)
            wall = time.perf_counter() - t
            t1_sim = clock.now()
    finally:
        _stop(sim)
    with tx.open() as f:
        stamps = [float(line[1:line.index(")")]) for line in f if line.startswith("(")]
    sim_frames = sum(1 for st in stamps if t0_sim <= st < t1_sim)
    return res.seconds, wall, sim_frames + sent[0]


def measure(ctx: Ctx) -> list[Row]:
    runs = 1 if ctx.quick else 3
    rows: list[Row] = []
    base = [cli_run(ctx, f"rt{i}", False, None) for i in range(runs)]
    b_rtf = median([s / w for s, w, _ in base])
    rows.append(Row("10a `ddrive square 1`, simulator at --speed 1 (baseline)", f"{b_rtf:.2f} x real time",
                    "none (the wall clock sets the pace)", None,
                    f"{runs} runs, median of simulated s / process wall s "
                    f"(square {median([s for s, _, _ in base]):.1f} s, process {median([w for _, w, _ in base]):.1f} s, "
                    "Python start-up included)", {"runs": base}))
    for label, odom, target in (("default telemetry", None, TARGET_DEFAULT),
                                ("telemetry at 10 Hz (odom_period 100 ms)", 100, TARGET_10HZ)):
        tag = "def" if odom is None else "10hz"
        cli = [cli_run(ctx, f"ls-{tag}{i}", True, odom) for i in range(runs)]
        api = [api_run(ctx, f"api-{tag}{i}", odom) for i in range(runs)]
        c_rtf = median([s / w for s, w, _ in cli])
        own = median([o for _, _, o in cli if o is not None])
        a_rtf = median([s / w for s, w, _ in api])
        per_frame_us = median([w / n * 1e6 for _, w, n in api])
        frames = median([float(n) for _, _, n in api])
        sim_s = median([s for s, _, _ in api])
        rows.append(Row(f"10{'b' if odom is None else 'c'} `ddrive --lockstep square 1`, {label}",
                        f"{own:.1f} x real time (process {c_rtf:.1f} x, loop alone {a_rtf:.1f} x)",
                        f">= {target:.0f} x", own >= target,
                        f"{runs} runs each, medians: the command's own lockstep line {own:.1f} x; the whole "
                        f"process (Python start-up included) {c_rtf:.1f} x; the square loop alone through "
                        f"the API {a_rtf:.1f} x ({sim_s:.1f} s simulated, {frames:.0f} frames on the bus, "
                        f"{per_frame_us:.0f} us of wall time per frame; goals repeated every cmd_timeout/2)",
                        {"cli": cli, "api": api}))
    return rows


if __name__ == "__main__":
    main_for(measure)
