"""`ddrive campaign`: the same rows on every engine, resume after SIGINT, a killed worker,
error rows for runs that crash, hang or fail to start, rerun bit for bit, bad specs."""
from __future__ import annotations

import math
import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest
from conftest import DDRIVE, GENEROUS_S, ROOT, Cluster, env_with, gate_sim, wait_for
from ddrive.campaign.engine import VOLATILE, read_rows

QUICK = ROOT / "campaigns" / "quick.toml"


def tiny(tmp: Path, repeat: int = 3, batch: int = 2, timeout_s: float = 60, extra: str = "") -> Path:
    """12 short runs (2 scenarios x 2 faults x 3 repetitions) on the default robot."""
    spec = tmp / "tiny.toml"
    spec.write_text(f"""
[campaign]
name = "tiny"
seed = 3
repeat = {repeat}
batch = {batch}
timeout_s = {timeout_s}
robots = ["{ROOT / 'robots' / 'default.ini'}"]

[dispersion."body.mass_kg"]
dist = "uniform"
min = 3.5
max = 4.5

[[scenario]]
name = "drive"
duration_s = 1.0
frames = [
  {{ t = 0.002, msg = "SET_STATE", request = "ENABLE" }},
  {{ t = 0.01, every = 0.02, until = 1.0, msg = "CMD_VELOCITY", linear = 0.3, angular = 0.2 }},
]

[[scenario]]
name = "idle"
duration_s = 0.5
frames = []

[[fault]]
kind = "none"
[[fault]]
kind = "battery-sag"
at = 0.3
arg = "8.0"

[[expect]]
name = "moved_m"
value = "travel()"
scenarios = ["drive"]
faults = ["none"]
min = 0.1
{extra}
""")
    return spec


def run_cli(*args: Any, env: dict[str, str] | None = None, check: bool = True) -> subprocess.CompletedProcess[str]:
    r = subprocess.run([DDRIVE, *map(str, args)], capture_output=True, text=True, timeout=GENEROUS_S,
                       env=env, check=False)
    if check:
        assert r.returncode == 0, r.stderr
    return r


