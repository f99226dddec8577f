"""Shared helpers for the benchmark scripts of docs/targets.md (tools/bench/fig*.py).

Each figure script has `measure(ctx) -> list[Row]` and can also be run on its
own (`python tools/bench/figN_*.py`); tools/bench/run.py runs them all and
writes docs/benchmarks.md. Frames for `--replay` logs are built here with
cantools from proto/ddrive.dbc, so no id, scale or layout is written twice.
"""
from __future__ import annotations

import csv
import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import cantools

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "build" / "rel" / "ddrive-sim"
sys.path.insert(0, str(ROOT / "tests" / "support"))  # the candump -L helper the tests use
import candump

DBC = ROOT / "proto" / "ddrive.dbc"
DB = cast("cantools.database.can.Database", cantools.database.load_file(str(DBC)))
MSG = {m.name: m for m in DB.messages}
CHANNEL = os.environ.get("DDRIVE_CHANNEL", "vcan0")
T0 = 1700000000.0  # arbitrary epoch for candump logs (replay times are relative to the first frame)


@dataclass
class Row:
    """One line of the benchmark table."""

    figure: str
    value: str
    target: str
    ok: bool | None  # None: informational, no target applies
    how: str
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        return "info" if self.ok is None else ("pass" if self.ok else "MISS")


@dataclass
class Ctx:
    """Where a run keeps its scratch files and what it can use."""

    work: Path
    quick: bool = False  # fewer repetitions (for trying a script by hand)

    def path(self, name: str) -> Path:
        return self.work / name


def msg_id(name: str, node: int = 1) -> int:
    return (node << 5) | (MSG[name].frame_id & 0x1F)


_E2E_COUNTERS: dict[str, int] = {}


def encode(name: str, **signals: Any) -> bytes:
    """Node 1's payload of `name`; a protected message (docs/protocol.md, end-to-end
    protection) with the next alive counter of its kind and its CRC, as the host tool."""
    m = MSG[name]
    if not m.signals:
        return b""
    if not any(s.name == "e2e_crc" for s in m.signals):
        if any(s.name == "e2e_counter" for s in m.signals):  # CMD_GOTO: the counter alone
            counter = _E2E_COUNTERS.get(name, 0)
            _E2E_COUNTERS[name] = (counter + 1) & 0x0F
            return m.encode({**signals, "e2e_counter": counter})
        return m.encode(signals)
    from ddrive.dbc import e2e_crc  # the project venv's

    counter = _E2E_COUNTERS.get(name, 0)
    _E2E_COUNTERS[name] = (counter + 1) & 0x0F
    data = m.encode({**signals, "e2e_counter": counter, "e2e_crc": 0})
    return data[:-1] + bytes((e2e_crc(msg_id(name), data),))


def index_choices() -> dict[int, str]:
    """PARAM_REQUEST's index value table: index -> parameter name."""
    choices: dict[Any, Any] = dict(MSG["PARAM_REQUEST"].get_signal_by_name("index").choices or {})
    return {int(k): str(v) for k, v in choices.items()}


def param_index(name: str) -> int:
    choices = index_choices()
    return next(k for k, v in choices.items() if str(v) == name)


def param_write(name: str, value: float) -> tuple[int, bytes]:
    """(id, data) of a PARAM_REQUEST WRITE of `name` = value (physical units)."""
    data = MSG["PARAM_REQUEST"].encode({"op": 1, "index": param_index(name), f"value_{name}": value})
    return msg_id("PARAM_REQUEST"), data


