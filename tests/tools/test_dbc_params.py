"""The DBC as the one source of every parameter (docs/protocol.md, "Parameters").

- A default changed in a temporary copy of proto/ddrive.dbc reaches the firmware (a build
  from that copy into a temporary build directory: its generated table, its
  PARAM_RESPONSE and its watchdog), the host package and the fake robot.
- Every PARAM_RESPONSE the firmware sends, for all 256 indices, decodes with the DBC
  (value_unknown, SG_MUL_VAL_ 16-255), and a broadcast ESTOP at id 0x000 decodes as
  ESTOP_BROADCAST with `cantools decode`.

Runs the simulator with --replay --speed 0 and --tx-log: no CAN interface needed.
"""
from __future__ import annotations

import csv
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import can
import cantools
import pytest

ROOT = Path(__file__).resolve().parents[2]
DBC = ROOT / "proto" / "ddrive.dbc"
PY = ROOT / ".venv" / "bin" / "python"
SIM = ROOT / "build" / "rel" / "ddrive-sim"
sys.path.insert(0, str(ROOT / "host" / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "support"))
sys.path.insert(0, str(ROOT / "host" / "src"))

import candump
from ddrive.dbc import Protocol
from fakebot import FakeRobot, load_params

DB = cantools.database.load_file(str(DBC), strict=True)
REQ, RESP = DB.get_message_by_name("PARAM_REQUEST"), DB.get_message_by_name("PARAM_RESPONSE")
READ, WRITE = 0, 1
NAME = "cmd_timeout"  # the parameter whose default the copy changes
CMD_TIMEOUT_BIT = 1   # HEARTBEAT warnings


def index_of(name: str) -> int:
    return next(int(k) for k, v in REQ.get_signal_by_name("index").choices.items() if str(v) == name)


def default_raw(db: cantools.database.can.Database, name: str) -> int:
    sig = db.get_message_by_name("PARAM_RESPONSE").get_signal_by_name(f"value_{name}")
    assert sig.raw_initial is not None
    return int(sig.raw_initial)


def line(t: float, frame_id: int, data: bytes) -> str:
    return candump.line(t, frame_id, data)


def replay(sim: Path, tmp: Path, lines: list[str], duration: float) -> tuple[Path, list[tuple[float, int, bytes]]]:
    """Run `sim` on a replay log at --speed 0; returns (--log CSV, --tx-log frames)."""
    log, out, tx = tmp / "in.log", tmp / "run.csv", tmp / "tx.log"
    log.write_text("\n".join(lines) + "\n")
    subprocess.run([sim, "--replay", log, "--speed", "0", "--duration", str(duration),
                    "--log", out, "--tx-log", tx], check=True, timeout=120)
    return out, candump.read(tx)


def param_request(op: int, index: int, raw: int = 0) -> bytes:
    return struct.pack("<BBxxi", op, index, raw)


@pytest.fixture(scope="module")
def changed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, int]:
    """(DBC copy with NAME's default changed, ddrive-sim built from it, the new raw default)."""
    tmp = tmp_path_factory.mktemp("dbc")
    old = default_raw(DB, NAME)
    new = old + 150
    text = DBC.read_text()
    attr = f'BA_ "GenSigStartValue" SG_ {RESP.frame_id} value_{NAME} {old};'
    assert text.count(attr) == 1, f"the DBC declares {NAME}'s default once: {attr}"
    dbc = tmp / "ddrive.dbc"
    dbc.write_text(text.replace(attr, attr.replace(f" {old};", f" {new};")))
    build = tmp / "build"
    subprocess.run(["make", "--no-print-directory", "-j2", f"BUILD={build}", f"DBC={dbc}",
                    f"PY={PY}", f"{build}/rel/ddrive-sim"], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL, timeout=600)
    return dbc, build, new


def test_changed_default_reaches_the_generated_firmware_table(changed):
    _dbc, build, new = changed
    header = (build / "gen" / "ddrive_params.h").read_text()
    assert f"#define PARAM_{NAME.upper()}_DEFAULT_RAW {new}\n" in header
    table = (build / "gen" / "ddrive_params.c").read_text()
    assert f"PARAM_{NAME.upper()}_DEFAULT_RAW" in table
    code = "".join(ln for ln in table.splitlines() if not ln.startswith("#include"))
    assert '"' not in code, "no name or unit string goes into flash"


