"""make bench: measure every figure of docs/targets.md and write docs/benchmarks.md and
docs/step-response.png from the same run.

    tools/vcan-run --timeout 1200 -- .venv/bin/python tools/bench/run.py [--quick] [--only N,...]
    .venv/bin/python tools/bench/run.py              (native; see below)

One script per figure (tools/bench/figN_*.py, each runnable alone); this runs them
in order, prints a table (figure, measured value, target, pass/miss, how it was
measured) and writes the same to docs/benchmarks.md with the machine it ran on.

Where vcan0 is up (natively, or inside the guest tools/vcan-run boots) every figure
runs here. Where it is not, the figures that need no bus (1, 2, 3, 6, 7, 8) run here,
natively, and the three that do (1b, 4, 5) run through `tools/vcan-run -- run.py
--vcan-part FILE`, which writes their rows to FILE; the table says which ran where.
Natively, process start-up and system calls are not slowed by the guest.
A figure whose script fails is a MISS with the error, never left out. Exit status 1
when any figure misses (the documents are written all the same), 0 otherwise.
About 2 minutes on the 2-core development machine; bounded well under 10.
"""
from __future__ import annotations

import datetime
import importlib
import json
import os
import platform
import re
import socket
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from common import CHANNEL, ROOT, Ctx, Row, rel

# (figure, module, function, needs vcan0)
FIGURES = [
    ("1", "fig1_rtf", "measure", False),
    ("1b", "fig1_rtf", "measure_live", True),
    ("2", "fig2_fw_step", "measure", False),
    ("3", "fig3_arm_size", "measure", False),
    ("4", "fig4_param_rtt", "measure", True),
    ("5", "fig5_bus_load", "measure", True),
    ("6", "fig6_step", "measure", False),
    ("7", "fig7_square", "measure", False),
    ("8", "fig8_odom_fixed", "measure", False),
    ("9", "fig9_plant_cost", "measure", False),
    ("10", "fig10_lockstep", "measure", True),
    ("11", "fig11_robots", "measure", False),
    ("12", "fig12_calibration", "measure", False),
    ("13", "fig13_goto", "measure", False),
    ("14", "fig14_umbmark", "measure", False),
    ("16", "fig16_campaign", "measure", False),
    ("15", "fig15_socketcand", "measure", False),  # TCP on loopback: natively, always
    ("17", "fig17_pil", "measure", False),
    ("18", "fig18_mcap", "measure", False),  # the live server over socketcand: natively
]
DOC = ROOT / "docs" / "benchmarks.md"


def cpu_brand(work: Path) -> str:
    """The CPU's brand string from cpuid (a guest's /proc/cpuinfo may not say)."""
    src = work / "brand.c"
    exe = work / "brand"
    src.write_text('#include <cpuid.h>\n#include <stdio.h>\n#include <string.h>\n'
                   'int main(void){unsigned r[12];memset(r,0,sizeof r);'
                   'for(unsigned i=0;i<3;i++)__get_cpuid(0x80000002u+i,&r[4*i],&r[4*i+1],&r[4*i+2],&r[4*i+3]);'
                   'printf("%.48s\\n",(char*)r);return 0;}\n')
    try:
        subprocess.run(["cc", "-O0", str(src), "-o", str(exe)], check=True, capture_output=True, timeout=60)
        return subprocess.run([str(exe)], capture_output=True, text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine(work: Path) -> dict[str, str]:
    info = {}
    cpuinfo = Path("/proc/cpuinfo").read_text(errors="replace") if Path("/proc/cpuinfo").exists() else ""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            fields.setdefault(k.strip(), v.strip())
    uml = fields.get("vendor_id") == "User Mode Linux"
    info["inside the UML guest"] = "yes (tools/vcan-run booted a user-mode Linux guest)" if uml else "no (native)"
    info["nproc"] = str(os.cpu_count()) + (" (the guest's; UML runs one virtual CPU)" if uml else "")
    brand = cpu_brand(work)
    info["CPU model"] = brand if not fields.get("model name") or uml else fields["model name"]
    info["kernel"] = f"{platform.system()} {platform.release()}"
    if uml and fields.get("host"):
        info["kernel"] += f" (UML guest) on host {fields['host']}"
    cc = subprocess.run(["cc", "--version"], capture_output=True, text=True, check=False).stdout.splitlines()
    info["compiler"] = cc[0] if cc else "unknown"
    info["python"] = platform.python_version()
    try:
        info["commit"] = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                                        capture_output=True, text=True, timeout=10, check=False).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        info["commit"] = "unknown"
    info["date"] = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    return info


