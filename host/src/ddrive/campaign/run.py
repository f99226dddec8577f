"""One campaign run: files, ``ddrive-sim``, and its verdict as one result row.

A run writes its robot file and scenario log into a folder, runs

    ddrive-sim --robot robot.ini --replay scenario.log --speed 0 --duration D --seed S
               --log run.csv --tx-log tx.log [--fault KIND@T[+D][:ARG]]

bus-free, then judges what it logged: the spec's expectations, the safety invariants and,
when a fault was injected, the fault measures (docs/campaigns.md §4-§6). Whatever happens to
the simulator (an exit status, a signal, a hang past the run's timeout) the run is a row.
"""

from __future__ import annotations

import hashlib
import math
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .spec import INVARIANTS, RunPlan

#: A wheel or the body counts as moving above these (fault_stop_ms): m/s and rad/s.
MOVING_M_S = 0.005
MOVING_RAD_S = 0.02
#: How long after CLEAR_FAULTS its proof pulse may drive a wheel in FAULT (docs/protocol.md
#: §10: at most 200 ms of test and as long again braking, 400 ms in all) plus one log period.
PROOF_WINDOW_S = 0.65
FILES = ("robot.ini", "scenario.log", "run.csv", "tx.log")
#: Seconds a host script's process gets to clean up after SIGTERM (its timeout).
STOP_GRACE_S = 20.0


def sim_path() -> Path:
    """``$DDRIVE_SIM``, else the checkout's ``build/rel/ddrive-sim`` (as ``ddrive configure``)."""
    from ..configure import _sim

    return _sim()


def sim_argv(plan: RunPlan, sim: str = "ddrive-sim") -> list[str]:
    if plan.script is not None:
        from .hostscript import sim_args

        return [sim, "--lockstep", "--channel", "vcan0", "--socketcand", "0", *sim_args(plan)]
    argv = [
        sim,
        "--robot",
        "robot.ini",
        "--replay",
        "scenario.log",
        "--speed",
        "0",
        "--duration",
        f"{plan.duration_s:g}",
        "--seed",
        str(plan.seed),
        "--log",
        "run.csv",
        "--tx-log",
        "tx.log",
    ]
    if plan.fault_arg is not None:
        argv += ["--fault", plan.fault_arg]
    return argv


def execute(plan: RunPlan, folder: Path | None = None) -> dict[str, Any]:
    """Run ``plan``; its files stay in ``folder`` if given, else in a scratch folder that is
    removed. Returns the row (never raises for what the run does)."""
    wall0 = time.perf_counter()
    scratch = folder is None
    work = Path(tempfile.mkdtemp(prefix=f"ddrive-run{plan.run_id}-")) if folder is None else folder
    work.mkdir(parents=True, exist_ok=True)
    row: dict[str, Any] = base_row(plan)
    try:
        row.update(_execute(plan, work))
    except Exception as exc:  # a run is a row, whatever goes wrong in it
        row.update(verdict="error", error=f"{type(exc).__name__}: {exc}")
    finally:
        if scratch:
            shutil.rmtree(work, ignore_errors=True)
    row["wall_s"] = time.perf_counter() - wall0
    return row


def base_row(plan: RunPlan) -> dict[str, Any]:
    row: dict[str, Any] = {
        "run_id": plan.run_id,
        "scenario": plan.scenario,
        "robot": plan.robot,
        "fault": "none" if plan.fault_arg is None else plan.fault_arg,
        "fault_kind": plan.fault_kind,
        "fault_t": None if math.isinf(plan.fault_t) else plan.fault_t,
        "seed": plan.seed,
        "sim_args": " ".join(sim_argv(plan)[1:]),
        "verdict": "error",
        "failed": "",
        "error": "",
        "csv_sha256": "",
    }
    for k, v in plan.drawn.items():
        row[f"d.{k}"] = v
    return row


