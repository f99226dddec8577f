"""A 100 A-class drive (issue 28 defect 14): the trial user's 25 kg base, 24 V motors of
80 A stall current, configures from its robot file alone (the derived current_limit 56 A
was refused at 30 A), and a wheel step without acceleration limits runs at that current
limit, above the old 30 A over-current cap, without a fault."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

from conftest import BUILD, ROOT

sys.path.insert(0, str(ROOT / "tools" / "bench"))
from common import wheel_step_log

SIM = BUILD / "ddrive-sim"
ROBOT = """[body]
mass_kg = 25
yaw_inertia_kg_m2 = 0.8
wheel_separation_m = 0.45
[wheel]
radius_m = 0.04
[motor]
resistance_ohm = 0.299
torque_constant_nm_per_a = 0.05
back_emf_v_s_per_rad = 0.05
gear_ratio = 20
[battery]
voltage_v = 24
"""


def test_80_a_stall_robot_configures_and_steps_at_its_current_limit(tmp_path: Path) -> None:
    robot = tmp_path / "big.ini"
    robot.write_text(ROBOT)
    fac = json.loads(subprocess.run([SIM, "--print-factory", "--robot", robot], capture_output=True,
                                    text=True, check=True, timeout=60).stdout)
    limit = fac["params"]["current_limit"]
    assert limit == 56.187  # 70 % of 24 V / 0.299 ohm
    log = wheel_step_log(0.6 * fac["figures"]["top_wheel_speed_rad_s"], 0.2, 0.6).write(tmp_path / "step.log")
    out = tmp_path / "run.csv"
    subprocess.run([SIM, "--robot", robot, "--replay", log, "--speed", "0", "--duration", "0.6", "--log", out],
                   check=True, timeout=120)
    rows = list(csv.DictReader(out.open()))
    peak = max(abs(float(r["left_current"])) for r in rows)
    faults = 0
    for r in rows:
        faults |= int(r["faults"])
    assert faults == 0
    assert 30.0 < peak <= 1.5 * limit  # the step ran into its limit, past the old cap, and never tripped
