"""``ddrive campaign report DIR``: one Markdown page with PNGs, from DuckDB queries over the
Parquet results (docs/campaigns.md §9 has the same queries as one-liners)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from .engine import META, RESULTS, CampaignError

PASS_RATE = """
SELECT scenario, robot, count(*) AS runs,
       round(100 * avg(CASE WHEN verdict = 'pass' THEN 1 ELSE 0 END), 1) AS pass_pct,
       sum(CASE WHEN verdict = 'fail' THEN 1 ELSE 0 END) AS fail,
       sum(CASE WHEN verdict = 'error' THEN 1 ELSE 0 END) AS error
FROM runs GROUP BY scenario, robot ORDER BY scenario, robot"""

FAULT_MATRIX = """
SELECT fault_kind, scenario, fault_state, count(*) AS runs,
       string_agg(DISTINCT nullif(fault_latched, ''), ' / ') AS latched,
       round(100 * avg(CASE WHEN fault_latched <> '' THEN 1 ELSE 0 END), 1) AS latched_pct,
       round(median(nullif(fault_reaction_ms, 'NaN')), 1) AS reaction_ms_median,
       round(max(nullif(fault_reaction_ms, 'NaN')), 1) AS reaction_ms_max,
       round(100 * avg(CASE WHEN isnan(fault_stop_ms) THEN 0 ELSE 1 END), 1) AS stopped_pct
FROM runs WHERE fault_kind <> 'none' AND verdict <> 'error'
GROUP BY fault_kind, scenario, fault_state ORDER BY fault_kind, scenario, fault_state"""

WORST = """
SELECT run_id, scenario, robot, fault, verdict, failed, error, command
FROM runs WHERE verdict <> 'pass'
ORDER BY CASE verdict WHEN 'error' THEN 0 ELSE 1 END, length(failed) DESC, run_id LIMIT {n}"""

CHECK_SUMMARY = """
SELECT count("e.{n}") AS runs, sum(CASE WHEN "ok.{n}" THEN 0 ELSE 1 END) AS misses,
       min("e.{n}") AS lo, quantile_cont("e.{n}", 0.5) AS median,
       quantile_cont("e.{n}", 0.95) AS p95, max("e.{n}") AS hi