def _execute(plan: RunPlan, work: Path) -> dict[str, Any]:
    from .frames import write_log

    (work / "robot.ini").write_text(plan.robot_text)
    if plan.script is not None:
        return _execute_script(plan, work)
    frames = plan.frames
    stage: dict[str, float] = {}
    if plan.umbmark is not None:
        from .umbmark_stage import run_stage

        try:
            pre, stage = run_stage(
                plan.umbmark,
                work / "robot.ini",
                plan.seed,
                work / "umbmark",
                sim_path(),
                plan.timeout_s,
            )
        except subprocess.TimeoutExpired:
            return {
                "verdict": "error",
                "error": f"timeout: an UMBmark square ran past {plan.timeout_s:g} s",
            }
        except (subprocess.CalledProcessError, RuntimeError) as exc:
            return {"verdict": "error", "error": f"umbmark stage: {exc}"}
        frames = pre + frames
    write_log(work / "scenario.log", frames)
    argv = sim_argv(plan, str(sim_path()))
    try:
        # a session of its own: a Ctrl-C at the terminal ends the campaign, not its runs
        # (a simulator ended by SIGINT exits 0, and its truncated run must not be judged)
        r = subprocess.run(
            argv,
            cwd=work,
            capture_output=True,
            text=True,
            timeout=plan.timeout_s,
            check=False,
            start_new_session=True,
        )
    except subprocess.TimeoutExpired:
        return {"verdict": "error", "error": f"timeout: ddrive-sim ran past {plan.timeout_s:g} s"}
    if r.returncode != 0:
        if r.returncode < 0:
            import signal

            why = f"ddrive-sim killed by {signal.Signals(-r.returncode).name}"
        else:
            last = r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""
            why = f"ddrive-sim exit {r.returncode}: {last}"
        return {"verdict": "error", "error": why}
    return judge_run(plan, work, stage)


