"""The campaign file (TOML, docs/campaigns.md): read, checked whole, planned into runs.

Everything a run needs is in its ``RunPlan`` (robot file text, drawn values, frames, fault),
so a run can execute on any machine that has ``ddrive-sim``; the plan is a pure function of
the spec and the run's number, which makes a campaign the same whatever the engine.

Checking uses the simulator itself for what it owns (robot-file keys, fault kinds, the
``--log`` columns) and the DBC for messages and signals, so no list is written twice.
"""

from __future__ import annotations

import ast
import configparser
import hashlib
import io
import json
import math
import random
import re
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import DdriveError

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, from PyPI
    import tomli as tomllib  # type: ignore[import-not-found,unused-ignore]


class SpecError(DdriveError):
    """A campaign file that cannot be run: one line, ``FILE:LINE: KEY: what is wrong``."""


Path_ = tuple[str | int, ...]

CAMPAIGN_KEYS = {
    "name",
    "seed",
    "mode",
    "runs",
    "repeat",
    "timeout_s",
    "batch",
    "robots",
    "invariants",
    "travel_bound_m",
}
DISPERSION_KEYS = {"dist", "min", "max", "mean", "sd"}
SCENARIO_KEYS = {"name", "kind", "duration_s", "frames", "umbmark", "script", "args"}
#: The keys of a host-script scenario (docs/campaigns.md §3).
SCRIPT_KEYS = {"name", "kind", "script", "args"}
FRAME_KEYS_FIXED = {"t", "every", "until", "msg", "param", "value"}
FAULT_KEYS = {"kind", "at", "duration", "arg"}
EXPECT_KEYS = {"name", "value", "min", "max", "scenarios", "faults", "required"}
TOP_KEYS = {"campaign", "dispersion", "scenario", "fault", "expect"}

#: The safety invariants every run checks (docs/campaigns.md §5), by name.
INVARIANTS = ("inv_pwm_states", "inv_estop", "inv_fault_travel")
#: The fault measures every run with a fault gets (the fault-injection matrix).
FAULT_MEASURES = ("fault_state", "fault_latched", "fault_reaction_ms", "fault_stop_ms")

#: Functions an expectation may call: name -> how many leading string arguments are signals.
SIGNAL_FUNCS = {
    "final": 1,
    "initial": 1,
    "maxv": 1,
    "minv": 1,
    "peak": 1,
    "mean": 1,
    "at": 1,
    "first": 1,
    "first_bits": 1,
    "count": 1,
    "last_time": 1,
}
PLAIN_FUNCS = {
    "travel",
    "var",
    "hypot",
    "sqrt",
    "abs",
    "min",
    "max",
    "atan2",
    "cos",
    "sin",
    "degrees",
    "radians",
    "wrap",
    "isfinite",
    "goal_time",
    "result",
}
BUILTIN_NAMES = {"fault_t", "fault_end", "duration", "inf", "nan", "pi"}


# --------------------------------------------------------------------------- locating
class Locator:
    """The line of a key in the TOML text (tomllib gives values, not positions).

    Good enough for the files this module documents: ``[table]`` and ``[[array]]`` headers,
    ``key = value`` lines, and arrays of inline tables one per line.
    """

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.lines = text.splitlines()

    def line(self, where: Path_) -> int:
        lines = self.lines
        headers = []  # (index, name, is_array)
        for i, raw in enumerate(lines):
            m = re.match(r"""^\s*(\[\[?)\s*([A-Za-z0-9_."'\- ]+?)\s*\]\]?\s*(#.*)?$""", raw)
            if m:
                headers.append((i, re.sub(r"[\"' ]", "", m.group(2)), m.group(1) == "[["))
        w = list(where)
        start, end, best = 0, len(lines), 1
        if w:
            top = str(w.pop(0))
            target, occ = top, None
            if w and isinstance(w[0], int):
                occ = w.pop(0)
            elif top == "dispersion" and w:
                target = f"dispersion.{w.pop(0)}"
            count = -1
            for k, (i, name, _arr) in enumerate(headers):
                if name == target:
                    count += 1
                    if occ is None or count == occ:
                        start, best = i, i + 1
                        end = headers[k + 1][0] if k + 1 < len(headers) else len(lines)
                        break
            else:
                first = headers[0][0] if headers else len(lines)
                for i in range(first):
                    if re.match(rf"\s*{re.escape(top)}\s*=", lines[i]):
                        return i + 1
                return best
        i = start
        for key in w:
            if isinstance(key, str):
                for k in range(i, end):
                    if re.search(rf'(^|[{{,])\s*"?{re.escape(key)}"?\s*=', lines[k].strip()):
                        i, best = k, k + 1
                        break
                else:
                    break
            else:
                n = -1
                for k in range(i, end):
                    n += lines[k].count("{")
                    if n >= key:
                        i, best = k, k + 1
                        break
                else:
                    break
        return best

    def error(self, where: Path_, why: str) -> SpecError:
        return SpecError(f"{self.path}:{self.line(where)}: {dotted(where)}: {why}")