def stable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without what may differ between engines (timings, the rerun command's DIR);
    NaN made comparable."""
    return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()
             if k not in VOLATILE} for r in rows]


def test_quick_campaign_gives_the_same_rows_on_every_engine(tmp_path: Path, cluster_factory: Any) -> None:
    local, lc, real = tmp_path / "local", tmp_path / "localcluster", tmp_path / "cluster"
    run_cli("campaign", "run", QUICK, "-o", local, "--workers", "2")
    run_cli("campaign", "run", QUICK, "-o", lc, "--engine", "dask", "--workers", "1")  # worker count too
    cluster: Cluster = cluster_factory(2)
    assert all(a.startswith("tcp://127.0.0.1:") for a in cluster.listening), cluster.listening
    run_cli("campaign", "run", QUICK, "-o", real, "--engine", "dask", "--scheduler", cluster.address)
    a, b, c = (read_rows(d) for d in (local, lc, real))
    assert [r["run_id"] for r in a] == list(range(36))
    assert not [r for r in a if r["verdict"] == "error"], [r["error"] for r in a if r["error"]]
    assert stable(a) == stable(b) == stable(c)
    assert all(r["command"] == f"ddrive campaign rerun {local} {r['run_id']}" for r in a)


def test_rerun_reproduces_a_run_bit_for_bit_and_keeps_its_logs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_cli("campaign", "run", tiny(tmp_path), "-o", out, "--workers", "1")
    row = read_rows(out)[5]
    r = run_cli("campaign", "rerun", out, 5)
    assert "identical to the stored row" in r.stdout
    kept = out / "rerun" / "5"
    for f in ("robot.ini", "scenario.log", "run.csv", "tx.log"):
        assert (kept / f).is_file()
    import hashlib

    assert hashlib.sha256((kept / "run.csv").read_bytes()).hexdigest() == row["csv_sha256"]


def test_a_rerun_that_differs_is_reported(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_cli("campaign", "run", tiny(tmp_path), "-o", out, "--workers", "1")
    # tamper with the stored row's checksum: the rerun must notice
    import pyarrow.parquet as pq

    part = next((out / "results").glob("part-*.parquet"))
    t = pq.read_table(part).to_pylist()
    t[0]["csv_sha256"] = "0" * 64
    import pyarrow as pa

    pq.write_table(pa.Table.from_pylist(t, schema=pq.read_schema(part)), part)
    r = run_cli("campaign", "rerun", out, t[0]["run_id"], check=False)
    assert r.returncode == 1 and "differs from the stored row" in r.stderr


def test_sigint_then_run_again_resumes_without_duplicates_or_losses(tmp_path: Path) -> None:
    spec = tiny(tmp_path, batch=1)
    ref = tmp_path / "ref"
    run_cli("campaign", "run", spec, "-o", ref, "--workers", "2")
    wrapper, gate = gate_sim(tmp_path, gated_from=4)  # runs 4.. wait for the gate
    env = env_with(DDRIVE_SIM=str(wrapper), TMPDIR=str(tmp_path))
    out = tmp_path / "out"
    p = subprocess.Popen([DDRIVE, "campaign", "run", spec, "-o", out, "--workers", "2"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for("runs 0..3 in the results",
             lambda: (out / "results").is_dir() and len(list((out / "results").glob("part-*"))) >= 4)
    p.send_signal(signal.SIGINT)
    gate.touch()  # the runs in flight may end; the interrupted campaign does not record them
    _out, err = p.communicate(timeout=GENEROUS_S)
    assert p.returncode == 130, err
    assert "run again to resume" in err
    first = [r["run_id"] for r in read_rows(out)]
    assert len(first) < 12 and len(set(first)) == len(first)
    r = run_cli("campaign", "run", spec, "-o", out, "--workers", "2")
    assert "were already done" in r.stdout
    assert stable(read_rows(out)) == stable(read_rows(ref))


def test_a_campaign_killed_outright_loses_no_finished_run_and_resumes(tmp_path: Path) -> None:
    spec = tiny(tmp_path, batch=1)
    ref = tmp_path / "ref"
    run_cli("campaign", "run", spec, "-o", ref, "--workers", "2")
    wrapper, gate = gate_sim(tmp_path, gated_from=6)
    env = env_with(DDRIVE_SIM=str(wrapper), TMPDIR=str(tmp_path))
    out = tmp_path / "out"
    p = subprocess.Popen([DDRIVE, "campaign", "run", spec, "-o", out, "--workers", "2"], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_for("runs 0..5 in the results",
             lambda: (out / "results").is_dir() and len(list((out / "results").glob("part-*"))) >= 6)
    p.kill()
    p.wait(timeout=GENEROUS_S)
    gate.touch()  # its pool's workers, blocked at the gate, finish and find no parent
    assert [r["run_id"] for r in read_rows(out)] == list(range(6))
    run_cli("campaign", "run", spec, "-o", out, "--workers", "2")
    assert stable(read_rows(out)) == stable(read_rows(ref))


def test_a_killed_worker_costs_nothing(tmp_path: Path, cluster_factory: Any) -> None:
    spec = tiny(tmp_path, batch=1)
    ref = tmp_path / "ref"
    run_cli("campaign", "run", spec, "-o", ref, "--workers", "2")
    wrapper, gate = gate_sim(tmp_path, gated_from=0)
    env = env_with(DDRIVE_SIM=str(wrapper), TMPDIR=str(tmp_path))
    cluster: Cluster = cluster_factory(2, env)
    out = tmp_path / "out"
    p = subprocess.Popen([DDRIVE, "campaign", "run", spec, "-o", out, "--engine", "dask",
                          "--scheduler", cluster.address], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    # both workers hold a run that waits at the gate: kill one of them, then open the gate
    wait_for("a run on each worker", lambda: len(list(tmp_path.glob("ddrive-run*"))) >= 2)
    victim = cluster.workers[0]
    os.kill(victim.pid, signal.SIGKILL)
    victim.wait(timeout=GENEROUS_S)
    gate.touch()
    _out, err = p.communicate(timeout=GENEROUS_S)
    assert p.returncode == 0, err
    rows = read_rows(out)
    assert [r["run_id"] for r in rows] == list(range(12))
    assert stable(rows) == stable(read_rows(ref))


def test_runs_that_crash_hang_or_fail_to_start_are_error_rows(tmp_path: Path) -> None:
    from conftest import SIM

    w = tmp_path / "bad-sim"
    w.write_text(f"""#!/bin/bash
case $(basename "$PWD" | sed -n 's/^ddrive-run\\([0-9]*\\)-.*/\\1/p') in
  0) kill -SEGV $$ ;;
  1) exec sleep 1000 ;;
  2) echo "ddrive-sim: cannot start" >&2; exit 2 ;;
