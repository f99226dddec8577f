"""System-test fixtures: processes on vcan0 and python-can buses that cannot leak.

These tests run through tools/vcan-run (make integration-test), so vcan0 is up:
natively, or inside the user-mode Linux guest.
"""
from __future__ import annotations

import gc
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import pytest

ROOT = Path(__file__).resolve().parents[2]
BUILD = ROOT / "build" / "rel"
sys.path.insert(0, str(ROOT / "tests" / "support"))  # `import candump` (candump -L logs)
CHANNEL = os.environ.get("DDRIVE_CHANNEL", "vcan0")
# DDRIVE_PIL_ELF=build/pil-m0/ddrive-fw.elf: every closed-loop ddrive-sim a test spawns runs
# that image in QEMU (--pil, docs/pil.md) instead of the built-in firmware
PIL_ELF = os.environ.get("DDRIVE_PIL_ELF")


def _sigterm_as_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}: the suite's time limit (tools/vcan-run --timeout)")


# vcan-run's time limit sends SIGTERM: end like Ctrl-C, so pytest still prints what failed
signal.signal(signal.SIGTERM, _sigterm_as_interrupt)


def pil_argv(argv: list[str]) -> list[str]:
    """argv with --pil PIL_ELF when it starts a closed-loop ddrive-sim and the switch is on."""
    if not PIL_ELF or Path(argv[0]).name != "ddrive-sim" or "--pil" in argv:
        return argv
    if any(a in ("--open-loop", "--print-factory", "--help") for a in argv):
        return argv
    return [*argv, "--pil", str(ROOT / PIL_ELF)]


def _children() -> set[int]:
    """PIDs of this pytest process's live (non-zombie) children."""
    me = str(os.getpid())
    kids = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[1] == me and fields[0] != "Z":
            kids.add(int(d.name))
    return kids


class Proc:
    """A started process with its output lines collected."""

    def __init__(self, argv: list[str], name: str):
        self.argv = argv
        self.name = name
        self.p = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
        )
        self.out: list[str] = []

    def wait_line(self, text: str, timeout: float = 120.0) -> str:
        """Read stdout until a line containing text; fail the test on timeout or exit."""
        assert self.p.stdout is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            r, _, _ = select.select([self.p.stdout], [], [], 0.1)
            if r:
                line = self.p.stdout.readline()
                if line == "" and self.p.poll() is not None:
                    break
                self.out.append(line)
                if text in line:
                    return line
        err = self.p.stderr.read() if self.p.poll() is not None and self.p.stderr else ""
        pytest.fail(f"{self.name}: no line with {text!r} within {timeout}s; stderr: {err}")

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 60.0) -> int:
        if self.p.poll() is None:
            self.p.send_signal(sig)
        try:
            return self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait()
            pytest.fail(f"{self.name} ignored signal {sig} for {timeout}s")


@pytest.fixture
def spawn() -> Iterator[Callable[..., Proc]]:
    """Start processes for a test; each is stopped at teardown, and the test fails
    if one had to be killed or any child of pytest is still alive afterwards."""
    procs: list[Proc] = []

    def start(argv: list[str], name: str | None = None) -> Proc:
        pr = Proc(pil_argv([str(a) for a in argv]), name or Path(str(argv[0])).name)
        procs.append(pr)
        return pr

    yield start
    for pr in procs:
        pr.stop()
        for f in (pr.p.stdout, pr.p.stderr):
            if f:
                f.close()


@pytest.fixture
def bus() -> Iterator[can.BusABC]:
    """A python-can SocketCAN bus on vcan0, shut down at teardown."""
    b = can.Bus(interface="socketcan", channel=CHANNEL)
    yield b
    b.shutdown()


@pytest.fixture(autouse=True)
def no_leaks() -> Iterator[None]:
    """Fail a test that leaves a child process running or a bus open."""
    before = _children()
    yield
    # a child the test stopped may take a moment to be gone: wait for that, not a guess
    deadline = time.monotonic() + 30.0
    while (leaked := _children() - before) and time.monotonic() < deadline:
        time.sleep(0.05)
    for pid in leaked:
        os.kill(pid, signal.SIGKILL)
    gc.collect()
    open_buses = [
        o for o in gc.get_objects() if isinstance(o, can.BusABC) and not getattr(o, "_is_shutdown", True)
    ]
    for b in open_buses:
        b.shutdown()
    assert not leaked, f"test leaked processes {sorted(leaked)}"
    assert not open_buses, f"test leaked {len(open_buses)} open CAN bus(es)"


@pytest.fixture
def sim(spawn, bus, tmp_path):
    """Start ddrive-sim (real time, --truth, a fresh NVM file) and wait for its heartbeat."""
    from simbus import wait_for

    def start(*extra: str, nvm=None):
        nvm = nvm or tmp_path / "nvm.bin"
        pr = spawn([BUILD / "ddrive-sim", "--channel", CHANNEL, "--truth", "--nvm", nvm, *extra],
                   "ddrive-sim")
        wait_for(bus, "HEARTBEAT", timeout=120)
        return pr
    return start
