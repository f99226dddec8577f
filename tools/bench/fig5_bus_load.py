"""docs/targets.md figure 5: bus load at 500 kbit/s of the default traffic with --truth,
worst-case bit stuffing.

`ddrive-sim --channel vcan0 --truth` (real time, default parameters, robot idle:
the telemetry rates do not depend on the state), recorded with python-can for 5 s
after its first HEARTBEAT; every frame on the bus is the simulator's. Bits per
frame as can-utils computes its "worst case" (linux-can/can-utils, canframelen.c,
can_frame_length(), mode CFL_WORSTCASE: `(eff ? 80 : 55) + len * 10`), i.e. for
an 11-bit data frame 55 + 10 x DLC bits: the 47 bits of frame overhead plus 8 per
data byte, with the stuffable span (34 + 8 x DLC bits) stuffed at one bit in four,
rounded as can-utils does. Load = bits per second / 500,000, over the whole
recording (first to last frame); the whole-second windows are listed too, and their
worst is given: they are wall-clock windows, so when the real-time pacing catches
up after a late wake-up, frames move from one window to the next. Cross-check:
can-utils' own `canbusload vcan0@500000` (its default is the same worst case)
running alongside, and the rates the DBC's GenMsgCycleTime attributes imply.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import time

import can
from common import CHANNEL, DB, ROOT, SIM, Ctx, Row, main_for, msg_id
from sim_proc import SimProc

BITRATE = 500_000
RECORD_S = 5.0
TARGET = 0.10


def worst_case_bits(dlc: int, extended: bool = False) -> int:
    """can-utils canframelen.c can_frame_length(..., CFL_WORSTCASE, CAN_MTU)."""
    return (80 if extended else 55) + dlc * 10


def dbc_expected_bits_per_s() -> float:
    """What the DBC's cycle times imply (SIM_TRUTH included)."""
    total = 0.0
    for m in DB.messages:
        cyc = m.dbc.attributes.get("GenMsgCycleTime") if m.dbc else None
        if cyc is not None and cyc.value:
            total += 1000.0 / float(cyc.value) * worst_case_bits(m.length)
    return total


def measure(ctx: Ctx) -> list[Row]:
    frames: list[can.Message] = []
    cbl_out = ""
    with SimProc([SIM, "--channel", CHANNEL, "--truth"]) as sim:
        bus = can.Bus(interface="socketcan", channel=CHANNEL)
        try:
            sim.wait_alive(bus)
            cbl = None
            if shutil.which("canbusload"):
                argv = ["canbusload", f"{CHANNEL}@{BITRATE}"]
                if shutil.which("stdbuf"):
                    argv = ["stdbuf", "-oL", *argv]
                cbl = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            end = time.monotonic() + RECORD_S
            while time.monotonic() < end:
                m = bus.recv(timeout=0.1)
                if m is not None:
                    frames.append(m)
            if cbl is not None:
                cbl.terminate()
                try:
                    cbl_out, _ = cbl.communicate(timeout=5)
                except subprocess.TimeoutExpired:
                    cbl.kill()
                    cbl_out, _ = cbl.communicate()
        finally:
            bus.shutdown()
    if not frames:
        return [Row("5 bus load, 500 kbit/s, --truth, worst-case stuffing", "no frames recorded", "<= 10 %", False,
                    "python-can recorded nothing")]
    t0 = frames[0].timestamp
    windows = int((frames[-1].timestamp - t0) // 1.0)
    per_win = []
    for w in range(windows):
        sel = [f for f in frames if t0 + w <= f.timestamp < t0 + w + 1]
        per_win.append((len(sel), sum(worst_case_bits(f.dlc, f.is_extended_id) for f in sel)))
    worst_bits = max(b for _, b in per_win)
    span = frames[-1].timestamp - t0
    # frames in [t0, last): the rate over the span (the last frame closes it)
    avg_bits = sum(worst_case_bits(f.dlc, f.is_extended_id) for f in frames[:-1]) / span
    load = avg_bits / BITRATE
    by_id: dict[int, int] = {}
    for f in frames:
        if t0 <= f.timestamp < t0 + windows:
            by_id[f.arbitration_id] = by_id.get(f.arbitration_id, 0) + 1
    names = {msg_id(m.name): m.name for m in DB.messages}
    mix = ", ".join(f"{names.get(i, hex(i))} {n / windows:.0f}/s" for i, n in sorted(by_id.items()))
    # canbusload's lines: " vcan0@500000   250   27300  12000   5%"
    cbl_lines = re.findall(rf"{CHANNEL}@{BITRATE}\s+(\d+)\s+(\d+)\s+(\d+)\s+(\d+)%", cbl_out)
    cbl_busy = [(int(a), int(b), int(d)) for a, b, _, d in cbl_lines if int(a) > 0]
    cbl_s = ("canbusload (worst case) per-second windows: "
             + ", ".join(f"{n} frames {b} bits {p} %" for n, b, p in cbl_busy)) if cbl_busy else \
        "canbusload cross-check: no output"
    expected = dbc_expected_bits_per_s()
    how = (f"`ddrive-sim --channel vcan0 --truth`, {RECORD_S:g} s recorded with python-can, {windows} whole 1 s "
           f"windows: frames/bits {', '.join(f'{n}/{b}' for n, b in per_win)}; bits = 55 + 10 x DLC "
           f"(can-utils canframelen.c CFL_WORSTCASE); over the {span:.2f} s span {len(frames)} frames; worst 1 s window "
           f"{worst_bits / BITRATE * 100:.2f} %; "
           f"mix: {mix}; DBC cycle times imply {expected:,.0f} bit/s = {expected / BITRATE * 100:.2f} %; {cbl_s}")
    return [Row("5 bus load at 500 kbit/s, default rates + --truth, worst-case stuffing",
                f"{load * 100:.2f} % ({avg_bits:,.0f} bit/s)", "<= 10 %", load <= TARGET and worst_bits / BITRATE <= TARGET,
                how)]


if __name__ == "__main__":
    main_for(measure)
