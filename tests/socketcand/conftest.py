"""Fixtures of the socketcand tests: simulators that serve their bus over TCP
(``ddrive-sim --socketcand 0``), and raw protocol clients. No vcan, no guest: these run
natively (make socketcand-test).
"""
from __future__ import annotations

import select
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "build" / "rel" / "ddrive-sim"
DDRIVE = Path(sys.executable).parent / "ddrive"

SIM_STEP, SIM_CLOCK = 0x1D, 0x1E


@pytest.fixture(autouse=True)
def _socketcand_fixture_env(monkeypatch: pytest.MonkeyPatch) -> None:
    """The ddrive_lockstep fixture (ddrive.pytest_plugin) of these tests starts its
    simulator with --socketcand (only here: autouse in this directory)."""
    monkeypatch.setenv("DDRIVE_INTERFACE", "socketcand")
    monkeypatch.setenv("DDRIVE_SIM", str(SIM))


class Sim:
    """A started ddrive-sim; ``port`` is the one its ``socketcand 127.0.0.1:PORT`` line says."""

    def __init__(self, argv: list[str], serve: bool = True):
        self.argv = argv
        self.p = subprocess.Popen(
            argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.port = 0
        self.err = ""
        if serve:
            line = self.line("socketcand ")
            self.port = int(line.split(":")[-1])

    def line(self, text: str, timeout: float = 30.0) -> str:
        """stdout up to a line containing text (the test fails on exit or timeout)."""
        assert self.p.stdout is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            r, _, _ = select.select([self.p.stdout], [], [], 0.1)
            if r:
                out = self.p.stdout.readline()
                if text in out:
                    return out
                if out == "":
                    break
        self.stop()
        pytest.fail(f"{' '.join(self.argv)}: no line with {text!r}: {self.err}")

    def stderr_line(self, text: str, timeout: float = 60.0) -> str:
        """stderr up to a line containing text, while the process runs."""
        assert self.p.stderr is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            r, _, _ = select.select([self.p.stderr], [], [], 0.1)
            if r:
                out = self.p.stderr.readline()
                self.err += out
                if text in out:
                    return out
                if out == "":
                    break
        pytest.fail(f"no stderr line with {text!r}; stderr so far: {self.err}")

    def stop(self) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
        try:
            rc = self.p.wait(30)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait()
            pytest.fail(f"{' '.join(self.argv)} ignored SIGTERM")
        for f in (self.p.stdout, self.p.stderr):
            if f is not None:
                if f is self.p.stderr:
                    self.err += f.read()
                f.close()
        return rc


@pytest.fixture
def sims() -> Iterator[list[Sim]]:
    """Simulators a test starts (``start(sims, ...)``), stopped at teardown."""
    started: list[Sim] = []
    yield started
    for s in started:
        if s.p.poll() is None:
            s.stop()


def start(sims: list[Sim], *args: str, serve: bool = True) -> Sim:
    argv = [str(SIM), *(["--socketcand", "0"] if serve else []), *map(str, args)]
    s = Sim(argv, serve=serve)
    sims.append(s)
    return s


class Raw:
    """A socketcand client speaking the protocol's text itself."""

    def __init__(self, port: int, rcvbuf: int | None = None):
        self.s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf is not None:
            self.s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.s.connect(("127.0.0.1", port))
        self.buf = b""

    def send(self, text: str) -> None:
        self.s.sendall(text.encode())

    def msg(self, timeout: float = 30.0) -> str | None:
        """The next ``< ... >`` (None at EOF); the test fails after timeout."""
        deadline = time.monotonic() + timeout
        while b">" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                pytest.fail(f"no message within {timeout} s (have {self.buf[:80]!r})")
            r, _, _ = select.select([self.s], [], [], left)
            if not r:
                continue
            try:
                chunk = self.s.recv(65536)
            except ConnectionResetError:
                chunk = b""
            if not chunk:
                return None
            self.buf += chunk
        end = self.buf.index(b">") + 1
        out, self.buf = self.buf[:end].decode(), self.buf[end:]
        return out.strip()

    def raw_mode(self, bus: str = "vcan0") -> None:
        assert self.msg() == "< hi >"
        self.send(f"< open {bus} >")
        assert self.msg() == "< ok >"
        self.send("< rawmode >")
        assert self.msg() == "< ok >"

    def frames_until(self, can_id: int, timeout: float = 30.0) -> list[tuple[int, str, bytes]]:
        """(id, stamp text, data) of each frame, up to and including the first with can_id."""
        out = []
        while True:
            m = self.msg(timeout)
            assert m is not None, "the server closed the connection"
            if not m.startswith("< frame "):
                continue
            f = parse_frame(m)
            out.append(f)
            if f[0] == can_id:
                return out

    def close(self) -> None:
        self.s.close()


def parse_frame(m: str) -> tuple[int, str, bytes]:
    words = m[1:-1].split()
    assert words[0] == "frame" and len(words) in (3, 4), m
    return int(words[1], 16), words[2], bytes.fromhex(words[3] if len(words) == 4 else "")


def grant_text(steps: int, node: int = 1, seq: int = 0) -> str:
    data = struct.pack("<HB", steps, seq)
    return f"< send {node << 5 | SIM_STEP:03X} 3 " + " ".join(f"{b:x}" for b in data) + " >"


@pytest.fixture
def raws() -> Iterator[list[Raw]]:
    opened: list[Raw] = []
    yield opened
    for r in opened:
        r.close()


def connect(raws: list[Raw], port: int, **kw: object) -> Raw:
    r = Raw(port, **kw)  # type: ignore[arg-type]
    raws.append(r)
    return r
