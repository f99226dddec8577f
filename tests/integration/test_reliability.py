"""Reliability (docs/firmware.md §8-9, issue 8): a parameter store torn by SIGKILL in the
middle of a SAVE, corrupt and truncated stores, a receive flood, a host that dies while
driving, ddrive-sim under valgrind, and a short soak across the 32-bit time wrap.

Deterministic checks run ddrive-sim on a --replay log at --speed 0 and read --log /
--tx-log; the flood and the host kill run live over vcan0. Tolerances test behaviour:
wall-clock slack appears only where a live process on a slow, shared machine is timed,
and is stated where it is used.
"""
from __future__ import annotations

import random
import shutil
import signal
import struct
import subprocess
import sys
import time
import zlib
from itertools import pairwise
from pathlib import Path

import can
import pytest
from conftest import BUILD, CHANNEL, ROOT, pil_argv
from simbus import DB, decode, drain, msg_id, param, payload, send, wait_for
from test_faults import (
    PARAM_INDEX,
    commands,
    fast_log,
    first,
    frame_line,
    param_line,
    read_tx_log,
    run_replay,
)

SIM = BUILD / "ddrive-sim"
PY = sys.executable

NVM_DEFAULTS, RX_OVERRUN, CMD_TIMEOUT = 2, 4, 1
ACTIVE = 2
READ, WRITE, SAVE = 0, 1, 2

# firmware/include/nvm.h, read independently of the firmware: two 80-byte slots
# the parameters the DBC declares, as the firmware's generated table counts them
PARAM_COUNT = sum(1 for s in DB.get_message_by_name("PARAM_RESPONSE").signals
                  if s.name.startswith("value_") and s.name != "value_unknown")
NVM_SLOT_ADDR = (0, 128)
NVM_SLOT_SIZE = 12 + 4 * PARAM_COUNT + 4
NVM_MAGIC = b"DDNV"


def nvm_slots(path: Path) -> list[tuple[int, tuple[int, ...]] | None]:
    """(sequence, raw values) of each valid slot (None when not valid), per nvm.h."""
    data = path.read_bytes() if path.exists() else b""
    data = data + b"\xff" * max(0, 1024 - len(data))  # a short file reads as erased
    out: list[tuple[int, tuple[int, ...]] | None] = []
    for a in NVM_SLOT_ADDR:
        s = data[a:a + NVM_SLOT_SIZE]
        magic, ver, count, seq = s[:4], *struct.unpack_from("<HHI", s, 4)
        body, crc = s[:-4], struct.unpack_from("<I", s, NVM_SLOT_SIZE - 4)[0]
        ok = magic == NVM_MAGIC and ver == 1 and count == PARAM_COUNT and zlib.crc32(body) == crc
        out.append((seq, struct.unpack_from(f"<{PARAM_COUNT}i", s, 12)) if ok else None)
    return out


def newest(slots) -> tuple[int, tuple[int, ...]] | None:
    valid = [s for s in slots if s is not None]
    if not valid:
        return None
    if len(valid) == 1:
        return valid[0]
    a, b = valid
    return a if 0 < (a[0] - b[0]) % (1 << 32) < (1 << 31) else b


def decoded(tx, name: str) -> list[dict]:
    fid = msg_id(name)
    return [DB.decode_message(0x20 | (i & 0x1F), d, decode_choices=False) | {"_t": t}
            for t, i, d in tx if i == fid]


def boot_and_read(tmp_path: Path, nvm: Path, names: list[str], extra: list[str] | None = None,
                  tag: str = "read") -> tuple[int, dict[str, float], dict]:
    """Start ddrive-sim on nvm, READ the parameters `names` (then the `extra` lines);
    returns (exit status, {name: value}, first heartbeat)."""
    lines = [param_line(0.0 if k == 0 else 0.0005 * k, READ, n) for k, n in enumerate(names)]
    lines += extra or []
    log = tmp_path / f"{tag}.log"
    log.write_text("\n".join(lines) + "\n")
    tx = tmp_path / f"{tag}.tx.log"
    r = subprocess.run([SIM, "--replay", log, "--speed", "0", "--duration", "0.05", "--nvm", nvm,
                        "--tx-log", tx], capture_output=True, text=True, timeout=60, check=False)
    if r.returncode != 0:
        return r.returncode, {}, {}
    frames = read_tx_log(tx)
    values = {}
    for resp in decoded(frames, "PARAM_RESPONSE"):
        name = next(k for k, v in PARAM_INDEX.items() if v == resp["index"])
        if resp["op"] == READ:
            values[name] = resp[f"value_{name}"]
    return 0, values, decoded(frames, "HEARTBEAT")[0]


