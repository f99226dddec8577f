"""Host-script scenarios (docs/campaigns.md §3): a Python function drives a lockstepped
ddrive.Robot on each run's own simulator (socketcand on an ephemeral port, no vcan)."""
from __future__ import annotations

import json
from pathlib import Path

from conftest import ROOT, SIM, env_with
from ddrive.campaign.engine import read_rows
from test_campaign import run_cli, stable

SCRIPTS = '''
def drive_then_estop(robot, args, rng):
    robot.enable()
    robot.drive(float(args["speed"]), 0.0, duration=0.5)
    t = robot.clock.now()
    robot.estop()
    robot.clock.sleep(0.3)
    return {"estop_at_s": t, "noise": rng.random(), "x": robot.truth.x}


def boom(robot, args, rng):
    robot.enable()
    raise RuntimeError("boom")


def hang(robot, args, rng):
    robot.enable()
    while True:  # simulated time passes, the script never returns
        robot.clock.sleep(0.05)
'''


def spec_file(tmp: Path, scenarios: str, expect: str = "", repeat: int = 1, timeout_s: float = 120) -> Path:
    (tmp / "scripts.py").write_text(SCRIPTS)
    spec = tmp / "hs.toml"
    spec.write_text(f"""
[campaign]
seed = 5
repeat = {repeat}
batch = 1
timeout_s = {timeout_s}
robots = ["{ROOT / 'robots' / 'realistic.ini'}"]

[dispersion.speed]
dist = "uniform"
min = 0.2
max = 0.4

[dispersion.goal_x]
dist = "uniform"
min = 0.3
max = 0.8
{scenarios}
{expect}
""")
    return spec


ESTOP = """
[[scenario]]
name = "estop"
kind = "host-script"
script = "scripts.py:drive_then_estop"
args = { speed = "$speed" }
"""
UMB = """
[[scenario]]
name = "umb"
kind = "host-script"
script = "ddrive.campaign.scripts:umbmark_then_goto"
[scenario.args]
side_m = 0.5
goal_x = "$goal_x"
goal_y = 0.2
"""
EXPECT = """
[[expect]]
name = "goal_error_mm"
value = "result('goal_error_mm')"
scenarios = ["umb"]
max = 30.0
[[expect]]
name = "estop_state_s"
value = "first('state', 'ESTOP') - result('estop_at_s')"
scenarios = ["estop"]
min = 0.0
max = 0.05
[[expect]]
name = "moved_m"
value = "travel()"
min = 0.05
"""


def test_host_script_runs_are_rows_with_measured_values_the_same_on_every_engine(tmp_path: Path) -> None:
    spec = spec_file(tmp_path, ESTOP + UMB, EXPECT, repeat=2)
    local, lc = tmp_path / "local", tmp_path / "lc"
    run_cli("campaign", "run", spec, "-o", local, "--workers", "2")
    run_cli("campaign", "run", spec, "-o", lc, "--engine", "dask", "--workers", "1")
    a, b = read_rows(local), read_rows(lc)
    assert [r["scenario"] for r in a] == ["estop", "umb", "estop", "umb"]
    assert all(r["verdict"] == "pass" for r in a), [(r["failed"], r["error"]) for r in a]
    assert stable(a) == stable(b)
    for r in a:
        values = json.loads(r["script_values"])
        assert r["sim_args"].startswith("--lockstep --channel vcan0 --socketcand 0 ")
        assert r["e.inv_estop"] == 0.0 and r["e.inv_pwm_states"] == 0.0
        if r["scenario"] == "umb":
            assert set(values) == {"e_b", "e_d", "goal_error_mm", "goal_s"}
            assert abs(values["e_b"] - 0.204 / 0.2) < 0.003, values
            assert r["e.goal_error_mm"] == values["goal_error_mm"]
        else:
            assert set(values) == {"estop_at_s", "noise", "x"}
    # the two repetitions drew different values, so they are different runs
    assert a[0]["script_values"] != a[2]["script_values"]
    r = run_cli("campaign", "rerun", local, 2)
    assert "identical to the stored row" in r.stdout
    kept = local / "rerun" / "2"
    for f in ("robot.ini", "run.csv", "tx.log", "host.log", "script.json"):
        assert (kept / f).is_file(), f
    from ddrive.dbc import Protocol

    estop_id = Protocol.load().frame_id("ESTOP", 1)
    assert any(line.split()[2].startswith(f"{estop_id:03X}#")
               for line in (kept / "host.log").read_text().splitlines())


def stop_recording_sim(tmp: Path) -> Path:
    """A ddrive-sim wrapper that notes each simulator it starts (started.PID) and how it
    ended (exited.PID: its status), passing SIGTERM on."""
    w = tmp / "recording-sim"
    w.write_text(f"""#!/bin/bash
{SIM} "$@" &
pid=$!
term=0
trap 'term=1; kill -TERM $pid' TERM INT
touch {tmp}/started.$pid
wait $pid; rc=$?
if [ $term = 1 ]; then wait $pid; rc=$?; fi  # the first wait was the trap's
echo $rc > {tmp}/exited.$pid
exit $rc
""")
    w.chmod(0o755)
    return w


def test_a_script_that_raises_or_hangs_is_an_error_row_its_simulator_stopped(tmp_path: Path) -> None:
    scenarios = ESTOP + """
[[scenario]]
name = "boom"
kind = "host-script"
script = "scripts.py:boom"

[[scenario]]
name = "hang"
kind = "host-script"
script = "scripts.py:hang"
"""
    # the hang ends at the run's timeout: long enough that no honest run on a loaded
    # machine reaches it (the estop run takes about a second)
    spec = spec_file(tmp_path, scenarios, timeout_s=12)
    out = tmp_path / "out"
    r = run_cli("campaign", "run", spec, "-o", out, "--workers", "2",
                env=env_with(DDRIVE_SIM=str(stop_recording_sim(tmp_path))))
    rows = read_rows(out)
    assert [x["scenario"] for x in rows] == ["estop", "boom", "hang"]
    assert rows[0]["verdict"] == "pass", rows[0]["error"]
    assert rows[1]["verdict"] == "error" and rows[1]["error"] == "host script: RuntimeError: boom"
    assert rows[2]["verdict"] == "error" and "timeout" in rows[2]["error"], rows[2]["error"]
    assert "2 error" in r.stdout
    started = sorted(p.name.split(".")[1] for p in tmp_path.glob("started.*"))
    exited = {p.name.split(".")[1]: p.read_text().strip() for p in tmp_path.glob("exited.*")}
    assert len(started) >= 3 and sorted(exited) == started  # (and the spec check's own)
    assert set(exited.values()) == {"0"}, exited  # each stopped by SIGTERM, cleanly


def test_a_simulator_that_does_not_start_is_an_error_row(tmp_path: Path) -> None:
    w = tmp_path / "no-lockstep-sim"  # the spec check's runs work, the runs' do not
    w.write_text(f"""#!/bin/bash
case " $* " in *" --lockstep "*) echo "ddrive-sim: cannot start" >&2; exit 2 ;; esac
exec {SIM} "$@"
""")
    w.chmod(0o755)
    out = tmp_path / "out"
    run_cli("campaign", "run", spec_file(tmp_path, ESTOP), "-o", out, env=env_with(DDRIVE_SIM=str(w)))
    (row,) = read_rows(out)
    assert row["verdict"] == "error"
    assert row["error"] == ("host script: SimStartError: ddrive-sim --lockstep did not start: "
                            "ddrive-sim: cannot start")