def _execute_script(plan: RunPlan, work: Path) -> dict[str, Any]:
    """A host-script run: ``python -m ddrive.campaign.hostscript`` in a session of its own
    (it starts the simulator); past the timeout it gets SIGTERM (the function is interrupted,
    the Robot closed, the simulator stopped), then SIGKILL for the whole session."""
    import contextlib
    import json
    import os
    import pickle
    import signal
    import sys

    from .hostscript import HOST_LOG, PLAN, RESULT, frames_sent

    (work / PLAN).write_bytes(pickle.dumps(plan))
    for f in (RESULT, HOST_LOG, "run.csv", "tx.log"):
        (work / f).unlink(missing_ok=True)
    p = subprocess.Popen(
        [sys.executable, "-m", "ddrive.campaign.hostscript", str(work)],
        cwd=work,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    timed_out = False
    try:
        _out, err = p.communicate(timeout=plan.timeout_s)
    except subprocess.TimeoutExpired:
        timed_out = True
        p.send_signal(signal.SIGTERM)
        try:
            _out, err = p.communicate(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            p.kill()
            _out, err = p.communicate()
    finally:
        # whatever is left of the session (a simulator its host left behind)
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(p.pid, signal.SIGKILL)
    if timed_out:
        why = f"timeout: the host script ran past {plan.timeout_s:g} s"
        return {"verdict": "error", "error": why}
    if not (work / RESULT).exists():
        last = err.strip().splitlines()[-1] if err.strip() else f"exit {p.returncode}"
        return {"verdict": "error", "error": f"host script: {last}"}
    res = json.loads((work / RESULT).read_text())
    if "error" in res:
        return {"verdict": "error", "error": f"host script: {res['error']}"}
    values = res.get("values", {})
    extra = {"script_values": json.dumps(values, sort_keys=True)}
    return judge_run(plan, work, extra, frames_sent(work / HOST_LOG), values, res["end_s"])


def judge_run(
    plan: RunPlan,
    work: Path,
    stage: dict[str, Any],
    frames: list[tuple[float, str, dict[str, Any]]] | None = None,
    values: dict[str, float] | None = None,
    duration: float | None = None,
) -> dict[str, Any]:
    """The row's verdict from what the simulator logged (``run.csv``, ``tx.log``):
    expectations, invariants, fault measures. ``frames``: what the host sent (default the
    plan's), ``values``: what a host script returned (``result()``)."""
    raw = (work / "run.csv").read_bytes()
    logs = Logs(raw, work / "tx.log", plan, frames, values, duration)
    out: dict[str, Any] = {"csv_sha256": hashlib.sha256(raw).hexdigest(), **stage}
    failed: list[str] = []
    for e in plan.expectations:
        try:
            v = logs.evaluate(e.value)
            ok = judge(v, e.lo, e.hi, e.required)
        except Exception as exc:
            return {**out, "verdict": "error", "error": f"{e.name}: {type(exc).__name__}: {exc}"}
        out[f"e.{e.name}"], out[f"ok.{e.name}"] = v, ok
        if not ok:
            failed.append(e.name)
    for name in plan.invariants:
        v, bound = getattr(logs, name)()
        ok = v <= bound
        out[f"e.{name}"], out[f"ok.{name}"] = v, ok
        if not ok:
            failed.append(name)
    if plan.fault_arg is not None:
        out.update(logs.fault_measures())
    out["verdict"] = "fail" if failed else "pass"
    out["failed"] = ",".join(failed)
    return out


def judge(v: float, lo: float | None, hi: float | None, required: bool) -> bool:
    if math.isnan(v):
        return False
    if math.isinf(v) and required:
        return False
    return (lo is None or v >= lo) and (hi is None or v <= hi)


@dataclass
class Series:
    t: Any  # numpy arrays
    v: Any


class Logs:
    """What one run logged, as series by name, and the functions expectations call."""

    def __init__(
        self,
        csv_bytes: bytes,
        tx_log: Path,
        plan: RunPlan,
        frames: list[tuple[float, str, dict[str, Any]]] | None = None,
        values: dict[str, float] | None = None,
        duration: float | None = None,
    ) -> None:
        import numpy as np

        from ..dbc import Protocol

        self.np = np
        self.plan = plan
        self.proto = Protocol.load()
        header, _, body = csv_bytes.partition(b"\n")
        self.columns = header.decode().strip().split(",")
        data = (
            np.loadtxt(io_bytes(body), delimiter=",", ndmin=2)
            if body.strip()
            else np.zeros((0, len(self.columns)))
        )
        self.col = {c: data[:, i] for i, c in enumerate(self.columns)}
        self.t = self.col["t"]
        self.tx_log = tx_log
        self._tx: dict[str, Series] | None = None
        frames = plan.frames if frames is None else frames
        self.values = values or {}
        self.duration = plan.duration_s if duration is None else duration
        self.clears = sorted(t for t, m, _ in frames if m == "CLEAR_FAULTS")
        self.estops = sorted(t for t, m, _ in frames if m in ("ESTOP", "ESTOP_BROADCAST"))
        st = self.proto.choices("HEARTBEAT", "state")
        self.state_no = {v: k for k, v in st.items()}
        self.state_name = st

    # ------------------------------------------------------------------ series
    def series(self, name: str) -> Series:
        if name in self.col:
            return Series(self.t, self.col[name])
        if self._tx is None:
            self._tx = self._read_tx()
        if name not in self._tx:
            return Series(self.np.zeros(0), self.np.zeros(0))
        return self._tx[name]

    def _read_tx(self) -> dict[str, Series]:
        """Decode the tx-log frames of the messages the expectations name (only those)."""
        wanted = {
            m for e in self.plan.expectations for m in re.findall(r"([A-Z][A-Z_]+)\.\w+", e.value)
        }
        if any("goal_time" in e.value for e in self.plan.expectations):
            wanted.add("GOAL_STATUS")
        ids = {}
        for name in wanted:
            try:
                ids[f"{self.proto.frame_id(name, 1):03X}"] = self.proto.message(name)
            except Exception:
                continue
        rows: dict[str, tuple[list[float], list[float]]] = {}
        t0: float | None = None
        with self.tx_log.open() as f:
            for line in f:
                parts = line.split()
                if len(parts) < 3:
                    continue
                fid, _, data = parts[2].partition("#")
                if t0 is None:
                    t0 = 0.0
                msg = ids.get(fid)
                if msg is None:
                    continue
                t = float(parts[0].strip("()"))
                dec: Any = msg.decode(bytes.fromhex(data), decode_choices=False)
                for k, v in dec.items():
                    ts, vs = rows.setdefault(f"{msg.name}.{k}", ([], []))
                    ts.append(t)
                    vs.append(float(v))
        np = self.np
        return {k: Series(np.array(ts), np.array(vs)) for k, (ts, vs) in rows.items()}

    def code(self, name: str, value: Any) -> float:
        """A value to compare with signal ``name``: a number, or one of its choice names."""
        if not isinstance(value, str):
            return float(value)
        msg, sig = ("HEARTBEAT", name) if "." not in name else name.split(".", 1)
        if msg == "HEARTBEAT" and sig not in ("state", "faults", "warnings"):
            raise ValueError(f"{name} has no named values")
        by_name = {v: k for k, v in self.proto.choices(msg, sig).items()}
        return float(sum(by_name[p.strip()] for p in value.split("|")))

    # ------------------------------------------------------------------ functions
    def evaluate(self, text: str) -> float:
        np = self.np

        def window(s: Series, t0: float, t1: float) -> Any:
            return (s.t >= t0) & (s.t <= t1)

        def final(name: str) -> float:
            s = self.series(name)
            return float(s.v[-1]) if len(s.v) else math.nan

        def initial(name: str) -> float:
            s = self.series(name)
            return float(s.v[0]) if len(s.v) else math.nan

        def maxv(name: str, t0: float = -math.inf, t1: float = math.inf) -> float:
            s = self.series(name)
            w = s.v[window(s, t0, t1)]
            return float(w.max()) if len(w) else math.nan

        def minv(name: str, t0: float = -math.inf, t1: float = math.inf) -> float:
            s = self.series(name)
            w = s.v[window(s, t0, t1)]
            return float(w.min()) if len(w) else math.nan

        def peak(name: str, t0: float = -math.inf, t1: float = math.inf) -> float:
            s = self.series(name)
            w = np.abs(s.v[window(s, t0, t1)])
            return float(w.max()) if len(w) else math.nan

        def mean(name: str, t0: float = -math.inf, t1: float = math.inf) -> float:
            s = self.series(name)
            w = s.v[window(s, t0, t1)]
            return float(w.mean()) if len(w) else math.nan

        def at(name: str, t: float) -> float:
            s = self.series(name)
            i = int(np.searchsorted(s.t, t, side="right")) - 1
            return float(s.v[i]) if i >= 0 else math.nan

        def first(name: str, value: Any, after: float = -math.inf) -> float:
            s = self.series(name)
            hit = np.nonzero((s.v == self.code(name, value)) & (s.t >= after))[0]
            return float(s.t[hit[0]]) if len(hit) else math.inf

        def last_time(name: str, value: Any) -> float:
            s = self.series(name)
            hit = np.nonzero(s.v == self.code(name, value))[0]
            return float(s.t[hit[-1]]) if len(hit) else -math.inf

        def first_bits(name: str, mask: Any = None, after: float = -math.inf) -> float:
            s = self.series(name)
            m = int(self.code(name, mask)) if mask is not None else -1
            hit = np.nonzero(((s.v.astype(np.int64) & m) != 0) & (s.t >= after))[0]
            return float(s.t[hit[0]]) if len(hit) else math.inf

        def count(name: str, value: Any, after: float = -math.inf) -> float:
            s = self.series(name)
            return float(np.count_nonzero((s.v == self.code(name, value)) & (s.t >= after)))

        def goal_time(goal_id: int, status: str = "REACHED") -> float:
            ids = self.series("GOAL_STATUS.goal_id")
            st = self.series("GOAL_STATUS.status")
            hit = np.nonzero(
                (ids.v == goal_id) & (st.v == self.code("GOAL_STATUS.status", status))
            )[0]
            return float(ids.t[hit[0]]) if len(hit) else math.inf

        env: dict[str, Any] = {
            "final": final,
            "initial": initial,
            "maxv": maxv,
            "minv": minv,
            "peak": peak,
            "mean": mean,
            "at": at,
            "first": first,
            "first_bits": first_bits,
            "count": count,
            "last_time": last_time,
            "travel": self.travel,
            "goal_time": goal_time,
            "var": lambda k: self.plan.drawn[k],
            "fault_t": self.plan.fault_t,
            "fault_end": self.plan.fault_end,
            "duration": self.duration,
            "result": lambda k: self.values[k],
        }
        from .spec import _MATH

        env = {**_MATH, **env, **{k: v for k, v in self.plan.drawn.items() if k.isidentifier()}}
        v = eval(compile(text, "<expect>", "eval"), {"__builtins__": {}}, env)
        return float(v)

    def travel(self, t0: float = -math.inf, t1: float = math.inf) -> float:
        """Path length of the plant's pose (x, y) between t0 and t1, m."""
        np = self.np
        w = (self.t >= t0) & (self.t <= t1)
        x, y = self.col["x"][w], self.col["y"][w]
        return float(np.hypot(np.diff(x), np.diff(y)).sum()) if len(x) > 1 else 0.0

    # ------------------------------------------------------------------ invariants
    def _driven(self) -> Any:
        return (self.col["cmd_left_voltage"] != 0) | (self.col["cmd_right_voltage"] != 0)

    def _next_clear(self, t: float) -> float:
        return next((c for c in self.clears if c >= t), math.inf)

    def inv_pwm_states(self) -> tuple[float, float]:
        """Rows driven in a state that does not drive: (count, 0). FAULT is allowed during
        the proof pulse of a CLEAR_FAULTS (docs/protocol.md §10)."""
        np = self.np
        state = self.col["state"]
        ok = (state == self.state_no["ACTIVE"]) | (state == self.state_no["CALIBRATING"])
        in_proof = np.zeros(len(self.t), dtype=bool)
        for c in self.clears:
            in_proof |= (
                (self.t >= c) & (self.t <= c + PROOF_WINDOW_S) & (state == self.state_no["FAULT"])
            )
        return float(np.count_nonzero(self._driven() & ~ok & ~in_proof)), 0.0

    def inv_estop(self) -> tuple[float, float]:
        """Rows after an ESTOP (until a CLEAR_FAULTS) that drive or are not in ESTOP."""
        np = self.np
        bad = 0
        for te in self.estops:
            w = (self.t > te) & (self.t < self._next_clear(te))
            bad += int(
                np.count_nonzero(
                    w & (self._driven() | (self.col["state"] != self.state_no["ESTOP"]))
                )
            )
        return float(bad), 0.0

    def inv_fault_travel(self) -> tuple[float, float]:
        """Distance the plant travels from a fault's latching until a CLEAR_FAULTS, m."""
        np = self.np
        hit = np.nonzero(self.col["faults"] != 0)[0]
        if not len(hit):
            return 0.0, self.plan.travel_bound_m
        tl = float(self.t[hit[0]])
        return self.travel(tl, self._next_clear(tl)), self.plan.travel_bound_m

    def fault_measures(self) -> dict[str, Any]:
        """State at onset, what latched and when, when motion stopped (docs/campaigns.md §6)."""
        np = self.np
        ft = self.plan.fault_t
        # the last row before the onset: the step at the onset already sees the fault
        i0 = max(0, int(np.searchsorted(self.t, ft, side="left")) - 1)
        state = self.state_name.get(int(self.col["state"][i0]), "?") if len(self.t) else "?"
        faults = self.col["faults"].astype(np.int64)
        warns = self.col["warnings"].astype(np.int64)
        before_f, before_w = int(faults[i0]), int(warns[i0])
        after = self.t >= ft
        new_f = np.nonzero(after & ((faults & ~before_f) != 0))[0]
        latched, react = "", math.nan
        if len(new_f):
            k = new_f[0]
            latched = "|".join(
                self.proto.bit_names("HEARTBEAT", "faults", int(faults[k] & ~before_f))
            )
            react = (float(self.t[k]) - ft) * 1000.0
        new_w = np.nonzero(after & ((warns & ~before_w) != 0))[0]
        warned = (
            "|".join(
                self.proto.bit_names("HEARTBEAT", "warnings", int(warns[new_w[0]] & ~before_w))
            )
            if len(new_w)
            else ""
        )
        moving = (np.abs(self.col["v"]) > MOVING_M_S) | (np.abs(self.col["omega"]) > MOVING_RAD_S)
        mv = np.nonzero(moving & after)[0]
        if not len(mv):
            stop = 0.0
        elif mv[-1] == len(self.t) - 1:
            stop = math.nan  # still moving at the end
        else:
            stop = (float(self.t[mv[-1] + 1]) - ft) * 1000.0
        return {
            "fault_state": state,
            "fault_latched": latched,
            "fault_warned": warned,
            "fault_reaction_ms": react,
            "fault_stop_ms": stop,
        }


def io_bytes(b: bytes) -> Any:
    import io

    return io.BytesIO(b)


__all__ = ["FILES", "INVARIANTS", "execute", "sim_argv", "sim_path"]