def have_vcan0() -> bool:
    """vcan0 usable from here (AF_CAN in this kernel and the interface up)."""
    try:
        s = socket.socket(socket.PF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except (OSError, AttributeError):
        return False
    try:
        s.bind((CHANNEL,))
        return True
    except OSError:
        return False
    finally:
        s.close()


def run_figure(num: str, module: str, func: str, ctx: Ctx) -> tuple[list[Row], float]:
    t = time.perf_counter()
    try:
        mod = importlib.import_module(module)
        rows = getattr(mod, func)(ctx)
    except Exception as e:  # noqa: BLE001 (a failing script is a miss, with its reason)
        tb = traceback.format_exc(limit=3).strip().splitlines()
        rows = [Row(f"{num} ({module})", "error", "see docs/targets.md", False,
                    f"{type(e).__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else ''} "
                    f"({tb[-1] if tb else ''})")]
    return rows, time.perf_counter() - t


def table_text(rows: list[Row]) -> str:
    w0 = max(len(r.figure) for r in rows)
    w1 = max(len(r.value) for r in rows)
    w2 = max(len(r.target) for r in rows)
    out = [f"{'figure':<{w0}}  {'measured':<{w1}}  {'target':<{w2}}  verdict",
           f"{'-' * w0}  {'-' * w1}  {'-' * w2}  -------"]
    out += [f"{r.figure:<{w0}}  {r.value:<{w1}}  {r.target:<{w2}}  {r.verdict}" for r in rows]
    return "\n".join(out)


def md_escape(s: str) -> str:
    return s.replace("|", "\\|")


def write_doc(rows: list[Row], info: dict[str, str], times: dict[str, float], total_s: float) -> None:
    misses = [r for r in rows if r.ok is False]
    lines = [
        "# Benchmarks (targets: docs/targets.md)",
        "",
        "Generated by `make bench` (`tools/bench/run.py`, one script per figure under `tools/bench/`);",
        "do not edit by hand. Every number below comes from the one run described under *Machine*.",
        "",
        (f"**{sum(r.ok is True for r in rows)} pass, {len(misses)} miss, "
         f"{sum(r.ok is None for r in rows)} informational** (of {len(rows)} rows)."),
        "",
        "| figure | measured | target | verdict |",
        "|---|---|---|---|",
    ]
    for r in rows:
        v = "**MISS**" if r.ok is False else r.verdict
        lines.append(f"| {md_escape(r.figure)} | {md_escape(r.value)} | {md_escape(r.target)} | {v} |")
    lines += ["", "## How each was measured", ""]
    for r in rows:
        lines.append(f"- **{md_escape(r.figure)}**: {r.how}")
    notes = Path(__file__).resolve().parent / "before_after.md"  # hand-measured, kept verbatim
    if notes.is_file():
        lines += ["", *notes.read_text().rstrip("\n").splitlines()]
    lines += ["", "## Step response", "",
              "![wheel-speed step 0 → 10 rad/s](step-response.png)", "",
              "`docs/step-response.png`: the figure 6 run (truth and firmware estimate of both wheel speeds,",
              "applied and commanded motor voltage, motor current against the 4 A limit).", "",
              "## Machine", ""]
    for k, v in info.items():
        lines.append(f"- {k}: {v}")
    lines.append(f"- run time: {total_s:.0f} s (" + ", ".join(f"figure {k} {v:.0f} s" for k, v in times.items()) + ")")
    guest = info.get("inside the UML guest", "").startswith("yes") or "figures 1b, 4, 5 ran in" in info
    lines += ["",
              "Wall-clock figures (1, 4) depend on the machine and its load: this run shared a 2-core machine",
              "with other work" + (", and what needed vcan0 ran inside the user-mode Linux guest, where every"
                                   " system call, page fault and timer wake-up costs far more than natively" if guest
                                   else "") + ".",
              "Instruction counts (2), sizes (3), bus load (5) and the deterministic replays (6, 7, 8) do not",
              "depend on load.", ""]
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text("\n".join(lines))


def run_here(selected: list[tuple[str, str, str, bool]], work: Path, quick: bool,
             rows: list[Row], times: dict[str, float], where: str = "") -> None:
    for num, module, func, _ in selected:
        fig_dir = work / f"fig{num}"
        fig_dir.mkdir()
        print(f"bench: figure {num} ({module}.{func}){where} ...", file=sys.stderr, flush=True)
        r, dt = run_figure(num, module, func, Ctx(fig_dir, quick=quick))
        rows += r
        times[num] = dt


def run_in_guest(selected: list[tuple[str, str, str, bool]], work: Path, quick: bool,
                 rows: list[Row], times: dict[str, float]) -> dict[str, str]:
    """The vcan0 figures through tools/vcan-run; returns the guest's machine info."""
    out = work / "vcan-part.json"
    argv = [str(ROOT / "tools" / "vcan-run"), "--timeout", "900", "--", sys.executable, str(Path(__file__).resolve()),
            "--vcan-part", str(out), "--only", ",".join(n for n, *_ in selected)] + (["--quick"] if quick else [])
    print("bench: figures " + ", ".join(n for n, *_ in selected) + " through tools/vcan-run ...",
          file=sys.stderr, flush=True)
    r = subprocess.run(argv, cwd=ROOT, check=False)
    if not out.exists():
        rows += [Row(f"{n} ({m}.{f})", "error", "see docs/targets.md", False, f"tools/vcan-run exited {r.returncode} "
                     f"without results") for n, m, f, _ in selected]
        return {}
    data = json.loads(out.read_text())
    for d in data["rows"]:
        d["how"] = d["how"] + " [ran inside the UML guest]" if data["info"].get("guest") == "yes" else d["how"]
        rows.append(Row(d["figure"], d["value"], d["target"], d["ok"], d["how"]))
    times.update(data["times"])
    return data["info"]


def main() -> int:
    args = sys.argv[1:]
    quick = "--quick" in args
    only = None
    if "--only" in args:
        only = set(args[args.index("--only") + 1].split(","))
    part = Path(args[args.index("--vcan-part") + 1]) if "--vcan-part" in args else None
    selected = [f for f in FIGURES if only is None or f[0] in only or f[0].rstrip("b") in only]
    t0 = time.perf_counter()
    rows: list[Row] = []
    times: dict[str, float] = {}
    guest_info: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="ddrive-bench-") as d:
        work = Path(d)
        info = machine(work)
        if part is not None:  # the vcan0 share, for a native run.py outside
            run_here(selected, work, quick, rows, times)
            part.write_text(json.dumps({
                "rows": [{"figure": r.figure, "value": r.value, "target": r.target, "ok": r.ok, "how": r.how}
                         for r in rows],
                "times": times,
                "info": info | {"guest": "yes" if info["inside the UML guest"].startswith("yes") else "no"},
            }))
            return 0
        if have_vcan0():
            run_here(selected, work, quick, rows, times)
        else:
            run_here([f for f in selected if not f[3]], work, quick, rows, times, " natively")
            vcan = [f for f in selected if f[3]]
            if vcan:
                guest_info = run_in_guest(vcan, work, quick, rows, times)
    # by figure number; stable, so a figure's rows keep their order (1, 1a, then 1b from the bus part)
    rows.sort(key=lambda r: int(m.group()) if (m := re.match(r"\d+", r.figure)) else 99)
    if guest_info:
        info["figures 1b, 4, 5 ran in"] = (f"the UML guest: {guest_info.get('kernel', '?')}, nproc "
                                           f"{guest_info.get('nproc', '?')}")
    total = time.perf_counter() - t0
    print(table_text(rows))
    print()
    print("how each was measured:")
    for row in rows:
        print(f"- {row.figure}: {row.how}")
    print()
    for k, v in info.items():
        print(f"{k}: {v}")
    if only is None:
        write_doc(rows, info, times, total)
        print(f"\nwrote {rel(DOC)} and docs/step-response.png ({total:.0f} s)")
    misses = [r for r in rows if r.ok is False]
    if misses:
        print(f"bench: {len(misses)} figure(s) MISS: " + "; ".join(f"{r.figure} = {r.value}" for r in misses),
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
