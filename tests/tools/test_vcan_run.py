"""tools/vcan-run itself, on this host: the guest path is forced with --mode uml
where the kernel has no vcan, so these run wherever user-mode-linux is installed."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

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


def _running(pattern: str) -> str:
    """`pgrep -a -f pattern`: the processes whose command line matches, one a line."""
    return subprocess.run(["pgrep", "-a", "-f", pattern], capture_output=True, text=True,
                          check=False).stdout


def _gone(pattern: str, timeout: float = 60.0) -> str:
    """Wait until no process matches pattern; return what still matched at the timeout."""
    deadline = time.monotonic() + timeout
    while (left := _running(pattern)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return left


def test_timeout_kills_everything_and_returns_124():
    """Only what this test started is checked: other guests may run on this host."""
    mark = f"ddrive-sleep-{uuid.uuid4().hex[:8]}"
    sleep_s = 600
    t0 = time.monotonic()
    runner = subprocess.Popen([RUN, "--mode", MODE, "--timeout", "3", "--", "bash", "-c",
                               f"exec -a {mark} sleep {sleep_s}"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT / "tests")
    # the guest of this runner: tools/vcan-run names it umid=ddrive-<its pid>
    guest = f"umid=ddrive-{runner.pid}( |$)"
    _, err = runner.communicate(timeout=sleep_s / 2)
    assert runner.returncode == 124, err
    assert time.monotonic() - t0 < sleep_s / 2, "the command ran on past --timeout"
    left = _gone(mark)
    assert left == "", f"processes left behind: {left}"
    if HAVE_UML:
        left = _gone(guest)
        assert left == "", f"this test's guest is still running: {left}"


def test_bad_arguments_exit_2():
    r = subprocess.run([RUN, "--timeout", "abc", "--", "true"], capture_output=True, text=True, check=False)
    assert r.returncode == 2 and "--timeout" in r.stderr
    assert subprocess.run([RUN], capture_output=True, check=False).returncode == 2


def test_help_is_the_usage_text_only():
    r = subprocess.run([RUN, "--help"], capture_output=True, text=True, check=False)
    assert r.returncode == 0 and r.stdout.startswith("tools/vcan-run - ")
    assert "set -u" not in r.stdout and "#" not in r.stdout


def test_the_command_starts_with_sigint_at_its_default():
    """Defect 21: in the guest, the command was a background job with SIGINT ignored."""
    r = run("--", sys.executable, "-c", "import signal; print(signal.getsignal(signal.SIGINT))")
    assert r.returncode == 0, r.stderr
    assert "default_int_handler" in r.stdout


@pytest.mark.parametrize(("sig", "status"), [("SIGINT", 130), ("SIGTERM", 143), ("SIGHUP", 129)])
def test_a_signal_to_the_runner_reaches_a_python_program(sig, status):
    """Ctrl-C (or SIGTERM, SIGHUP) to the runner ends the program as it would here:
    Python's KeyboardInterrupt for SIGINT, the default action for the others."""
    code = "import sys, time; print('ready', flush=True); time.sleep(600)"
    runner = subprocess.Popen([RUN, "--mode", MODE, "--timeout", "300", "--", sys.executable,
                               "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, cwd=ROOT / "tests")
    try:
        assert runner.stdout is not None
        assert runner.stdout.readline().strip() == "ready"  # the event: the program is up
        runner.send_signal(getattr(signal, sig))
        _, err = runner.communicate(timeout=120)
    finally:
        if runner.poll() is None:
            runner.kill()
            runner.communicate()
    assert runner.returncode == status, err
    if sig == "SIGINT":
        assert "KeyboardInterrupt" in err