def dotted(where: Path_) -> str:
    out = ""
    for w in where:
        out += f"[{w}]" if isinstance(w, int) else (f".{w}" if out else str(w))
    return out


# --------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Dispersion:
    name: str
    dist: str
    lo: float
    hi: float
    mean: float
    sd: float

    def draw(self, rng: random.Random) -> float:
        if self.dist == "uniform":
            return rng.uniform(self.lo, self.hi)
        for _ in range(1000):  # truncated normal by rejection
            x = rng.gauss(self.mean, self.sd)
            if self.lo <= x <= self.hi:
                return x
        return min(max(self.mean, self.lo), self.hi)


@dataclass(frozen=True)
class Expectation:
    name: str
    value: str
    lo: float | None
    hi: float | None
    scenarios: tuple[str, ...] | None
    faults: tuple[str, ...] | None
    required: bool

    def applies(self, scenario: str, fault_kind: str) -> bool:
        if self.scenarios is not None and scenario not in self.scenarios:
            return False
        return self.faults is None or fault_kind in self.faults


@dataclass(frozen=True)
class FaultChoice:
    kind: str  # "none" for no fault
    at: float | str  # seconds, or "$var"
    duration: float | None
    arg: str | None

    def label(self) -> str:
        return self.kind if self.kind == "none" else f"{self.kind}@{self.at}"


@dataclass
class RunPlan:
    """Everything one run needs (picklable: it travels to Dask workers)."""

    run_id: int
    robot: str  # the robot file's name
    robot_text: str  # the robot file as the run writes it (dispersions applied)
    scenario: str
    duration_s: float
    frames: list[tuple[float, str, dict[str, Any]]]  # (t, message or "param:NAME", signals)
    fault_kind: str
    fault_arg: str | None  # the --fault argument, or None
    fault_t: float
    fault_end: float
    seed: int
    drawn: dict[str, float]
    expectations: list[Expectation]
    invariants: tuple[str, ...]
    travel_bound_m: float
    timeout_s: float
    umbmark: dict[str, Any] | None = None  # the scenario's UMBmark stage (umbmark_stage.py)
    script: str | None = None  # a host-script scenario's MODULE:FUNCTION or FILE.py:FUNCTION
    script_source: str | None = None  # FILE.py's text (workers need no shared files)
    args: dict[str, Any] | None = None  # its [scenario.args], drawn values resolved


