#!/usr/bin/env python3
"""Write the seed corpus of a fuzz target, from the DBC through cantools.

    .venv/bin/python tests/fuzz/gen_fuzz_seeds.py [--dbc proto/ddrive.dbc] --target fuzz_frames \
        --out DIR [--dict FILE]

fuzz_frames (record format at the top of tests/fuzz/fuzz_frames.c): one seed
per host->robot message of the DBC (node 1, and ESTOP also at the broadcast
id 0x000) for each of several value sets: zero, typical, negative, the DBC's
range limits and the raw bit-width limits (PARAM_REQUEST: every op, and for
WRITE every index with its minimum, default-like and maximum value), each
sent in IDLE and again after SET_STATE ENABLE; plus a few frames that must be
rejected (wrong DLC, unknown msg, other node, broadcast that is not ESTOP);
plus sequences: enable / drive / disable with the wheels turning, the
watchdog expiring, ESTOP and CLEAR_FAULTS, parameter writes + SAVE + restart,
a receive-queue flood, a sagging battery, an over-current, a stalled wheel,
the transmit mailboxes full, odometry kilometres from the origin. Start times
alternate between just before the 32-bit microsecond wrap and the middle of
the range. --dict also writes a
libFuzzer dictionary (-dict=FILE): one FRAME record per host->robot message
with its DBC DLC and zero data, and the enum values (SET_STATE ENABLE,
PARAM_REQUEST ops), so mutations splice whole, well-formed frames.

fuzz_nvm: nothing here; its store images are written by the firmware's own
nvm_save() (tests/fuzz/gen_nvm_seeds.c, built and run by tools/fuzz).
Any other target: nothing. Exit 0, or 1 with "error: ..." on stderr.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path
from typing import Any

import cantools
from cantools.database.can import Database, Message
from cantools.database.errors import UnsupportedDatabaseFormatError

# ---------------------------------------------------------------- record format (fuzz_frames.c)
T0_NEAR_WRAP = 3  # t0 = 0xFFFFFFFF - 3 x 31250 us: wraps 94 ms into the run
T0_MID = 128 + 64  # t0 = 64 x 2^25 + 1 us
MAX_STEP_RECORD = 64


def step(ms: int) -> bytes:
    out = b""
    while ms > 0:
        n = min(ms, MAX_STEP_RECORD)
        out += bytes([n - 1])
        ms -= n
    return out


def frame(frame_id: int, data: bytes) -> bytes:
    assert 0 <= frame_id <= 0x7FF and len(data) <= 8
    return bytes([0x40 | len(data)]) + frame_id.to_bytes(2, "little") + data


def burst(times: int) -> bytes:
    assert times % 4 == 0 and 4 <= times <= 64
    return bytes([0x50 | (times // 4 - 1)])


def gap(ms: int) -> bytes:
    assert 1 <= ms <= 32
    return bytes([0x60 | (ms - 1)])


def enc_rate(side: int, counts_per_ms: int) -> bytes:
    return bytes([0x80 | side, counts_per_ms & 0xFF])


def current(side: int, ma: int) -> bytes:
    return bytes([0x82 | side]) + (ma & 0xFFFF).to_bytes(2, "little")


def battery(mv: int) -> bytes:
    return bytes([0x84]) + mv.to_bytes(2, "little")


def tx_full(on: bool) -> bytes:
    return bytes([0x85, int(on)])


def enc_jump(side: int, counts: int) -> bytes:
    return bytes([0x86 | side]) + (counts & 0xFFFF).to_bytes(2, "little")


RESTART = bytes([0x88])

# ---------------------------------------------------------------- the DBC


class Proto:
    """Frames of the DBC's messages, encoded by cantools (node 1)."""

    def __init__(self, db: Database) -> None:
        self.db = db

    def msg(self, name: str) -> Message:
        return self.db.get_message_by_name(name)

    def host_messages(self) -> list[Message]:
        """Host->robot messages (not SIM_STEP, which the simulator takes for itself)."""
        return [m for m in self.db.messages if "Host" in m.senders
                and {r for s in m.signals for r in s.receivers} != {"Sim"}]

    def encode(self, name: str, values: dict[str, Any], *, raw: bool = False) -> bytes:
        m = self.msg(name)
        if any(s.name == "e2e_crc" for s in m.signals):  # E2E bytes: unchecked with e2e_mode OFF
            values = {"e2e_counter": 0, "e2e_crc": 0, **values}
        return frame(m.frame_id, m.encode(values, scaling=not raw, strict=not raw))

    def enable(self) -> bytes:
        return self.encode("SET_STATE", {"request": "ENABLE"})

    def disable(self) -> bytes:
        return self.encode("SET_STATE", {"request": "DISABLE"})

    def estop(self, frame_id: int | None = None) -> bytes:
        return frame(self.msg("ESTOP").frame_id if frame_id is None else frame_id, b"")

    def clear_faults(self) -> bytes:
        return frame(self.msg("CLEAR_FAULTS").frame_id, b"")

    def velocity(self, linear: float, angular: float) -> bytes:
        return self.encode("CMD_VELOCITY", {"linear": linear, "angular": angular})

    def wheels(self, left: float, right: float) -> bytes:
        return self.encode("CMD_WHEELS", {"left": left, "right": right})

    def param_signal(self, index: int) -> Any:
        m = self.msg("PARAM_REQUEST")
        choices = m.get_signal_by_name("index").choices
        assert choices is not None
        name = choices[index]
        return m.get_signal_by_name(f"value_{name}")

    def param(self, op: str, index: int, value: float | None = None) -> bytes:
        sig = self.param_signal(index)
        v = 0 if value is None else value
        if op != "WRITE" and sig.minimum is not None and not sig.minimum <= v <= sig.maximum:
            v = sig.minimum
        return self.encode("PARAM_REQUEST", {"op": op, "index": index, sig.name: v})


