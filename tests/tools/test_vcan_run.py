"""tools/vcan-run itself, on this host: the guest path is forced with --mode uml
where the kernel has no vcan, so these run wherever user-mode-linux is installed."""
from __future__ import annotations

import os
import shutil
import subprocess
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RUN = str(ROOT / "tools" / "vcan-run")
HAVE_UML = shutil.which("linux.uml") is not None
MODE = "uml" if HAVE_UML else "auto"


def run(*args: str, timeout: float = 60, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([RUN, "--mode", MODE, *args], capture_output=True, text=True, check=False,
                          timeout=timeout, env=env, cwd=ROOT / "tests")


def test_inner_exit_status_is_returned():
    assert run("--", "false").returncode != 0
    assert run("--", "sh", "-c", "exit 7").returncode == 7
    assert run("--", "true").returncode == 0


def test_vcan0_is_up_and_cwd_env_and_streams_pass_through():
    env = dict(os.environ, DDRIVE_MARK="m-42")
    r = run("--", "sh", "-c", 'ip link show vcan0; pwd; echo "$DDRIVE_MARK"; echo to-stderr >&2',
            env=env)
    assert r.returncode == 0, r.stderr
    assert "vcan0" in r.stdout and "UP" in r.stdout
    assert str(ROOT / "tests") in r.stdout
    assert "m-42" in r.stdout
    assert "to-stderr" in r.stderr and "to-stderr" not in r.stdout


def test_timeout_kills_everything_and_returns_124():
    mark = f"ddrive-sleep-{uuid.uuid4().hex[:8]}"
    t0 = time.monotonic()
    r = run("--timeout", "3", "--", "bash", "-c", f"exec -a {mark} sleep 120")
    assert r.returncode == 124
    assert time.monotonic() - t0 < 30
    time.sleep(0.5)
    left = subprocess.run(["pgrep", "-f", mark], capture_output=True, text=True, check=False).stdout
    assert left == "", f"processes left behind: {left}"
    if HAVE_UML:
        assert subprocess.run(["pgrep", "-f", "ddrive-uml"], capture_output=True, check=False).returncode != 0


def test_bad_arguments_exit_2():
    r = subprocess.run([RUN, "--timeout", "abc", "--", "true"], capture_output=True, text=True, check=False)
    assert r.returncode == 2 and "--timeout" in r.stderr
    assert subprocess.run([RUN], capture_output=True, check=False).returncode == 2
