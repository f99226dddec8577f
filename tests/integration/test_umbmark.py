"""`ddrive umbmark` on robots/realistic.ini over vcan0: the E_b and E_d it measures
against SIM_TRUTH are those the robot file's imperfections imply (docs/imperfections.md
§1, §10), and --apply writes the corrected track and wheel-diameter ratio, after which the
systematic error is much smaller."""
from __future__ import annotations

import json
import re

from conftest import ROOT
from test_cli import ddrive

REALISTIC = ROOT / "robots" / "realistic.ini"


def _imperfections() -> dict[str, float]:
    out, section = {}, ""
    for raw in REALISTIC.read_text().splitlines():
        line = raw.split(";")[0].strip()
        if line.startswith("["):
            section = line.strip("[]")
        elif "=" in line and section in ("imperfections", "body"):
            key, value = (s.strip() for s in line.split("=", 1))
            out[key] = float(value)
    return out


def test_umbmark_on_realistic_robot_measures_its_imperfections(sim, bus, tmp_path):
    imp = _imperfections()
    want_ed = imp["wheel_radius_right_m"] / imp["wheel_radius_left_m"]
    want_eb = imp["effective_track_m"] / imp["wheel_separation_m"]
    sim("--robot", str(REALISTIC))
    ddrive("enable")
    result = tmp_path / "umbmark.json"
    r = ddrive("umbmark", "1", "--runs", "1", "--speed", "0.4", "--apply", "--json", str(result),
               timeout=400)
    out = r.stdout
    got = json.loads(result.read_text())
    print(out)
    # first order in alpha, beta (docs/imperfections.md §10) plus the other imperfections:
    # E_b - 1 = 0.02 within a quarter, E_d - 1 = 0.003 within a third
    assert abs(got["e_b"] - want_eb) < 0.005, out
    assert abs(got["e_d"] - want_ed) < 0.001, out
    # --apply: the track and the ratio now in force are the corrected ones (DBC scale 1e-6)
    assert "set wheel_separation" in out and "set wheel_diameter_ratio" in out
    now = float(re.findall(r"\d+\.\d+", ddrive("param", "get", "wheel_separation").stdout)[0])
    assert abs(now - got["corrected_track_m"]) < 2e-6, out
    ratio = float(re.findall(r"\d+\.\d+", ddrive("param", "get", "wheel_diameter_ratio").stdout)[0])
    assert abs(ratio - got["e_d"]) < 2e-6, out  # composed with the default 1.0
    # the firmware now uses them: UMBmark again, the systematic error is much smaller
    ddrive("enable")
    again = tmp_path / "again.json"
    r2 = ddrive("umbmark", "1", "--runs", "1", "--speed", "0.4", "--json", str(again), timeout=400)
    after = json.loads(again.read_text())
    print(r2.stdout)
    assert after["e_max_syst_mm"] * 3 <= got["e_max_syst_mm"], (out, r2.stdout)
    assert abs(after["e_b"] - 1) < abs(got["e_b"] - 1) / 3, r2.stdout
    assert abs(after["e_d"] - 1) < abs(got["e_d"] - 1) / 3, r2.stdout