def signal_sets(m: Message) -> list[tuple[str, dict[str, Any], bool]]:
    """(label, values, raw) for a non-multiplexed message: zero, typical,
    negative, the DBC's limits (physical) and the bit-width limits (raw)."""
    sigs = m.signals
    if not sigs:
        return [("empty", {}, False)]
    out: list[tuple[str, dict[str, Any], bool]] = []
    # raw: all-zero bytes even where 0 is outside a signal's DBC range (CMD_GOTO's goal_id)
    out.append(("zero", {s.name: 0 for s in sigs}, True))

    def phys(s: Any, frac: float) -> float:
        lo = s.minimum if s.minimum is not None else 0
        hi = s.maximum if s.maximum is not None else 0
        return lo + (hi - lo) * frac

    if not all(s.choices for s in sigs):
        out.append(("typical", {s.name: phys(s, 0.6) if not s.choices else 0 for s in sigs}, False))
        out.append(
            ("negative", {s.name: phys(s, 0.2) if not s.choices else 0 for s in sigs}, False)
        )
    out.append(("min", {s.name: phys(s, 0.0) for s in sigs}, False))
    out.append(("max", {s.name: phys(s, 1.0) for s in sigs}, False))
    for lim in ("rawmin", "rawmax"):
        vals = {}
        for s in sigs:
            if s.is_signed:
                vals[s.name] = (
                    -(1 << (s.length - 1)) if lim == "rawmin" else (1 << (s.length - 1)) - 1
                )
            else:
                vals[s.name] = 0 if lim == "rawmin" else (1 << s.length) - 1
        out.append((lim, vals, True))
    return out


# ---------------------------------------------------------------- fuzz_frames seeds