# ---------------------------------------------------------------- SIGKILL in the middle of SAVE

def save_loop_log(path: Path, steps: int) -> None:
    """Every 1 ms: max_linear_speed = a, max_angular_speed = 3a (one consistent set per k),
    SAVE. At --speed 0 the simulator then spends most of its time writing the store."""
    with open(path, "w") as f:
        for k in range(steps):
            a = 1 + k % 3333
            t = k * 0.001
            f.write(param_line(t, WRITE, "max_linear_speed", a / 1000) + "\n")
            f.write(param_line(t, WRITE, "max_angular_speed", 3 * a / 1000) + "\n")
            f.write(param_line(t, SAVE, "node_id") + "\n")


def test_sigkill_during_save_50_times_loads_old_or_new_set(tmp_path):
    nvm = tmp_path / "nvm.bin"
    names = ["max_linear_speed", "max_angular_speed"]
    log = tmp_path / "saves.log"
    save_loop_log(log, 20000)
    # a first complete store
    seed = tmp_path / "seed.log"
    save_loop_log(seed, 1)
    subprocess.run([SIM, "--replay", seed, "--speed", "0", "--duration", "0.01", "--nvm", nvm],
                   check=True, timeout=60)
    assert newest(nvm_slots(nvm)) is not None
    rng = random.Random(8)
    torn = old = 0
    for i in range(50):
        before = newest(nvm_slots(nvm))
        image = nvm.read_bytes()
        p = subprocess.Popen(pil_argv([str(a) for a in (SIM, "--replay", log, "--speed", "0", "--duration", "30",
                                                          "--nvm", nvm)]),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # once it has started writing the store (the replay takes a machine-dependent
        # while to load), kill it at a random moment within the next few hundred saves
        deadline = time.monotonic() + 20
        while nvm.read_bytes() == image and time.monotonic() < deadline:
            time.sleep(0.0005)
        time.sleep(rng.uniform(0.0, 0.05))
        p.send_signal(signal.SIGKILL)
        assert p.wait(10) == -signal.SIGKILL, "it finished before the kill: make the log longer"
        slots = nvm_slots(nvm)
        torn += None in slots  # the kill tore the save in progress
        want = newest(slots)
        assert want is not None, f"kill {i}: both slots lost"  # the 2-slot design prevents it
        old += want[0] == before[0]  # killed in this run's first save
        # every value of the set in force is within its range (the loaded set is whole)
        rc, got, hb = boot_and_read(tmp_path, nvm, names, tag=f"r{i}")
        assert rc == 0
        assert not hb["warnings"] & NVM_DEFAULTS, f"kill {i}: defaults loaded"
        a, b = round(got["max_linear_speed"] * 1000), round(got["max_angular_speed"] * 1000)
        assert b == 3 * a, f"kill {i}: a half-old half-new set ({a}, {b})"
        # old or new: the newest complete slot (the torn one, if any, is the save in progress)
        assert (a, b) == (want[1][4], want[1][5]), f"kill {i}"
        assert (want[0] - before[0]) % (1 << 32) < (1 << 31), f"kill {i}: an older set came back"
    print(f"\nSIGKILL during SAVE: 50 kills while saving, {torn} tore the slot being written; every "
          f"restart loaded the newest complete set ({old} the set from before the run, {50 - old} a "
          f"newer one), never defaults, never a mixed set")
    assert torn >= 10, "the kills did not land in the middle of saves often enough to test anything"


# ---------------------------------------------------------------- corrupt and truncated stores

def make_store(tmp_path: Path, nvm: Path, values: list[float]) -> None:
    """SAVE max_linear_speed = each of values in turn (so both slots get written)."""
    lines = []
    for k, v in enumerate(values):
        lines += [param_line(k * 0.002, WRITE, "max_linear_speed", v), param_line(k * 0.002 + 0.001, SAVE, "node_id")]
    log = tmp_path / "make.log"
    log.write_text("\n".join(lines) + "\n")
    subprocess.run([SIM, "--replay", log, "--speed", "0", "--duration", "0.02", "--nvm", nvm],
                   check=True, timeout=60)


def flip(nvm: Path, offset: int) -> None:
    b = bytearray(nvm.read_bytes())
    b[offset] ^= 0x10
    nvm.write_bytes(bytes(b))


def flip_both(nvm: Path) -> None:
    flip(nvm, 20)
    flip(nvm, 128 + 20)


DAMAGE = {
    "newer-slot-corrupt": (lambda p: flip(p, 128 + 20), 1.1),   # slot B holds the second save
    "both-slots-corrupt": (flip_both, None),
    "truncated-40-bytes": (lambda p: p.write_bytes(p.read_bytes()[:40]), None),
    "truncated-mid-slot-b": (lambda p: p.write_bytes(p.read_bytes()[:128 + 50]), 1.1),
    "garbage": (lambda p: p.write_bytes(random.Random(3).randbytes(1024)), None),
    "empty-file": (lambda p: p.write_bytes(b""), None),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_damaged_store_loads_defaults_or_the_good_slot_and_next_save_repairs(tmp_path, damage):
    nvm = tmp_path / "nvm.bin"
    make_store(tmp_path, nvm, [1.1, 1.2])
    assert [s[1][4] for s in nvm_slots(nvm)] == [1100, 1200]
    hurt, survivor = DAMAGE[damage]
    hurt(nvm)
    rc, got, hb = boot_and_read(tmp_path, nvm, ["max_linear_speed"], tag="damaged")
    assert rc == 0, "no crash"
    if survivor is None:  # nothing valid left: defaults, NVM_DEFAULTS
        assert hb["warnings"] & NVM_DEFAULTS
        assert got["max_linear_speed"] == pytest.approx(1.5)
    else:  # the other slot is whole: its set, no warning
        assert not hb["warnings"] & NVM_DEFAULTS
        assert got["max_linear_speed"] == pytest.approx(survivor)
    # the next SAVE repairs the store
    save = [param_line(0.01, WRITE, "max_linear_speed", 0.777), param_line(0.011, SAVE, "node_id")]
    rc, _, _ = boot_and_read(tmp_path, nvm, [], extra=save, tag="repair")
    assert rc == 0
    rc, got, hb = boot_and_read(tmp_path, nvm, ["max_linear_speed"], tag="after")
    assert rc == 0 and not hb["warnings"] & NVM_DEFAULTS
    assert got["max_linear_speed"] == pytest.approx(0.777)


# ---------------------------------------------------------------- flood

def periods(ts: list[float]) -> tuple[float, float, float, float]:
    """(mean, median, 5th, 95th percentile) of the differences."""
    d = sorted(b - a for a, b in pairwise(ts))
    return (ts[-1] - ts[0]) / (len(ts) - 1), d[len(d) // 2], d[len(d) // 20], d[len(d) * 19 // 20]


def tx_packets(ifname: str) -> int:
    return int(Path(f"/sys/class/net/{ifname}/statistics/tx_packets").read_text())


@pytest.mark.skipif(shutil.which("cangen") is None, reason="can-utils not installed")
def test_flood_keeps_telemetry_rates_raises_rx_overrun_and_obeys_after(spawn, bus, tmp_path):
    spawn([SIM, "--channel", CHANNEL, "--nvm", tmp_path / "nvm.bin"], "ddrive-sim")
    wait_for(bus, "HEARTBEAT", timeout=120)
    send(bus, "SET_STATE", request=1)
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == ACTIVE, fresh=True)
    # a receiver that sees only the robot's telemetry (kernel filters: the flood is not queued)
    ids = {msg_id(n): n for n in ("HEARTBEAT", "ODOM_POSE", "ODOM_TWIST")}
    watch = can.Bus(interface="socketcan", channel=CHANNEL,
                    can_filters=[{"can_id": i, "can_mask": 0x7FF} for i in ids])
    flood = []
    try:
        n0 = tx_packets(CHANNEL)
        # a valid frame for this node (CMD_VELOCITY 0, 0) and junk for node 2, each as fast
        # as the socket takes it; niced: on a real robot the flood does not run on the
        # robot's CPU, here the flooders share one with the simulator
        flood = [subprocess.Popen(["nice", "-n", "19", "cangen", CHANNEL, "-g", "0", "-i", "-I", f"{msg_id('CMD_VELOCITY'):03X}",
                                   "-L", "6", "-D", "000000000000"]),
                 subprocess.Popen(["nice", "-n", "19", "cangen", CHANNEL, "-g", "0", "-i", "-I", "045",
                                   "-L", "8", "-D", "r"])]
        t_end = time.monotonic() + 10.0
        seen: dict[str, list] = {n: [] for n in ids.values()}
        while time.monotonic() < t_end:
            m = watch.recv(timeout=0.1)
            d = decode(m) if m is not None else None
            # python-can sets the kernel filters just after it binds the socket: a frame
            # or two of another kind may come in between
            if d and d[0] in seen:
                seen[d[0]].append((m.timestamp, d[1]))
        for p in flood:
            p.send_signal(signal.SIGINT)
        for p in flood:
            p.wait(5)
        sent = tx_packets(CHANNEL) - n0
        hb = [t for t, _ in seen["HEARTBEAT"]]
        od = [t for t, _ in seen["ODOM_POSE"]]
        hbm, odm = periods(hb), periods(od)
        overrun = sum(1 for _, s in seen["HEARTBEAT"] if s["warnings"] & RX_OVERRUN)
        counters = [s["counter"] for _, s in seen["HEARTBEAT"]]
        lost = sum((b - a) % 256 - 1 for a, b in pairwise(counters))
        print(f"\nflood: {sent / 10:.0f} frames/s on {CHANNEL} for 10 s; "
              f"heartbeat period mean {hbm[0] * 1e3:.1f} ms, median {hbm[1] * 1e3:.1f}, "
              f"p5-p95 {hbm[2] * 1e3:.1f}-{hbm[3] * 1e3:.1f} ({len(hb)} frames, {lost} counter gaps); "
              f"odometry mean {odm[0] * 1e3:.2f} ms, median {odm[1] * 1e3:.2f}, "
              f"p5-p95 {odm[2] * 1e3:.1f}-{odm[3] * 1e3:.1f} ({len(od)} frames); "
              f"RX_OVERRUN in {overrun} of {len(hb)} heartbeats")
        assert sent > 20000, "the flood did not flood"
        # the rates hold (wall clock, one shared vCPU: the mean over 10 s, and no heartbeat
        # lost; the spread is printed, the exact periods are the replay test's)
        for (mean, _, _, _), n, nominal in ((hbm, len(hb), 0.100), (odm, len(od), 0.020)):
            assert mean == pytest.approx(nominal, rel=0.10)
            assert n >= 0.9 * 10.0 / nominal
        assert lost == 0, "every heartbeat was sent"
        assert overrun > 0, "RX_OVERRUN raised"
        # after the flood: RX_OVERRUN drops and the robot obeys the next valid command
        drain(watch)
        deadline = time.monotonic() + 60
        twist = last_hb = None

        def obeyed() -> bool:
            return (twist is not None and twist["linear"] == pytest.approx(0.3, rel=0.03)
                    and last_hb is not None and not last_hb["warnings"] & RX_OVERRUN)

        while not obeyed():
            assert time.monotonic() < deadline, \
                f"within 60 s after the flood: ODOM_TWIST 0.3 m/s and RX_OVERRUN gone ({twist}, {last_hb})"
            send(bus, "CMD_VELOCITY", linear=0.3, angular=0.0)
            m = watch.recv(timeout=0.02)
            d = decode(m) if m is not None else None
            if d and d[0] == "ODOM_TWIST":
                twist = d[1]
            if d and d[0] == "HEARTBEAT":
                last_hb = d[1]
        assert last_hb["state"] == ACTIVE
    finally:
        for p in flood:
            if p.poll() is None:
                p.kill()
                p.wait()
        watch.shutdown()


def test_flood_replayed_telemetry_exact_rx_overrun_and_obeys_after(tmp_path):
    """The same flood, deterministic: 100 frames per ms for 2 s (CMD_VELOCITY 0 for this
    node, junk for node 2) between two stretches of driving at 0.3 m/s."""
    cmd0 = payload("CMD_VELOCITY", linear=0, angular=0).hex().upper()  # one counter: OFF does not check it
    lines = [frame_line(0.0, "SET_STATE", request=1)]
    lines += commands(0.01, 1.0, "CMD_VELOCITY", period=0.02, linear=0.3, angular=0.0)
    for k in range(1000, 3000):
        t = f"({k // 1000}.{k % 1000:03d}000) vcan0 "
        lines += [t + f"{msg_id('CMD_VELOCITY'):03X}#{cmd0}", t + "045#DEADBEEF00112233"] * 50
    lines += commands(3.0, 4.5, "CMD_VELOCITY", period=0.02, linear=0.3, angular=0.0)
    rows, tx = run_replay(tmp_path, lines, 4.5)
    for name, period in (("HEARTBEAT", 0.1), ("POWER_STATE", 0.1), ("ODOM_POSE", 0.02), ("ODOM_TWIST", 0.02),
                         ("WHEEL_STATE", 0.02)):
        ts = [t for t, i, _ in tx if i == msg_id(name)]
        assert all(abs(b - a - period) < 1e-9 for a, b in pairwise(ts)), name
        assert len(ts) == round(4.5 / period), name
    assert all(abs(b["t"] - a["t"] - 0.02) < 1e-9 for a, b in pairwise(rows)), "one step per ms"
    hbs = decoded(tx, "HEARTBEAT")
    flood_hb = [h for h in hbs if 1.0 <= h["_t"] <= 3.0]  # frames of [1.0, 3.0) s
    assert flood_hb and all(h["warnings"] & RX_OVERRUN for h in flood_hb)
    late = [(h["_t"], h["warnings"]) for h in hbs if h["warnings"] & RX_OVERRUN and not 1.0 <= h["_t"] <= 3.0]
    assert not late, late
    at = {round(r["t"], 3): r for r in rows}
    assert at[0.98]["v"] == pytest.approx(0.3, abs=0.01)
    assert abs(at[2.98]["v"]) < 0.005, "the flood's CMD_VELOCITY 0 were obeyed"
    assert at[4.48]["v"] == pytest.approx(0.3, abs=0.01), "and the next valid command after it"
    print(f"\nreplayed flood (100 frames/ms, 2 s): every telemetry period exact, RX_OVERRUN in "
          f"{len(flood_hb)}/{len(flood_hb)} heartbeats of the flood, obeyed 0.3 m/s after it")


# ---------------------------------------------------------------- the host dies while driving

HOST = """
import can, sys, time
sys.path.insert(0, {tests!r})
from simbus import send
bus = can.Bus(interface="socketcan", channel={channel!r})
print("streaming", flush=True)
while True:
    send(bus, "CMD_VELOCITY", linear=0.3, angular=0.0)
    time.sleep(0.02)
"""


def test_host_killed_while_driving_robot_stops_by_watchdog_live(spawn, bus, tmp_path):
    spawn([SIM, "--channel", CHANNEL, "--nvm", tmp_path / "nvm.bin"], "ddrive-sim")
    wait_for(bus, "HEARTBEAT", timeout=120)
    # 10 ms heartbeats: CMD_TIMEOUT is seen within 10 ms of the firmware raising it
    assert param(bus, "WRITE", "heartbeat_period", 10)["status"] == "OK"
    send(bus, "SET_STATE", request=1)
    wait_for(bus, "HEARTBEAT", lambda s: s["state"] == ACTIVE, fresh=True)
    host = spawn([PY, "-c", HOST.format(tests=str(ROOT / "tests" / "integration"), channel=CHANNEL)], "host")
    host.wait_line("streaming")
    # every frame on the bus, in order: the host's commands, then what the robot did
    last_cmd = flagged = stopped = None
    killed = False
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and stopped is None:
        m = bus.recv(timeout=0.1)
        d = decode(m) if m is not None else None
        if not d:
            continue
        if d[0] == "CMD_VELOCITY":
            last_cmd = m.timestamp
        elif d[0] == "ODOM_TWIST" and not killed and d[1]["linear"] > 0.28:
            host.p.send_signal(signal.SIGKILL)  # driving at speed: the host dies
            host.p.wait(5)
            killed = True
        elif d[0] == "HEARTBEAT" and killed and d[1]["warnings"] & CMD_TIMEOUT and flagged is None:
            flagged = m.timestamp
        elif d[0] == "ODOM_TWIST" and flagged and abs(d[1]["linear"]) < 0.005:
            stopped = m.timestamp
    assert killed and last_cmd and flagged and stopped, (killed, last_cmd, flagged, stopped)
    dt_flag, dt_stop = flagged - last_cmd, stopped - last_cmd
    print(f"\nhost SIGKILLed: CMD_TIMEOUT {dt_flag * 1e3:.0f} ms after its last command on the bus "
          f"(cmd_timeout 250 ms + one 1 ms step, + up to 10 ms to the next heartbeat), "
          f"at rest (|v| < 5 mm/s) after {dt_stop * 1e3:.0f} ms")
    # live slack for a shared 1-vCPU guest: 30 ms early (the simulator catching up after a
    # late wake-up), 100 ms late; the exact bound is the replay test below
    assert 0.250 - 0.030 <= dt_flag <= 0.250 + 0.001 + 0.010 + 0.100
    # STOP ramps 0.3 m/s down at 2 m/s^2 (150 ms), the wheels follow with tau = 0.18 s
    assert dt_stop <= 0.250 + 0.150 + 0.600


@pytest.mark.parametrize("action", ["STOP", "COAST"])
def test_commands_stop_robot_stops_within_cmd_timeout_plus_one_step(tmp_path, action):
    cmds = commands(0.01, 1.5, "CMD_VELOCITY", period=0.02, linear=0.3, angular=0.0)
    t_last = float(cmds[-1][1:cmds[-1].index(")")])  # 1.49 s
    # timeout_action is a protection setting: written in IDLE, before the ENABLE (docs/protocol.md)
    lines = [param_line(0.0, WRITE, "timeout_action", 0 if action == "STOP" else 1)] + fast_log() + cmds
    rows, _ = run_replay(tmp_path, lines, 3.0)
    hit = first(rows, lambda r: int(r["warnings"]) & CMD_TIMEOUT, after=t_last)
    assert hit is not None
    dt = hit["t"] - t_last
    print(f"\ncommands stop ({action}): watchdog acts {dt * 1e3:.0f} ms after the last command "
          f"(simulated; cmd_timeout 250 ms)")
    assert 0.250 - 1e-9 <= dt <= 0.250 + 0.001 + 1e-9
    before = [r for r in rows if t_last + 0.1 <= r["t"] < hit["t"] - 1e-9]
    assert all(abs(r["v"] - 0.3) < 0.01 for r in before), "it kept going until the timeout"
    if action == "COAST":
        assert hit["cmd_left_voltage"] == 0 and hit["cmd_right_voltage"] == 0
        assert all(r["left_voltage"] == 0 and r["right_voltage"] == 0 for r in rows if r["t"] >= hit["t"])
    else:  # STOP: the voltage falls as the command ramps down
        later = first(rows, lambda r: True, after=hit["t"] + 0.05)
        assert later["cmd_left_voltage"] < hit["cmd_left_voltage"]
    assert abs(rows[-1]["v"]) < 0.005


# ---------------------------------------------------------------- the 32-bit time wrap

@pytest.mark.parametrize("fault", ["", "wheel-stall-left", "battery-sag"])
def test_behaviour_across_the_time_wrap_is_identical_and_exact(tmp_path, fault):
    """The firmware's microsecond counter wraps 0.1 s after the last command (or in the
    middle of a fault's debounce): the run is bit for bit the run with epoch 0, the
    watchdog acts exactly cmd_timeout after the last command, the fault latches exactly
    its debounce later, and every telemetry period is exact."""
    cmds = commands(0.01, 1.5, "CMD_WHEELS", period=0.02, left=6.0, right=6.0)
    t_last = float(cmds[-1][1:cmds[-1].index(")")])
    t_wrap = t_last + 0.1
    extra = []
    if fault == "wheel-stall-left":  # debounce 200 ms (after the estimate falls): spans the wrap
        extra = ["--fault", f"{fault}@{t_wrap - 0.1:.3f}"]
    elif fault == "battery-sag":     # debounce 50 ms: spans the wrap
        extra = ["--fault", f"{fault}@{t_wrap - 0.02:.3f}:8"]
    epoch = (1 << 32) - round(t_wrap * 1e6)
    runs = {}
    for e in (0, epoch):
        runs[e] = run_replay(tmp_path, fast_log() + cmds, 3.0, "--epoch-us", str(e), *extra, name=f"e{e}")
        runs[e] = (runs[e], (tmp_path / f"e{e}.csv").read_bytes(), (tmp_path / f"e{e}.tx.log").read_bytes())
    (rows, tx), csv0, tx0 = runs[0]
    _, csv1, tx1 = runs[epoch]
    assert csv1 == csv0 and tx1 == tx0, "the time base's wrap changed what the firmware did"
    if fault == "":
        hit = first(rows, lambda r: int(r["warnings"]) & CMD_TIMEOUT, after=t_last)
        assert hit["t"] - t_last == pytest.approx(0.250, abs=1e-9)
    elif fault == "battery-sag":
        hit = first(rows, lambda r: r["faults"] != 0)
        assert hit["t"] - (t_wrap - 0.02) == pytest.approx(0.050, abs=1e-9)
    else:
        hit = first(rows, lambda r: r["faults"] != 0)
        assert 0.200 <= hit["t"] - (t_wrap - 0.1) <= 0.300
    for name, period in (("HEARTBEAT", 0.1), ("POWER_STATE", 0.1), ("ODOM_POSE", 0.001),
                         ("WHEEL_STATE", 0.001)):
        ts = [t for t, i, _ in tx if i == msg_id(name) and t >= 0.1]  # odom_period 1 ms from 1 ms on
        assert all(abs(b - a - period) < 1e-9 for a, b in pairwise(ts)), name


# ---------------------------------------------------------------- valgrind

@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_sim_under_valgrind_memcheck_10_s_no_errors(tmp_path):
    lines = fast_log() + [param_line(0.003, WRITE, "odom_period", 5)]
    lines += commands(0.01, 3.0, "CMD_VELOCITY", period=0.02, linear=0.4, angular=1.0)
    lines += commands(3.0, 6.0, "CMD_WHEELS", period=0.02, left=-8.0, right=6.0)
    lines += [frame_line(6.0, "SET_POSE", x=1.0, y=-2.0, theta=0.5), param_line(6.1, SAVE, "node_id"),
              frame_line(8.0, "CLEAR_FAULTS"), frame_line(8.1, "SET_STATE", request=1),
              frame_line(8.2, "ESTOP"), "(8.300000) vcan0 02F#0102"]  # and an unknown msg
    lines += commands(8.3, 10.0, "CMD_WHEELS", period=0.02, left=3.0, right=3.0)
    log = tmp_path / "vg.log"
    log.write_text("\n".join(sorted(lines, key=lambda s: float(s[1:s.index(")")]))) + "\n")
    argv = ["valgrind", "--tool=memcheck", "--error-exitcode=99", "--leak-check=full",
            "--errors-for-leak-kinds=definite,indirect", "-q",
            SIM, "--replay", log, "--speed", "0", "--duration", "10", "--nvm", tmp_path / "nvm.bin",
            "--log", tmp_path / "vg.csv", "--tx-log", tmp_path / "vg.tx.log", "--truth",
            "--epoch-us", str((1 << 32) - 5_000_000),
            "--fault", "wheel-stall-left@6.5+0.5", "--fault", "can-rx-drop@1+1:30",
            "--fault", "battery-sag@9+0.5:8"]
    if Path(f"/sys/class/net/{CHANNEL}").exists():
        argv += ["--channel", CHANNEL]  # the live link's code too
    r = subprocess.run([str(a) for a in argv], capture_output=True, text=True, timeout=600, check=False)
    print(f"\nvalgrind memcheck, 10 s simulated: exit {r.returncode}; {r.stderr.strip() or 'no errors'}")
    assert r.returncode == 0, r.stderr
    assert len((tmp_path / "vg.csv").read_text().splitlines()) > 1000


# ---------------------------------------------------------------- short soak

def test_short_soak_across_the_time_wrap(tmp_path):
    r = subprocess.run([PY, ROOT / "tools" / "soak.py", "--hours", "0.25", "--quiet", "--seed", "3",
                        "--epoch-us", str((1 << 32) - 300_000_000)],
                       capture_output=True, text=True, timeout=600, check=False)
    print("\n" + r.stdout)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "32-bit us wraps        1" in r.stdout
    assert "soak: ok" in r.stdout