esac
exec {SIM} "$@"
""")
    w.chmod(0o755)
    out = tmp_path / "out"
    # the hang ends at the run's timeout: long enough that no honest run on a loaded machine
    # reaches it (a tiny run takes well under a second)
    r = run_cli("campaign", "run", tiny(tmp_path, timeout_s=20), "-o", out, "--workers", "2",
                env=env_with(DDRIVE_SIM=str(w), TMPDIR=str(tmp_path)))
    rows = read_rows(out)
    assert len(rows) == 12
    assert "killed by SIGSEGV" in rows[0]["error"]
    assert "timeout" in rows[1]["error"]
    assert "exit 2: ddrive-sim: cannot start" in rows[2]["error"]
    assert [r["verdict"] for r in rows[:3]] == ["error"] * 3
    assert all(x["verdict"] != "error" for x in rows[3:])
    assert "3 error" in r.stdout


# a host-script scenario, its script to follow
HS = "[campaign]\nrobots = ['R']\n[[scenario]]\nname='a'\nkind = 'host-script'\n"
BAD = [
    ("[campaign]\nrobots = ['R']\nfoo = 1\n[[scenario]]\nname='a'\nduration_s=1\n", 3, "campaign.foo: unknown key"),
    (("[campaign]\nrobots = ['R']\n[dispersion.x]\ndist = 'normal'\nmean = 1\nsd = 1\n"
     "[[scenario]]\nname='a'\nduration_s=1\n"), 3, "dispersion.x: a normal distribution needs bounds"),
    (("[campaign]\nrobots = ['R']\n[[scenario]]\nname='a'\nduration_s=1\n[[fault]]\nkind = 'wheel-melt'\n"
     "at = 1\n"), 7, "fault[0].kind: "),
    (("[campaign]\nrobots = ['R']\n[[scenario]]\nname='a'\nduration_s=1\n[[expect]]\nname = 'e'\n"
     "value = \"final('no_such_signal')\"\n"), 8, "expect[0].value: no signal 'no_such_signal'"),
    (("[campaign]\nrobots = ['R']\n[[scenario]]\nname='a'\nduration_s=1\n"
     "frames = [\n  { t = 0, msg = 'SET_STATE', request = 'ENABLE' },\n  { t = 0, msg = 'CMD_WARP' },\n]\n"),
     8, "scenario[0].frames[1].msg: no message 'CMD_WARP'"),
    (("[campaign]\nrobots = ['R']\n[dispersion.'body.mass_kgs']\ndist = 'uniform'\nmin = 1\nmax = 2\n"
     "[[scenario]]\nname='a'\nduration_s=1\n"), 3, "body.mass_kgs"),
    ("[campaign]\nrobots = ['R']\n[[scenario]]\nname='a'\nduration_s=1\numbmark = { side_m = 1 }\n", 6,
     "scenario[0].umbmark: leg_slack_s: a number > 0"),
    (HS + "script = 'ddrive.campaign.scripts:no_such'\n", 6,
     "scenario[0].script: no function 'no_such' in ddrive.campaign.scripts"),
    (HS + "script = 'missing.py:f'\n", 6, "scenario[0].script: missing.py: No such file"),
    (HS + "script = 'ddrive.campaign.scripts:umbmark_then_goto'\nframes = []\n", 7,
     "scenario[0].frames: not for a host-script scenario"),
    (HS + "script = 'ddrive.campaign.scripts:umbmark_then_goto'\n[[expect]]\nname = 'e'\n"
     "value = \"result('x')\"\n", 7, "expect[0].scenarios: result() is what a host script returned"),
]


@pytest.mark.parametrize("text, line, what", BAD, ids=["unknown-key", "no-bounds", "fault-kind",
                                                        "no-signal", "no-message", "robot-key",
                                                        "umbmark-keys", "script-no-function",
                                                        "script-no-file", "script-frames",
                                                        "script-result"])
def test_a_bad_spec_is_one_error_line_with_file_line_and_key_before_any_run(
        tmp_path: Path, text: str, line: int, what: str) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text(text.replace("'R'", repr(str(ROOT / "robots" / "default.ini"))))
    out = tmp_path / "out"
    r = run_cli("campaign", "run", spec, "-o", out, check=False)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: {spec}:{line}: "), lines[0]
    assert what in lines[0], lines[0]
    assert not out.exists()


def test_report_has_its_sections_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_cli("campaign", "run", tiny(tmp_path), "-o", out, "--workers", "1")
    run_cli("campaign", "report", out)
    md = (out / "report.md").read_text()
    for section in ("Pass rate per scenario and robot", "Measured values", "Fault injection",
                    "Worst runs"):
        assert section in md
    assert "| battery-sag | drive | ACTIVE |" in md and "UNDERVOLTAGE" in md
    for png in ("pass_rate.png", "distributions.png", "fault_matrix.png"):
        assert (out / "report" / png).stat().st_size > 1000


def test_umbmark_stage_measures_the_robots_errors_and_applies_the_correction(tmp_path: Path) -> None:
    """realistic.ini's true E_b is 0.204 / 0.2 = 1.02, its E_d 0.050075 / 0.049925; figure 14
    reads 1.0198 and 1.00298 on 1 m squares with the exact model."""
    spec = tmp_path / "umb.toml"
    spec.write_text(f"""