@dataclass
class Spec:
    path: Path
    text: str
    name: str
    seed: int
    mode: str
    runs: int
    repeat: int
    timeout_s: float
    batch: int
    robots: list[Path]
    robot_texts: dict[str, str]
    invariants: tuple[str, ...]
    travel_bound_m: float
    dispersions: list[Dispersion]
    scenarios: list[dict[str, Any]]
    faults: list[FaultChoice]
    expectations: list[Expectation]
    raw: dict[str, Any] = field(repr=False, default_factory=dict)

    @property
    def digest(self) -> str:
        """What identifies the campaign's runs: the spec text and the robot files."""
        h = hashlib.sha256(self.text.encode())
        for name in sorted(self.robot_texts):
            h.update(name.encode() + b"\0" + self.robot_texts[name].encode())
        for sc in self.scenarios:  # a host script's file is part of the campaign too
            if sc.get("script_source") is not None:
                h.update(sc["script"].encode() + b"\0" + sc["script_source"].encode())
        return h.hexdigest()[:16]

    def total(self) -> int:
        if self.mode == "sample":
            return self.runs
        return self.repeat * len(self.robots) * len(self.scenarios) * len(self.faults)

    def plan(self, run_id: int) -> RunPlan:
        """Run ``run_id``'s plan: the same for the same spec, on any machine."""
        nr, ns, nf = len(self.robots), len(self.scenarios), len(self.faults)
        if self.mode == "sample":
            rng = random.Random(f"{self.seed}/{run_id}")
            ri, si, fi = rng.randrange(nr), rng.randrange(ns), rng.randrange(nf)
        else:
            # one draw per repetition and robot: the same dispersed robot (and goal) meets
            # every scenario and fault of the matrix, so they compare pairwise
            k = run_id
            fi = k % nf
            k //= nf
            si = k % ns
            k //= ns
            ri = k % nr
            rng = random.Random(f"{self.seed}/{k // nr}/{ri}")
        drawn = {d.name: d.draw(rng) for d in self.dispersions}
        seed = int(drawn.pop("seed")) if "seed" in drawn else rng.getrandbits(32)
        robot = self.robots[ri]
        text = with_keys(self.robot_texts[robot.name], {k: v for k, v in drawn.items() if "." in k})
        sc = self.scenarios[si]
        frames = [
            (resolve(t, drawn), msg, {k: resolve(v, drawn) for k, v in sig.items()})
            for t, msg, sig in sc["frames"]
        ]
        fc = self.faults[fi]
        fault_arg, fault_t, fault_end = None, math.inf, math.inf
        if fc.kind != "none":
            fault_t = float(resolve(fc.at, drawn))
            fault_arg = f"{fc.kind}@{fault_t:g}"
            if fc.duration is not None:
                fault_arg += f"+{fc.duration:g}"
                fault_end = fault_t + fc.duration
            if fc.arg is not None:
                fault_arg += f":{fc.arg}"
        return RunPlan(
            run_id=run_id,
            robot=robot.name,
            robot_text=text,
            scenario=sc["name"],
            duration_s=float(sc["duration_s"]),
            frames=frames,
            fault_kind=fc.kind,
            fault_arg=fault_arg,
            fault_t=fault_t,
            fault_end=fault_end,
            seed=seed,
            drawn=drawn,
            expectations=[e for e in self.expectations if e.applies(sc["name"], fc.kind)],
            invariants=self.invariants,
            travel_bound_m=self.travel_bound_m,
            timeout_s=self.timeout_s,
            umbmark=sc.get("umbmark"),
            script=sc.get("script"),
            script_source=sc.get("script_source"),
            args=None
            if sc.get("args") is None
            else {k: resolve(v, drawn) for k, v in sc["args"].items()},
        )

    def plans(self, run_ids: Sequence[int]) -> Iterator[RunPlan]:
        for i in run_ids:
            yield self.plan(i)


def resolve(value: Any, drawn: dict[str, float]) -> Any:
    """A frame or fault value: ``"$name"`` is a drawn value, ``"= expr"`` an expression of
    them (``var('section.key')``, math), anything else itself."""
    if isinstance(value, str) and value.startswith("$"):
        return drawn[value[1:]]
    if isinstance(value, str) and value.startswith("="):
        env = {
            **_MATH,
            "var": lambda k: drawn[k],
            **{k: v for k, v in drawn.items() if k.isidentifier()},
        }
        return float(eval(compile(value[1:].strip(), "<value>", "eval"), {"__builtins__": {}}, env))
    return value


_MATH: dict[str, Any] = {
    "hypot": math.hypot,
    "sqrt": math.sqrt,
    "abs": abs,
    "min": min,
    "max": max,
    "atan2": math.atan2,
    "cos": math.cos,
    "sin": math.sin,
    "degrees": math.degrees,
    "radians": math.radians,
    "pi": math.pi,
    "inf": math.inf,
    "nan": math.nan,
    "isfinite": math.isfinite,
    "wrap": lambda a: math.atan2(math.sin(a), math.cos(a)),
}


def with_keys(ini_text: str, values: dict[str, float]) -> str:
    """The robot file with ``section.key`` values set (repr: the exact double)."""
    if not values:
        return ini_text
    cp = configparser.ConfigParser(
        interpolation=None, comment_prefixes=(";", "#"), inline_comment_prefixes=(";",)
    )
    cp.optionxform = str  # type: ignore[assignment,method-assign]
    cp.read_string(ini_text)
    for dotted_key, v in sorted(values.items()):
        section, key = dotted_key.split(".", 1)
        if not cp.has_section(section):
            cp.add_section(section)
        cp.set(section, key, repr(float(v)))
    out = io.StringIO()
    cp.write(out)
    return out.getvalue()


