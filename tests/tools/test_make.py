"""A plain `make` on a fresh clone (no venv yet) says in one line to run tools/bootstrap,
instead of failing with a bare "Error 127" (make VENV=<missing dir> stands in for it)."""
from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_make_without_a_venv_says_to_run_bootstrap(tmp_path):
    r = subprocess.run(["make", "--no-print-directory", f"VENV={tmp_path / 'no-venv'}",
                        f"BUILD={tmp_path / 'build'}", "all"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode != 0
    hint = [s for s in r.stderr.splitlines() if "run tools/bootstrap" in s]
    assert len(hint) == 1, r.stderr
    assert "no-venv/bin/python is missing" in hint[0]
    assert "Error 127" not in r.stdout + r.stderr
    assert not (tmp_path / "build" / "gen" / "ddrive_can.c").exists()
