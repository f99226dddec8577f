"""What the CLI matrices share: a simulator session (live or --lockstep) on vcan0, a
recorder of the bus that judges each command by what the robot did (SIM_TRUTH, the
heartbeat, GOAL_STATUS, CALIB_STATUS, a parameter read back), never by its own report."""
from __future__ import annotations

import math
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import can
from conftest import BUILD, CHANNEL, ROOT
from simbus import MSG, decode, msg_id, param_index, payload

DDRIVE = str(ROOT / ".venv" / "bin" / "ddrive")
SIM = BUILD / "ddrive-sim"
#: A generous bound on one event for a loaded 2-core host (never a criterion).
SLOW = 120.0
#: The parameters a command may change for a while (square, umbmark, calibrate) and must
#: leave as it found them when interrupted.
WATCHED = ("max_linear_speed", "max_angular_speed", "motor_resistance", "motor_back_emf",
           "speed_kp", "speed_ki", "wheel_separation", "wheel_diameter_ratio")
STATE = {0: "BOOT", 1: "IDLE", 2: "ACTIVE", 3: "FAULT", 4: "ESTOP", 5: "CALIBRATING"}
GOAL = {0: "NONE", 1: "ACTIVE", 2: "REACHED", 3: "ABORTED"}
CLOCK_ID = msg_id("SIM_CLOCK")
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)  # Linux; root in the guest
HOST_IDS = {msg_id(n) for n in ("CMD_VELOCITY", "CMD_WHEELS", "CMD_GOTO", "SET_STATE")}