# --------------------------------------------------------------------------- loading
def load(path: Path, check_with_sim: bool = True) -> Spec:
    """Read and check a campaign file; ``SpecError`` (one line) on the first problem."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError(f"{path}: {exc.strerror}") from None
    loc = Locator(path, text)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise SpecError(f"{path}:{m.group(1) if m else 1}: {exc}") from None
    for k in raw:
        if k not in TOP_KEYS:
            raise loc.error((k,), f"unknown key (use one of {', '.join(sorted(TOP_KEYS))})")
    camp = _table(loc, raw.get("campaign"), ("campaign",), CAMPAIGN_KEYS)
    name = _get(loc, camp, ("campaign", "name"), str, path.stem)
    seed = _get(loc, camp, ("campaign", "seed"), int, 0)
    mode = _get(loc, camp, ("campaign", "mode"), str, "matrix")
    if mode not in ("matrix", "sample"):
        raise loc.error(("campaign", "mode"), f"{mode!r}: use 'matrix' or 'sample'")
    runs = _get(loc, camp, ("campaign", "runs"), int, 0)
    if mode == "sample" and runs < 1:
        raise loc.error(("campaign", "runs"), "a sample campaign needs runs >= 1")
    repeat = _get(loc, camp, ("campaign", "repeat"), int, 1)
    if repeat < 1:
        raise loc.error(("campaign", "repeat"), "must be >= 1")
    timeout_s = float(_get(loc, camp, ("campaign", "timeout_s"), (int, float), 60.0))
    batch = _get(loc, camp, ("campaign", "batch"), int, 0)
    travel = float(_get(loc, camp, ("campaign", "travel_bound_m"), (int, float), 0.25))
    inv = camp.get("invariants", True)
    if inv is True:
        invariants: tuple[str, ...] = INVARIANTS
    elif inv is False:
        invariants = ()
    elif isinstance(inv, list) and all(isinstance(x, str) for x in inv):
        for i, x in enumerate(inv):
            if x not in INVARIANTS:
                raise loc.error(
                    ("campaign", "invariants", i),
                    f"no invariant {x!r} (there are {', '.join(INVARIANTS)})",
                )
        invariants = tuple(inv)
    else:
        raise loc.error(("campaign", "invariants"), "true, false or a list of invariant names")
    robots_raw = camp.get("robots", [])
    if (
        not isinstance(robots_raw, list)
        or not robots_raw
        or not all(isinstance(r, str) for r in robots_raw)
    ):
        raise loc.error(("campaign", "robots"), "a list of robot files (relative to this file)")
    robots, robot_texts = [], {}
    for i, r in enumerate(robots_raw):
        p = (path.parent / r).resolve()
        if not p.is_file():
            raise loc.error(("campaign", "robots", i), f"no robot file {r} ({p})")
        if p.name in robot_texts:
            raise loc.error(("campaign", "robots", i), f"two robot files are called {p.name}")
        robots.append(p)
        robot_texts[p.name] = p.read_text()

    dispersions = []
    disp_raw = raw.get("dispersion", {})
    if not isinstance(disp_raw, dict):
        raise loc.error(("dispersion",), "a table of [dispersion.NAME] tables")
    for dname in sorted(disp_raw):
        d = _table(loc, disp_raw[dname], ("dispersion", dname), DISPERSION_KEYS)
        where = ("dispersion", dname)
        dist = d.get("dist")
        if dist not in ("uniform", "normal"):
            raise loc.error((*where, "dist"), f"{dist!r}: use 'uniform' or 'normal'")
        for b in ("min", "max"):
            if not isinstance(d.get(b), int | float):
                raise loc.error(where, f"a {dist} distribution needs bounds: give min and max")
        lo, hi = float(d["min"]), float(d["max"])
        if not lo <= hi:
            raise loc.error((*where, "max"), f"max {hi} is below min {lo}")
        mean, sd = (lo + hi) / 2, 0.0
        if dist == "normal":
            for b in ("mean", "sd"):
                if not isinstance(d.get(b), int | float):
                    raise loc.error(where, "a normal distribution needs mean and sd")
            mean, sd = float(d["mean"]), float(d["sd"])
            if sd <= 0:
                raise loc.error((*where, "sd"), "must be > 0")
        elif "mean" in d or "sd" in d:
            raise loc.error(
                (*where, "mean" if "mean" in d else "sd"), "only for a normal distribution"
            )
        if "." not in dname and dname != "seed" and not dname.isidentifier():
            raise loc.error(
                where, "a variable name (letters, digits, _) or a robot key SECTION.KEY"
            )
        dispersions.append(Dispersion(dname, dist, lo, hi, mean, sd))
    drawn_names = {d.name for d in dispersions}

    from ..dbc import Protocol

    proto = Protocol.load()
    scenarios = []
    sc_raw = raw.get("scenario", [])
    if not isinstance(sc_raw, list) or not sc_raw:
        raise loc.error(("scenario",), "at least one [[scenario]]")
    for i, s_raw in enumerate(sc_raw):
        where = ("scenario", i)
        s = _table(loc, s_raw, where, SCENARIO_KEYS)
        sname = _get(loc, s, (*where, "name"), str, None)
        kind = _get(loc, s, (*where, "kind"), str, "scripted")
        if kind == "host-script":
            scenarios.append(_host_script(loc, s, where, sname, drawn_names))
            continue
        if kind != "scripted":
            raise loc.error((*where, "kind"), f"{kind!r}: use 'scripted' or 'host-script'")
        for k in ("script", "args"):
            if k in s:
                raise loc.error((*where, k), "only for kind = 'host-script'")
        dur = float(_get(loc, s, (*where, "duration_s"), (int, float), None))
        frames = _frames(loc, proto, s.get("frames", []), (*where, "frames"), drawn_names, dur)
        mid = {d.name: (d.lo + d.hi) / 2 for d in dispersions}
        for j, (_t, _m, sig) in enumerate(frames):
            for k, v in sig.items():
                if isinstance(v, str) and v.startswith("="):
                    try:
                        resolve(v, mid)
                    except Exception as exc:
                        raise loc.error((*where, "frames"), f"{k} = {v!r}: {exc}") from None
            del j
        umb = s.get("umbmark")
        if umb is not None:
            from .umbmark_stage import KEYS as UMB_KEYS

            umb = _table(loc, umb, (*where, "umbmark"), UMB_KEYS)
            for k in sorted(UMB_KEYS):
                v = umb.get(k)
                if isinstance(v, bool) or not isinstance(v, int | float) or v <= 0:
                    raise loc.error(
                        (*where, "umbmark", k) if k in umb else (*where, "umbmark"),
                        f"{k}: a number > 0 (give {', '.join(sorted(UMB_KEYS))})",
                    )
            if not isinstance(umb["runs"], int):
                raise loc.error((*where, "umbmark", "runs"), "a whole number of runs per direction")
        scenarios.append(
            {"name": sname, "kind": kind, "duration_s": dur, "frames": frames, "umbmark": umb}
        )
    names = [s["name"] for s in scenarios]
    if len(set(names)) != len(names):
        raise loc.error(("scenario",), f"two scenarios share a name: {names}")

    faults: list[FaultChoice] = []
    for i, f_raw in enumerate(raw.get("fault", [])):
        where = ("fault", i)
        f = _table(loc, f_raw, where, FAULT_KEYS)
        kind = _get(loc, f, (*where, "kind"), str, None)
        if kind == "none":
            faults.append(FaultChoice("none", 0.0, None, None))
            continue
        at = f.get("at", 0.0)
        ats = at if isinstance(at, list) else [at]
        fdur: Any = f.get("duration")
        if fdur is not None and not (isinstance(fdur, int | float) and fdur > 0):
            raise loc.error((*where, "duration"), "a number of seconds > 0")
        arg = f.get("arg")
        arg = None if arg is None else str(arg)
        for j, a in enumerate(ats):
            if isinstance(a, str) and a.startswith("$"):
                if a[1:] not in drawn_names:
                    raise loc.error((*where, "at"), f"{a}: no such dispersion")
            elif not (isinstance(a, int | float) and a >= 0):
                raise loc.error(
                    (*where, "at") if len(ats) == 1 else (*where, "at", j),
                    "seconds >= 0 or $variable",
                )
            faults.append(FaultChoice(kind, a, None if fdur is None else float(fdur), arg))
    if not faults:
        faults = [FaultChoice("none", 0.0, None, None)]

    expectations = []
    for i, e_raw in enumerate(raw.get("expect", [])):
        where = ("expect", i)
        e = _table(loc, e_raw, where, EXPECT_KEYS)
        ename = _get(loc, e, (*where, "name"), str, None)
        if not ename.isidentifier() or ename in INVARIANTS or ename in FAULT_MEASURES:
            raise loc.error((*where, "name"), f"{ename!r}: a new identifier")
        value = _get(loc, e, (*where, "value"), str, None)
        elo: Any = e.get("min")
        ehi: Any = e.get("max")
        for b, v in (("min", elo), ("max", ehi)):
            if v is not None and not isinstance(v, int | float):
                raise loc.error((*where, b), "a number")
        scs = e.get("scenarios")
        if scs is not None:
            for j, n in enumerate(scs):
                if n not in names:
                    raise loc.error((*where, "scenarios", j), f"no scenario {n!r}")
        fks = e.get("faults")
        if re.search(r"\bresult\s*\(", value):
            scripted = {x["name"] for x in scenarios if x["kind"] != "host-script"}
            if scs is None or scripted & set(scs):
                raise loc.error(
                    (*where, "scenarios"),
                    "result() is what a host script returned: list only host-script scenarios",
                )
        expectations.append(
            Expectation(
                ename,
                value,
                None if elo is None else float(elo),
                None if ehi is None else float(ehi),
                None if scs is None else tuple(scs),
                None if fks is None else tuple(fks),
                bool(e.get("required", True)),
            )
        )
    if len({e.name for e in expectations}) != len(expectations):
        raise loc.error(("expect",), "two expectations share a name")

    spec = Spec(
        path=path,
        text=text,
        name=name,
        seed=seed,
        mode=mode,
        runs=runs,
        repeat=repeat,
        timeout_s=timeout_s,
        batch=batch,
        robots=robots,
        robot_texts=robot_texts,
        invariants=invariants,
        travel_bound_m=travel,
        dispersions=dispersions,
        scenarios=scenarios,
        faults=faults,
        expectations=expectations,
        raw=raw,
    )
    if check_with_sim:
        _check_with_sim(loc, spec, proto)
    return spec


def _host_script(
    loc: Locator, s: dict[str, Any], where: Path_, name: str, drawn: set[str]
) -> dict[str, Any]:
    """A host-script scenario: its function found (imported, or the file read and run) and
    its signature checked now, before any run."""
    from .hostscript import ScriptError, load_function

    for k in s:
        if k not in SCRIPT_KEYS:
            keys = ", ".join(sorted(SCRIPT_KEYS))
            raise loc.error((*where, k), f"not for a host-script scenario (use {keys})")
    ref = _get(loc, s, (*where, "script"), str, None)
    try:
        ref, source = load_function(ref, loc.path.parent)
    except ScriptError as exc:
        raise loc.error((*where, "script"), str(exc)) from None
    args = _table(loc, s.get("args"), (*where, "args"), set(), extra_ok=True)
    for k, v in args.items():
        if isinstance(v, str) and v.startswith("$") and v[1:] not in drawn:
            raise loc.error((*where, "args", k), f"{v}: no such dispersion")
        if isinstance(v, str) and v.startswith("="):
            try:
                resolve(v, dict.fromkeys(drawn, 1.0))
            except Exception as exc:
                raise loc.error((*where, "args", k), f"{v!r}: {exc}") from None
    return {
        "name": name,
        "kind": "host-script",
        "duration_s": 0.0,
        "frames": [],
        "umbmark": None,
        "script": ref,
        "script_source": source,
        "args": args,
    }


def _table(
    loc: Locator, value: Any, where: Path_, keys: set[str], extra_ok: bool = False
) -> dict[str, Any]:
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise loc.error(where, "must be a table")
    if not extra_ok:
        for k in value:
            if k not in keys:
                raise loc.error((*where, k), f"unknown key (use one of {', '.join(sorted(keys))})")
    return value


def _get(loc: Locator, table: dict[str, Any], where: Path_, typ: Any, default: Any) -> Any:
    key = where[-1]
    if key not in table:
        if default is None:
            raise loc.error(where, "missing")
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, typ):
        raise loc.error(where, f"{v!r} is not {_typename(typ)}")
    return v


def _typename(typ: Any) -> str:
    if typ is str:
        return "a string"
    if typ is int:
        return "a whole number"
    return "a number"


def _frames(
    loc: Locator, proto: Any, items: Any, where: Path_, drawn: set[str], duration: float
) -> list[tuple[float, str, dict[str, Any]]]:
    """A scenario's frames, with ``every``/``until`` repeats expanded; each checked against
    the DBC (message, signal names and choice names)."""
    if not isinstance(items, list):
        raise loc.error(where, "an array of inline tables { t = ..., msg = ..., signals }")
    out: list[tuple[float, str, dict[str, Any]]] = []
    for i, fr in enumerate(items):
        w = (*where, i)
        if not isinstance(fr, dict):
            raise loc.error(w, "an inline table { t = ..., msg = ... }")
        t = fr.get("t")
        if not (isinstance(t, int | float) and t >= 0) and not (
            isinstance(t, str) and t[1:] in drawn
        ):
            raise loc.error((*w, "t"), "seconds >= 0 (or $variable)")
        sigs = {k: v for k, v in fr.items() if k not in FRAME_KEYS_FIXED}
        for k, v in sigs.items():
            if isinstance(v, str) and v.startswith("$") and v[1:] not in drawn:
                raise loc.error((*w, k), f"{v}: no such dispersion")
        if "param" in fr:
            pname = fr["param"]
            if pname not in proto.params:
                raise loc.error((*w, "param"), f"no parameter {pname!r} in the DBC")
            if "value" not in fr or sigs:
                raise loc.error(w, "a parameter write is { t = ..., param = NAME, value = ... }")
            msg, sigs = f"param:{pname}", {"value": fr["value"]}
        elif "msg" in fr:
            msg = fr["msg"]
            try:
                m = proto.message(msg)
            except DdriveError:
                raise loc.error((*w, "msg"), f"no message {msg!r} in the DBC") from None
            have = {s.name for s in m.signals} - {"e2e_counter", "e2e_crc"}
            for k, v in sigs.items():
                if k not in have:
                    raise loc.error(
                        (*w, k),
                        f"{msg} has no signal {k!r} (it has {', '.join(sorted(have)) or 'none'})",
                    )
                if isinstance(v, str) and not v.startswith(("$", "=")):
                    ch = proto.choices(msg, k)
                    for part in v.split("|"):
                        if part.strip() not in ch.values():
                            raise loc.error(
                                (*w, k),
                                f"{part!r} is not a value of {msg}.{k} "
                                f"({', '.join(ch.values()) or 'a number'})",
                            )
            missing = have - set(sigs)
            if missing:
                raise loc.error(w, f"{msg} needs {', '.join(sorted(missing))}")
        else:
            raise loc.error(w, "needs msg = MESSAGE or param = NAME")
        every, until = fr.get("every"), fr.get("until", duration)
        if every is None:
            out.append((t, msg, sigs))  # type: ignore[arg-type]  # $variable resolved by plan()
            continue
        if not (isinstance(every, int | float) and every > 0) or isinstance(t, str):
            raise loc.error((*w, "every"), "seconds > 0, with a numeric t")
        n = 0
        while True:
            tt = round(t + n * every, 6)
            if tt >= until - 1e-9:
                break
            out.append((tt, msg, sigs))
            n += 1
    return out


def _check_with_sim(loc: Locator, spec: Spec, proto: Any) -> None:
    """Ask ddrive-sim what it owns: each robot file with the dispersed keys, each fault
    kind, and the --log columns the expectations may name."""
    import subprocess
    import tempfile

    from .run import sim_path

    sim = sim_path()
    with tempfile.TemporaryDirectory(prefix="ddrive-campaign-check-") as d:
        tmp = Path(d)
        keys = {x.name: x.lo for x in spec.dispersions if "." in x.name}
        for name, text in spec.robot_texts.items():
            robot = tmp / name
            try:
                robot.write_text(with_keys(text, keys))
            except (configparser.Error, ValueError) as exc:
                raise loc.error(("campaign", "robots"), f"{name}: {exc}") from None
            r = subprocess.run(
                [sim, "--print-factory", "--robot", robot],
                capture_output=True,
                text=True,
                timeout=60,
                check=False,
            )
            if r.returncode != 0:
                msg = (
                    r.stderr.strip().splitlines()[-1]
                    if r.stderr.strip()
                    else f"exit {r.returncode}"
                )
                msg = msg.replace(f"{robot}:", f"{name}:").removeprefix("ddrive-sim: ")
                m = re.search(r"\[(\w+)\] (\w+):", msg)
                if m and f"{m.group(1)}.{m.group(2)}" in keys:
                    raise loc.error(("dispersion", f"{m.group(1)}.{m.group(2)}"), msg)
                raise loc.error(("campaign", "robots"), msg)
        log = tmp / "one.log"
        from .frames import write_log

        write_log(
            log,
            [
                (
                    0.0,
                    "HEARTBEAT",
                    {"state": 0, "faults": 0, "warnings": 0, "rx_errors": 0, "counter": 0},
                )
            ],
            proto,
        )
        columns: list[str] = []
        for i, fc in enumerate(spec.faults):
            if fc.kind == "none" and columns:
                continue
            argv = [
                sim,
                "--replay",
                log,
                "--speed",
                "0",
                "--duration",
                "0.002",
                "--log",
                tmp / "one.csv",
            ]
            if fc.kind != "none":
                argv += ["--fault", f"{fc.kind}@0" + (f":{fc.arg}" if fc.arg is not None else "")]
            r = subprocess.run(
                [str(a) for a in argv], capture_output=True, text=True, timeout=60, check=False
            )
            if r.returncode != 0:
                msg = (
                    r.stderr.strip().splitlines()[-1]
                    if r.stderr.strip()
                    else f"exit {r.returncode}"
                )
                raise loc.error(("fault", i, "kind"), msg)
            columns = (tmp / "one.csv").read_text().splitlines()[0].split(",")
    signals = set(columns)
    for m in proto.db.messages:
        for s in m.signals:
            signals.add(f"{m.name}.{s.name}")
    drawn = {d.name for d in spec.dispersions}
    for i, e in enumerate(spec.expectations):
        check_expression(loc, ("expect", i, "value"), e.value, signals, drawn)


def check_expression(
    loc: Locator, where: Path_, text: str, signals: set[str], drawn: set[str]
) -> None:
    """An expectation's value: a Python expression of the functions of docs/campaigns.md §4."""
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as exc:
        raise loc.error(where, f"not an expression: {exc.msg}") from None
    allowed = (
        ast.Expression,
        ast.BinOp,
        ast.UnaryOp,
        ast.BoolOp,
        ast.Compare,
        ast.Call,
        ast.Constant,
        ast.Name,
        ast.Load,
        ast.operator,
        ast.unaryop,
        ast.boolop,
        ast.cmpop,
        ast.IfExp,
        ast.keyword,
    )
    for node in ast.walk(tree):
        if not isinstance(node, allowed):
            raise loc.error(where, f"{type(node).__name__} is not allowed in an expectation")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise loc.error(where, "only the functions of docs/campaigns.md")
            fn = node.func.id
            if fn in SIGNAL_FUNCS:
                if (
                    not node.args
                    or not isinstance(node.args[0], ast.Constant)
                    or not isinstance(node.args[0].value, str)
                ):
                    raise loc.error(where, f"{fn}() takes a signal name first")
                sig = node.args[0].value
                if sig not in signals:
                    raise loc.error(
                        where, f"no signal {sig!r}: use a --log column or MESSAGE.signal of the DBC"
                    )
            elif fn == "var":
                if (
                    not node.args
                    or not isinstance(node.args[0], ast.Constant)
                    or node.args[0].value not in drawn
                ):
                    raise loc.error(where, "var() takes the name of a dispersion")
            elif fn not in PLAIN_FUNCS:
                raise loc.error(where, f"no function {fn}() (docs/campaigns.md §4)")
        if (
            isinstance(node, ast.Name)
            and node.id not in SIGNAL_FUNCS
            and node.id not in PLAIN_FUNCS
            and node.id not in BUILTIN_NAMES
            and node.id not in drawn
        ):
            raise loc.error(where, f"unknown name {node.id!r}")


def spec_json(spec: Spec) -> str:
    return json.dumps({"name": spec.name, "digest": spec.digest, "total": spec.total()})
