"""tools/demo (what `make demo` runs) keeps its promise: one summary line on stdout,
with progress on one line updated in place only when stdout is a terminal."""
from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEMO = str(ROOT / "tools" / "demo")
SUMMARY = re.compile(r"^demo: 0\.3 m square at 0\.3 m/s: odometry vs truth [0-9.]+ mm, [0-9.]+ deg; "
                     r"closing error \(odometry\) [0-9.]+ mm; plot out/demo\.png, bus log out/demo\.blf$")
ENV = dict(os.environ, DEMO_SIDE="0.3", DEMO_SPEED="0.3")


def test_demo_into_a_pipe_prints_the_summary_line_only():
    r = subprocess.run([DEMO], capture_output=True, text=True, check=False, timeout=900, cwd=ROOT,
                       env=ENV)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == 1 and SUMMARY.match(lines[0]), r.stdout
    assert r.stderr == ""


def test_demo_on_a_terminal_shows_progress_in_place_then_the_summary():
    leader, follower = os.openpty()
    proc = subprocess.Popen([DEMO], stdout=follower, stderr=subprocess.PIPE, cwd=ROOT, env=ENV)
    os.close(follower)
    out = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # EIO: the last writer has gone
            break
        if not chunk:
            break
        out += chunk
    os.close(leader)
    _, err = proc.communicate(timeout=900)
    assert proc.returncode == 0, err
    text = out.decode().replace("\r\n", "\n")
    assert text.count("\n") == 1 and text.endswith("\n"), text  # one line, rewritten in place
    shown = text.rstrip("\n").split("\r\x1b[K")
    assert "demo: building ..." in shown and any(s.startswith("demo: driving") for s in shown), shown
    assert SUMMARY.match(shown[-1]), shown