def test_changed_default_is_what_the_firmware_reports_and_obeys(changed, tmp_path):
    dbc, build, new = changed
    db = cantools.database.load_file(str(dbc), strict=True)
    # SET_STATE and CMD_VELOCITY end in an E2E counter and CRC, unchecked with e2e_mode OFF
    enable = line(0.0, 0x022, b"\x01\x00\x00")
    read = line(0.001, 0x028, param_request(READ, index_of(NAME)))
    move = line(0.01, 0x024, struct.pack("<hhxx", 100, 0))  # one CMD_VELOCITY, then silence
    out, frames = replay(build / "rel" / "ddrive-sim", tmp_path, [enable, read, move], 1.0)
    replies = [db.decode_message(fid, data) for _, fid, data in frames if fid == 0x029]
    assert len(replies) == 1
    phys = new * db.get_message_by_name("PARAM_RESPONSE").get_signal_by_name(f"value_{NAME}").scale
    assert replies[0][f"value_{NAME}"] == pytest.approx(phys)
    # the watchdog (raw -> ms derived from the DBC scale) fires cmd_timeout after the command
    with open(out) as f:
        hit = next(r for r in csv.DictReader(f) if int(r["warnings"]) & CMD_TIMEOUT_BIT)
    odom_s = default_raw(db, "odom_period") * 1e-3  # --log rows come every odom_period
    assert phys - 1e-9 <= float(hit["t"]) - 0.01 <= phys + odom_s + 1e-9


def test_changed_default_is_what_host_and_fake_robot_use(changed):
    dbc, _, new = changed
    info = Protocol(cantools.database.load_file(str(dbc), strict=True), dbc).param(NAME)
    assert info.default == pytest.approx(new * info.scale)
    assert Protocol.load().param(NAME).default == pytest.approx(default_raw(DB, NAME) * info.scale)
    row = load_params(dbc)[index_of(NAME)]
    assert row.default == new
    channel = f"dbc-params-{os.getpid()}"
    with FakeRobot(channel, dbc=dbc) as fake, can.Bus(interface="virtual", channel=channel) as bus:
        bus.send(can.Message(arbitration_id=0x028, data=param_request(READ, index_of(NAME)),
                             is_extended_id=False))
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            msg = bus.recv(timeout=1.0)
            if msg is not None and msg.arbitration_id == 0x029:
                break
        else:
            pytest.fail("no PARAM_RESPONSE from the fake robot within 30 s")
        assert struct.unpack("<BBBxi", msg.data)[3] == new
        assert fake.value(NAME) == pytest.approx(new * info.scale)


def test_every_param_response_for_all_256_indices_decodes(tmp_path):
    """READ and WRITE of every index 0..255, in IDLE: each reply decodes with the DBC,
    indices without a parameter as UNKNOWN_INDEX with value_unknown 0."""
    assert SIM.is_file(), f"{SIM} missing: make all"
    lines, t = [], 0.0
    for op in (READ, WRITE):
        for index in range(256):
            lines.append(line(t, 0x028, param_request(op, index, 0)))
            t += 0.001
    _, frames = replay(SIM, tmp_path, lines, t + 0.01)
    replies = [(fid, data) for _, fid, data in frames if fid == 0x029]
    assert len(replies) == 512
    known = len(REQ.get_signal_by_name("index").choices)
    seen = set()
    for fid, data in replies:
        dec = DB.decode_message(fid, data, decode_choices=False)
        seen.add((dec["op"], dec["index"]))
        if dec["index"] >= known:
            assert dec["status"] == 1 and dec["value_unknown"] == 0, dec  # UNKNOWN_INDEX
    assert seen == {(op, i) for op in (READ, WRITE) for i in range(256)}


def test_broadcast_estop_decodes_with_cantools_decode():
    """`candump vcan0 | cantools decode proto/ddrive.dbc` names the frame at id 0x000."""
    dump = "  vcan0  000   [0] \n  vcan0  020   [0] \n"
    r = subprocess.run([PY, "-m", "cantools", "decode", str(DBC)], input=dump, text=True,
                       capture_output=True, check=True, timeout=60)
    assert "Unknown" not in r.stdout, r.stdout
    broadcast, node1 = r.stdout.split("vcan0  020")
    assert "ESTOP_BROADCAST(" in broadcast, r.stdout
    assert "ESTOP(" in node1 and "BROADCAST" not in node1, r.stdout