[campaign]
robots = ["{ROOT / 'robots' / 'realistic.ini'}"]
timeout_s = 300
[[scenario]]
name = "drive"
duration_s = 1.0
umbmark = {{ side_m = 1.0, runs = 1, speed_m_s = 0.3, turn_rad_s = 1.0, leg_slack_s = 4.0, turn_slack_s = 3.0 }}
frames = [{{ t = 0.002, msg = "SET_STATE", request = "ENABLE" }}]
[[expect]]
name = "ratio_in_force"
value = "final('t')"
""")
    out = tmp_path / "out"
    run_cli("campaign", "run", spec, "-o", out, "--workers", "1")
    (row,) = read_rows(out)
    assert row["verdict"] == "pass", row["error"]
    assert abs(row["umb.e_b"] - 0.204 / 0.2) < 0.002, row["umb.e_b"]
    assert abs(row["umb.e_d"] - 0.050075 / 0.049925) < 0.0005, row["umb.e_d"]
    r = run_cli("campaign", "rerun", out, 0)
    assert "identical to the stored row" in r.stdout
    log = (out / "rerun" / "0" / "scenario.log").read_text().splitlines()
    from ddrive.dbc import Protocol

    proto = Protocol.load()
    writes = [bytes.fromhex(line.split()[2].split("#")[1]) for line in log[1:3]]
    got = {proto.param_by_index(d[1]).name: proto.message("PARAM_REQUEST").decode(d) for d in writes}
    assert got["wheel_separation"]["value_wheel_separation"] == pytest.approx(0.2 * row["umb.e_b"], abs=2e-6)
    assert got["wheel_diameter_ratio"]["value_wheel_diameter_ratio"] == pytest.approx(row["umb.e_d"], abs=2e-6)