FROM runs WHERE "e.{n}" IS NOT NULL AND isfinite("e.{n}")"""


def table(cur: Any) -> str:
    """A DuckDB result as a Markdown table."""
    cols = [d[0] for d in cur.description]
    rows = cur.fetchall()
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(_cell(v) for v in r) + " |")
    return "\n".join(out)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return str(v).replace("|", "\\|")


def bounds(out: Path) -> dict[str, tuple[float | None, float | None]]:
    """Each expectation's (min, max) from the campaign's spec, if it is still readable."""
    from .spec import load

    try:
        spec = load(Path(json.loads((out / META).read_text())["spec"]), check_with_sim=False)
    except Exception:
        return {}
    out_: dict[str, tuple[float | None, float | None]] = {
        e.name: (e.lo, e.hi) for e in spec.expectations
    }
    for inv in spec.invariants:  # run.py's Logs.inv_*: a count of 0, or the travel bound
        out_[inv] = (None, spec.travel_bound_m if inv == "inv_fault_travel" else 0.0)
    return out_


def write_report(out: Path, worst: int = 15) -> Path:
    import duckdb
    import numpy as np
    from matplotlib.figure import Figure

    parts = sorted((out / RESULTS).glob("part-*.parquet"))
    if not parts:
        raise CampaignError(f"{out} has no results yet: run `ddrive campaign run CAMPAIGN.toml -o {out}`")
    con = duckdb.connect()
    con.execute(f"CREATE VIEW runs AS SELECT * FROM read_parquet('{out / RESULTS}/part-*.parquet')")
    meta = json.loads((out / META).read_text())
    figs = out / "report"
    figs.mkdir(exist_ok=True)
    n, ok, bad, err = con.execute(  # type: ignore[misc]
        "SELECT count(*), sum((verdict='pass')::int), sum((verdict='fail')::int), "
        "sum((verdict='error')::int) FROM runs"
    ).fetchone()
    md = [
        f"# Campaign {meta.get('name')}: {n} of {meta.get('total')} runs",
        "",
        f"{ok} pass, {bad} fail, {err} error. Spec `{meta.get('spec')}` (digest "
        f"{meta.get('digest')}); queries: docs/campaigns.md §9.",
        "",
    ]

    md += ["## Pass rate per scenario and robot", "", table(con.execute(PASS_RATE)), ""]
    rates = con.execute(PASS_RATE).fetchall()
    scen = sorted({r[0] for r in rates})
    robs = sorted({r[1] for r in rates})
    if scen and robs:
        fig = Figure(figsize=(1.6 + 1.4 * len(robs), 1.2 + 0.5 * len(scen)), layout="constrained")
        ax = fig.add_subplot()
        grid = [[math.nan] * len(robs) for _ in scen]
        for s, r, _n, pct, *_ in rates:
            grid[scen.index(s)][robs.index(r)] = pct
        im = ax.imshow(grid, vmin=0, vmax=100, cmap="RdYlGn", aspect="auto")
        ax.set_xticks(range(len(robs)), robs)
        ax.set_yticks(range(len(scen)), scen)
        for i, row in enumerate(grid):
            for j, v in enumerate(row):
                ax.text(j, i, "" if math.isnan(v) else f"{v:.0f} %", ha="center", va="center")
        fig.colorbar(im, ax=ax, label="pass %")
        fig.savefig(figs / "pass_rate.png", dpi=90)
        md += ["![pass rate](report/pass_rate.png)", ""]

    checks = [c[0][2:] for c in con.execute("DESCRIBE runs").fetchall() if c[0].startswith("e.")]
    lim = bounds(out)
    md += [
        "## Measured values",
        "",
        "| check | runs | misses | min | median | p95 | max | bounds |",
        "|---|---|---|---|---|---|---|---|",
    ]
    shown = []
    for c in checks:
        r = con.execute(CHECK_SUMMARY.format(n=c)).fetchone()
        if not r or not r[0]:
            continue
        lo, hi = lim.get(c, (None, None))
        b = f"{'' if lo is None else lo} .. {'' if hi is None else hi}" if c in lim else ""
        md.append(f"| {c} | " + " | ".join(_cell(v) for v in r) + f" | {b} |")
        shown.append(c)
    md.append("")
    if shown:
        cols = 3
        rows_n = math.ceil(len(shown) / cols)
        fig = Figure(figsize=(4.2 * cols, 2.8 * rows_n), layout="constrained")
        for k, c in enumerate(shown):
            ax = fig.add_subplot(rows_n, cols, k + 1)
            by_scenario = con.execute(
                f'SELECT scenario, list("e.{c}") FROM runs WHERE "e.{c}" IS NOT NULL '
                f'AND isfinite("e.{c}") GROUP BY scenario ORDER BY scenario'
            ).fetchall()
            every = [v for _, vs in by_scenario for v in vs]
            edges = np.histogram_bin_edges(every, bins=min(40, max(5, len(every) // 3)))
            for name, vs in by_scenario:
                ax.hist(vs, bins=list(edges), histtype="step", linewidth=1.4, label=name)
            if len(by_scenario) > 1:
                ax.legend(fontsize=7)
            lo, hi = lim.get(c, (None, None))
            for bound in (lo, hi):
                if bound is not None:
                    ax.axvline(bound, color="tab:red", linestyle="--")
            ax.set_title(c, fontsize=9)
        fig.savefig(figs / "distributions.png", dpi=80)
        md += ["![distributions, with the bounds dashed](report/distributions.png)", ""]

    has_faults = con.execute("SELECT count(*) FROM runs WHERE fault_kind <> 'none'").fetchone()[0]  # type: ignore[index]
    if has_faults:
        md += [
            "## Fault injection: fault kind x scenario and state at onset",
            "",
            "latched: the faults that latched after the onset; reaction: onset to latch "
            "(one --log period of resolution); stopped: the plant at rest for good before "
            "the run's end.",
            "",
            table(con.execute(FAULT_MATRIX)),
            "",
        ]
        fm = con.execute(FAULT_MATRIX).fetchall()
        kinds = sorted({r[0] for r in fm})
        states = sorted({f"{r[1]}\n{r[2]}" for r in fm})
        fig = Figure(figsize=(2 + 1.3 * len(states), 1.2 + 0.45 * len(kinds)), layout="constrained")
        ax = fig.add_subplot()
        grid = [[math.nan] * len(states) for _ in kinds]
        for r in fm:
            grid[kinds.index(r[0])][states.index(f"{r[1]}\n{r[2]}")] = r[5]
        im = ax.imshow(grid, vmin=0, vmax=100, cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(states)), states)
        ax.set_yticks(range(len(kinds)), kinds)
        fig.colorbar(im, ax=ax, label="latched %")
        fig.savefig(figs / "fault_matrix.png", dpi=90)
        md += ["![fault matrix: share of runs that latched a fault](report/fault_matrix.png)", ""]

    md += [
        f"## Worst runs (errors, then the most failed checks; first {worst})",
        "",
        table(con.execute(WORST.format(n=worst))),
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(md))
    return path