class CandumpLog:
    """A candump -L format log built in simulated time (seconds from 0)."""

    def __init__(self) -> None:
        self.lines: list[tuple[float, int, bytes]] = []

    def add(self, t_s: float, name: str, **signals: Any) -> None:
        self.add_raw(t_s, msg_id(name), encode(name, **signals))

    def add_raw(self, t_s: float, frame_id: int, data: bytes) -> None:
        self.lines.append((t_s, frame_id, data))

    def write(self, path: Path) -> Path:
        # stable sort: frames at the same time keep the order they were added in
        rows = sorted(self.lines, key=lambda x: x[0])
        # whole microseconds, so the times are exact (tests/support/candump.py)
        return candump.write(path, [((int(T0) * 1_000_000 + round(t * 1e6)) / 1e6, fid, data)
                                    for t, fid, data in rows])


def wheel_step_log(target_rad_s: float, t_step: float, end: float,
                   pre: list[tuple[int, bytes]] | None = None) -> CandumpLog:
    """The wheel-speed step of figures 6 and 11: PARAM WRITE max_linear_accel 0,
    max_angular_accel 0 (no limit) and odom_period 1 ms (a --log row every 1 ms), the frames
    `pre` (id, data), ENABLE, then CMD_WHEELS every 20 ms: 0/0 until `t_step`, then
    `target_rad_s` on both wheels until `end`."""
    log = CandumpLog()
    for i, (name, v) in enumerate((("max_linear_accel", 0.0), ("max_angular_accel", 0.0), ("odom_period", 1))):
        log.add_raw(0.001 * i, *param_write(name, v))
    for i, frame in enumerate(pre or []):
        log.add_raw(0.004 + 0.001 * i, *frame)
    log.add(0.010, "SET_STATE", request=1)
    t = 0.02
    while t < end:
        w = target_rad_s if t >= t_step - 1e-9 else 0.0
        log.add(t, "CMD_WHEELS", left=w, right=w)
        t = round(t + 0.02, 6)
    return log


def crossing(t: list[float], y: list[float], level: float, start: int) -> float | None:
    """When `y` (sampled at `t`) first rises through `level` at or after sample `start`,
    interpolated linearly between the samples; None if it does not."""
    for i in range(max(start, 1), len(y)):
        if y[i - 1] < level <= y[i]:
            return t[i - 1] + (level - y[i - 1]) * (t[i] - t[i - 1]) / (y[i] - y[i - 1])
    return None


def run(argv: list[Any], timeout: float = 120, check: bool = True, **kw: Any) -> subprocess.CompletedProcess:
    argv = [str(a) for a in argv]
    r = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=timeout, check=False, **kw)
    if check and r.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: exit {r.returncode}\n{r.stdout}\n{r.stderr}")
    return r


def timed_run(argv: list[Any], timeout: float = 120) -> float:
    """Wall-clock seconds of one run (process start to exit)."""
    argv = [str(a) for a in argv]
    t = time.perf_counter()
    r = subprocess.run(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                       timeout=timeout, check=False)
    dt = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: exit {r.returncode}: {r.stderr}")
    return dt


def read_csv(path: Path) -> dict[str, list[float]]:
    """The --log CSV as columns of floats."""
    with open(path, newline="") as f:
        rd = csv.reader(f)
        header = next(rd)
        cols: list[list[float]] = [[] for _ in header]
        for row in rd:
            for c, v in zip(cols, row):
                c.append(float(v))
    return dict(zip(header, cols))


def median(xs: list[float]) -> float:
    return statistics.median(xs)


def percentile(xs: list[float], p: float) -> float:
    """Nearest-rank percentile (p in 0..100) of xs."""
    s = sorted(xs)
    k = max(0, min(len(s) - 1, int(-(-p * len(s) // 100)) - 1))
    return s[k]


def rel(p: Path) -> str:
    try:
        return str(p.relative_to(ROOT))
    except ValueError:
        return str(p)


def main_for(measure: Any) -> None:
    """Run one figure script on its own: print its rows."""
    import tempfile

    quick = "--quick" in sys.argv
    with tempfile.TemporaryDirectory(prefix="ddrive-bench-") as d:
        for r in measure(Ctx(Path(d), quick=quick)):
            print(f"{r.figure}: {r.value}  (target {r.target}) {r.verdict}\n    {r.how}")