class Recorder(can.Listener):
    """The latest decoded frame of each robot message, SIM_TRUTH's path length, the host's
    motion/state frames and the SIM_CLOCKs seen; ``wait(pred)`` waits on frames."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.latest: dict[str, dict[str, Any]] = {}
        self.truth_path_m = 0.0
        self.extent: list[float] | None = None  # SIM_TRUTH's min x, max x, min y, max y
        self.host_frames = 0
        self.clocks = 0
        self.calib_results: list[int] = []
        self.calib_frames = 0
        self.seq = 0  # frames decoded so far
        self.seq_of: dict[str, int] = {}  # message -> seq of its latest frame
        self.responses: list[dict[str, Any]] = []

    def on_message_received(self, msg: can.Message) -> None:
        with self.cond:
            if msg.arbitration_id == CLOCK_ID:
                self.clocks += 1
            if msg.arbitration_id in HOST_IDS:
                self.host_frames += 1
            d = decode(msg)
            if d is not None:
                name, sig = d
                if name == "SIM_TRUTH" and self.extent is not None:
                    e = self.extent
                    self.extent = [min(e[0], sig["x"]), max(e[1], sig["x"]),
                                   min(e[2], sig["y"]), max(e[3], sig["y"])]
                if name == "SIM_TRUTH" and "SIM_TRUTH" in self.latest:
                    last = self.latest["SIM_TRUTH"]
                    self.truth_path_m += math.hypot(sig["x"] - last["x"], sig["y"] - last["y"])
                if name == "CALIB_STATUS":
                    self.calib_frames += 1
                    if sig["result"] != 0:
                        self.calib_results.append(sig["result"])
                if name == "PARAM_RESPONSE":
                    self.responses.append(sig | {"_seq": self.seq})
                self.seq += 1
                self.latest[name] = sig
                self.seq_of[name] = self.seq
            self.cond.notify_all()

    def wait(self, pred, what: str, timeout: float = SLOW) -> None:
        deadline = time.monotonic() + timeout
        with self.cond:
            while not pred():
                left = deadline - time.monotonic()
                assert left > 0, f"timed out waiting for {what}"
                self.cond.wait(min(left, 0.5))


class Session:
    """A ddrive-sim (``--truth``, a fresh NVM) and a recorder on the test's bus."""

    def __init__(self, spawn, bus: can.BusABC, tmp_path: Path, lockstep: bool,
                 e2e: str = "OFF") -> None:
        self.bus, self.lockstep, self.tmp = bus, lockstep, tmp_path
        argv = [SIM, "--channel", CHANNEL, "--truth", "--nvm", tmp_path / "nvm.bin"]
        self.proc = spawn([*argv, "--lockstep"] if lockstep else argv, "ddrive-sim")
        if lockstep:
            self.proc.wait_line("waiting for SIM_STEP", timeout=SLOW)
        self.rec = Recorder()
        # a lockstepped simulator sends a grant's frames at once: room for all of them
        # while the recorder (a Notifier thread) lags on a loaded machine
        bus.socket.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, 16 << 20)
        self.notifier = can.Notifier(bus, [self.rec], timeout=0.1)
        if not lockstep:  # up once it says IDLE (a request in BOOT is refused)
            self.rec.wait(lambda: self.rec.latest.get("HEARTBEAT", {}).get("state") == 1,
                          "a heartbeat saying IDLE")
        self.observe()
        if e2e != "OFF":
            self.ok("param", "set", "e2e_mode", e2e)

    def close(self) -> None:
        self.notifier.stop()

    # ------------------------------------------------------------------ the CLI
    def ddrive(self, *args: str) -> subprocess.CompletedProcess:
        pre = ["--lockstep"] if self.lockstep else []
        return subprocess.run([DDRIVE, "-c", CHANNEL, *pre, *args], capture_output=True,
                              text=True, check=False, timeout=600, cwd=ROOT)

    def ok(self, *args: str) -> subprocess.CompletedProcess:
        r = self.ddrive(*args)
        assert r.returncode == 0, f"ddrive {' '.join(args)} exited {r.returncode}: {r.stderr}"
        return r

    def start(self, *args: str) -> subprocess.Popen:
        pre = ["--lockstep"] if self.lockstep else []
        return subprocess.Popen([DDRIVE, "-c", CHANNEL, *pre, *args], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, cwd=ROOT)

    # ------------------------------------------------------------------ the robot
    def observe(self, steps: int = 50) -> dict[str, dict[str, Any]]:
        """Fresh telemetry (a heartbeat, SIM_TRUTH, ODOM_TWIST), sent after everything
        that came before: a PARAM_REQUEST of this test marks the place (its response comes
        after every earlier frame, however far the recorder lags), then, in lockstep,
        ``steps`` ms are granted at a time until the three have come after it."""
        want = ("HEARTBEAT", "SIM_TRUTH", "ODOM_TWIST")
        mark = self._request("node_id")

        def fresh() -> bool:
            with self.rec.cond:
                answer = next((r["_seq"] for r in self.rec.responses[mark:]
                               if r["index"] == 0 and r["op"] == 0), None)
                return answer is not None and all(
                    self.rec.seq_of.get(n, -1) > answer for n in want)

        if self.lockstep:
            for _ in range(400):
                with self.rec.cond:
                    clocks = self.rec.clocks
                self.bus.send(can.Message(arbitration_id=msg_id("SIM_STEP"),
                                          data=struct.pack("<HB", steps, 0),
                                          is_extended_id=False))
                self.rec.wait(lambda: self.rec.clocks > clocks, "SIM_CLOCK")
                if fresh():
                    break
        else:
            self.rec.wait(fresh, "a heartbeat, SIM_TRUTH and ODOM_TWIST after this point")
        assert fresh(), "no heartbeat, SIM_TRUTH and ODOM_TWIST after this point"
        with self.rec.cond:
            return dict(self.rec.latest)

    def _request(self, name: str) -> int:
        """Send PARAM_REQUEST READ ``name``; the index its response will have in
        ``rec.responses`` or after."""
        with self.rec.cond:
            seen = len(self.rec.responses)
        data = payload("PARAM_REQUEST", strict=False, op=0, index=param_index(name),
                       **{f"value_{name}": 0})
        self.bus.send(can.Message(arbitration_id=msg_id("PARAM_REQUEST"), data=data,
                                  is_extended_id=False))
        return seen

    def state(self) -> str:
        return STATE[self.observe()["HEARTBEAT"]["state"]]

    def truth(self) -> tuple[float, float, float]:
        t = self.observe()["SIM_TRUTH"]
        return t["x"], t["y"], t["theta"]

    def at_rest(self) -> bool:
        """Still after a while (the watchdog or a stop ramps the robot down)."""
        for _ in range(20):
            tw = self.observe(100)["ODOM_TWIST"]
            if abs(tw["linear"]) < 0.005 and abs(tw["angular"]) < 0.01:
                return True
        return False

    def goal_active(self) -> bool:
        st = self.rec.latest.get("GOAL_STATUS")
        return st is not None and GOAL[st["status"] & 0x0F] == "ACTIVE"

    def params(self, names=WATCHED) -> dict[str, float]:
        """Read each parameter with PARAM_REQUEST READ from the test's own bus."""
        out = {}
        for name in names:
            idx = param_index(name)
            seen = self._request(name)

            def answer(idx: int = idx, seen: int = seen) -> dict[str, Any] | None:
                with self.rec.cond:
                    return next((r for r in self.rec.responses[seen:]
                                 if r["index"] == idx and r["op"] == 0), None)

            if self.lockstep:
                for _ in range(100):
                    if answer() is not None:
                        break
                    with self.rec.cond:
                        clocks = self.rec.clocks
                    self.bus.send(can.Message(arbitration_id=msg_id("SIM_STEP"),
                                              data=struct.pack("<HB", 5, 0),
                                              is_extended_id=False))
                    self.rec.wait(lambda: self.rec.clocks > clocks, "SIM_CLOCK")
            self.rec.wait(lambda: answer() is not None, f"PARAM_RESPONSE {name}")
            resp = answer()
            assert resp is not None
            out[name] = resp[f"value_{name}"]
        return out

def signal_names() -> dict[str, int]:
    import signal
    return {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGHUP": signal.SIGHUP}


__all__ = ["DDRIVE", "MSG", "SLOW", "WATCHED", "Recorder", "Session", "signal_names"]