def frames_seeds(p: Proto) -> dict[str, bytes]:
    seeds: dict[str, bytes] = {}
    turning = enc_rate(0, 1) + enc_rate(1, 1)

    def add(name: str, body: bytes, t0: int) -> None:
        seeds[name] = bytes([t0]) + body

    # every host->robot message, every value set, in IDLE and in ACTIVE
    k = 0
    for m in p.host_messages():
        variants: list[tuple[str, bytes]] = []
        if m.name == "PARAM_REQUEST":
            for op in ("READ", "SAVE", "LOAD_DEFAULTS"):
                variants += [(f"{op.lower()}-{i}", p.param(op, i)) for i in (0, 8, 15)]
            for i in range(16):
                sig = p.param_signal(i)
                lo, hi = sig.minimum, sig.maximum
                for label, v in (("min", lo), ("mid", (lo + hi) / 2), ("max", hi)):
                    variants.append((f"write-{sig.name[6:]}-{label}", p.param("WRITE", i, v)))
            variants.append(
                ("write-unknown-index", frame(m.frame_id, bytes([1, 200, 0, 0, 1, 0, 0, 0])))
            )
            variants.append(("op-out-of-range", frame(m.frame_id, bytes([7, 0, 0, 0, 1, 0, 0, 0]))))
        else:
            for label, vals, raw in signal_sets(m):
                variants.append((label, p.encode(m.name, vals, raw=raw)))
        if m.name == "ESTOP":
            variants.append(("broadcast", p.estop(0x000)))
            variants.append(("broadcast-dlc8", frame(0x000, bytes(8))))
        # wrong DLC (ESTOP is obeyed whatever its DLC)
        dlc = m.length
        variants.append(
            (
                "dlc-short" if dlc else "dlc-long",
                frame(m.frame_id, bytes(max(dlc - 1, 0) if dlc else 3)),
            )
        )
        if dlc < 8:
            variants.append(("dlc-long8", frame(m.frame_id, bytes(8))))
        for label, f in variants:
            t0 = T0_NEAR_WRAP if k % 2 == 0 else T0_MID
            add(f"msg-{m.name.lower()}-{label}-idle", f + step(30), t0)
            add(
                f"msg-{m.name.lower()}-{label}-active",
                p.enable() + step(2) + f + turning + step(30),
                t0,
            )
            k += 1

    # frames that must change nothing
    other = p.msg("SET_STATE").frame_id + 32  # node 2
    add("reject-other-node", frame(other, bytes([1])) + step(120), T0_MID)
    add("reject-broadcast-set-state", frame(0x002, bytes([1])) + step(120), T0_NEAR_WRAP)
    add(
        "reject-unknown-msg",
        frame(0x20 | 0x06, bytes(4)) + frame(0x20 | 0x1E, b"") + step(120),
        T0_MID,
    )
    add("reject-robot-msg", frame(p.msg("HEARTBEAT").frame_id, bytes(6)) + step(120), T0_NEAR_WRAP)
    add("reject-sim-truth", frame(p.msg("SIM_TRUTH").frame_id, bytes(8)) + step(120), T0_MID)

    # sequences
    drive = b"".join(p.velocity(0.5, 0.5) + step(50) for _ in range(20))
    add(
        "seq-enable-drive-disable",
        p.enable() + enc_rate(0, 2) + enc_rate(1, 3) + drive + p.disable() + step(150),
        T0_NEAR_WRAP,
    )
    add(
        "seq-wheels-across-wrap",
        p.enable() + turning + b"".join(p.wheels(3.0, -3.0) + step(40) for _ in range(40)),
        0,
    )
    add(
        "seq-watchdog-stop",
        p.enable() + turning + p.wheels(10.0, 10.0) + step(400) + p.wheels(1.0, 1.0) + step(100),
        T0_NEAR_WRAP,
    )
    add(
        "seq-watchdog-coast",
        p.param("WRITE", 12, 1) + p.enable() + turning + p.velocity(1.0, 0.0) + step(400),
        T0_MID,
    )
    add(
        "seq-estop-clear",
        p.enable()
        + turning
        + p.velocity(1.5, 0.0)
        + step(60)
        + p.estop()
        + step(5)
        + p.velocity(1.5, 0.0)
        + step(5)
        + p.clear_faults()
        + step(5)
        + p.enable()
        + p.velocity(0.2, 0.0)
        + step(120),
        T0_NEAR_WRAP,
    )
    add(
        "seq-broadcast-estop-same-step",
        p.enable()
        + turning
        + p.velocity(1.0, 1.0)
        + step(30)
        + p.velocity(1.0, 1.0)
        + p.estop(0x000)
        + p.velocity(1.0, 1.0)
        + step(110),
        T0_MID,
    )
    add(
        "seq-params-save-restart",
        p.param("WRITE", 0, 2)
        + p.param("WRITE", 14, 10)
        + p.param("WRITE", 13, 1)
        + p.param("WRITE", 11, 0)
        + p.param("SAVE", 0)
        + step(30)
        + RESTART
        + step(30)
        + p.param("READ", 0)
        + step(30)
        + p.param("LOAD_DEFAULTS", 0)
        + p.param("SAVE", 0)
        + RESTART
        + step(120),
        T0_NEAR_WRAP,
    )
    add(
        "seq-param-write-wrong-state",
        p.enable()
        + p.param("WRITE", 1, 0.1)
        + p.param("WRITE", 4, 2.0)
        + p.param("WRITE", 15, 5)
        + p.param("LOAD_DEFAULTS", 0)
        + step(120),
        T0_MID,
    )
    add(
        "seq-flood-overrun",
        p.enable()
        + p.velocity(0.1, 0.0)
        + burst(64)
        + step(1)
        + p.param("READ", 3)
        + burst(16)
        + step(110),
        T0_NEAR_WRAP,
    )
    add(
        "seq-flood-estop-behind",
        p.enable()
        + turning
        + p.velocity(1.0, 0.0)
        + step(20)
        + p.velocity(1.0, 0.0)
        + burst(28)
        + p.estop()
        + step(110),
        T0_MID,
    )
    add(
        "seq-undervoltage",
        p.enable()
        + turning
        + p.velocity(0.3, 0.0)
        + step(20)
        + battery(8500)
        + step(80)
        + battery(12000)
        + p.clear_faults()
        + step(120),
        T0_NEAR_WRAP,
    )
    add(
        "seq-overcurrent",
        p.enable()
        + turning
        + p.velocity(1.0, 0.0)
        + step(20)
        + current(0, 20000)
        + current(1, -31000)
        + step(30)
        + current(0, 0)
        + current(1, 0)
        + step(2)
        + p.clear_faults()
        + step(100),
        T0_MID,
    )
    add(
        "seq-stalled-wheel",
        p.enable()
        + enc_rate(1, 2)
        + b"".join(p.wheels(20.0, 20.0) + step(50) for _ in range(8))
        + p.clear_faults()
        + step(100),
        T0_NEAR_WRAP,
    )
    add(
        "seq-encoder-wrap",
        p.enable()
        + enc_jump(0, 32767)
        + enc_jump(1, -32768)
        + enc_rate(0, 127)
        + enc_rate(1, -128)
        + p.velocity(10.0, 30.0)
        + step(200),
        T0_MID,
    )
    add(
        "seq-tx-full",
        p.enable()
        + turning
        + p.velocity(0.5, 0.0)
        + tx_full(True)
        + step(250)
        + tx_full(False)
        + step(250),
        T0_NEAR_WRAP,
    )
    add(
        "seq-stalled-loop-gap",
        p.enable()
        + turning
        + p.velocity(0.5, 0.0)
        + step(10)
        + gap(32)
        + gap(32)
        + step(10)
        + gap(5)
        + step(300),
        T0_MID,
    )
    add(
        "seq-set-pose-drive",
        p.encode("SET_POSE", {"x": 799.0, "y": -799.0, "theta": 3.1})
        + p.enable()
        + enc_rate(0, -5)
        + enc_rate(1, 5)
        + b"".join(p.velocity(0.0, 6.0) + step(100) for _ in range(10)),
        0x7F,
    )
    # Odometry far from the origin: the largest wheel and the coarsest encoder
    # make one count 0.2 m, so 127 counts per ms cover 8.6 km in under 0.4 s
    # of firmware time, as many hours of driving would (or a noisy encoder).
    add(
        "seq-odom-far",
        p.encode("SET_POSE", {"x": -799.0, "y": 799.0, "theta": -3.1})
        + p.param("WRITE", 1, 0.5)
        + p.param("WRITE", 3, 16)
        + step(2)
        + enc_rate(0, 127)
        + enc_rate(1, 127)
        + step(1500)
        + enc_rate(0, -128)
        + enc_rate(1, 127)
        + step(500),
        T0_NEAR_WRAP,
    )
    return seeds


def frames_dict(p: Proto) -> list[tuple[str, bytes]]:
    """libFuzzer dictionary entries for fuzz_frames."""
    out: list[tuple[str, bytes]] = []
    for m in p.host_messages():
        out.append((f"frame_{m.name.lower()}", frame(m.frame_id, bytes(m.length))))
    out.append(("frame_estop_broadcast", p.estop(0x000)))
    out.append(("frame_enable", p.enable()))
    out.append(("frame_disable", p.disable()))
    for op in ("READ", "WRITE", "SAVE", "LOAD_DEFAULTS"):
        out.append((f"frame_param_{op.lower()}", p.param(op, 0, 1)))
    out.append(("restart", RESTART))
    return out


def esc(tok: bytes) -> str:
    return "".join(f"\\x{b:02x}" for b in tok)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dbc", default="proto/ddrive.dbc")
    ap.add_argument("--target", required=True, help="fuzz target name, e.g. fuzz_frames")
    ap.add_argument("--out", required=True, type=Path, help="directory to write the seeds into")
    ap.add_argument("--dict", type=Path, help="also write a libFuzzer dictionary here")
    args = ap.parse_args(argv)
    try:
        db = cantools.database.load_file(args.dbc)
    except (OSError, UnsupportedDatabaseFormatError) as e:
        print(f"error: cannot load {args.dbc}: {e}", file=sys.stderr)
        return 1
    assert isinstance(db, Database)
    seeds = frames_seeds(Proto(db)) if args.target == "fuzz_frames" else {}
    if args.dict is not None:
        entries = frames_dict(Proto(db)) if args.target == "fuzz_frames" else []
        args.dict.parent.mkdir(parents=True, exist_ok=True)
        args.dict.write_text("".join(f'{name}="{esc(tok)}"\n' for name, tok in entries))
    args.out.mkdir(parents=True, exist_ok=True)
    for name, data in seeds.items():
        digest = hashlib.sha1(data).hexdigest()[:8]
        (args.out / f"{name}-{digest}").write_bytes(data)
    print(f"gen_fuzz_seeds: {len(seeds)} seeds for {args.target} in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
