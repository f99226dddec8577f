"""The DBC as the package finds and reads it: lookup, node-id mapping, parameter table."""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from ddrive import DbcError, OutOfRange, ParamError
from ddrive.dbc import Protocol, find_dbc, format_number
from fakebot import PARAMS

REPO_DBC = Path(__file__).resolve().parents[2] / "proto" / "ddrive.dbc"


def test_find_dbc_from_checkout_is_the_repository_copy(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DDRIVE_DBC", raising=False)
    assert find_dbc().resolve() == REPO_DBC


def test_find_dbc_env_var_wins(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    copy = tmp_path / "other.dbc"
    copy.write_bytes(REPO_DBC.read_bytes())
    monkeypatch.setenv("DDRIVE_DBC", str(copy))
    assert find_dbc() == copy


def test_find_dbc_env_var_missing_file_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DDRIVE_DBC", "/nonexistent/ddrive.dbc")
    with pytest.raises(DbcError, match="DDRIVE_DBC"):
        find_dbc()


def test_load_bad_file_is_a_dbc_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.dbc"
    bad.write_text("this is not a DBC")
    with pytest.raises(DbcError, match="cannot parse"):
        Protocol.load(bad)


def test_frame_id_maps_node_into_high_bits() -> None:
    p = Protocol.load()
    assert p.frame_id("HEARTBEAT", 1) == 0x21
    assert p.frame_id("HEARTBEAT", 3) == 0x61
    assert p.frame_id("SET_STATE", 3) == 0x62
    assert p.frame_id("SIM_TRUTH", 3) == 0x7F
    assert p.frame_id("ESTOP", 0) == 0x000
    assert p.frame_id("PARAM_RESPONSE", 62) == (62 << 5) | 0x09


def test_params_match_the_brief_table() -> None:
    p = Protocol.load()
    assert list(p.params) == [row.name for row in PARAMS]
    for index, row in enumerate(PARAMS):
        info = p.params[row.name]
        assert info.index == index
        assert info.scale == pytest.approx(row.scale)
        if not row.read_only:
            assert info.minimum == pytest.approx(row.minimum * row.scale)
            assert info.maximum == pytest.approx(row.maximum * row.scale)
        assert info.default == pytest.approx(row.default * row.scale)
        assert info.access == ("READ_ONLY" if row.read_only else "IDLE" if row.idle_only
                               else "STOPPED" if row.stopped_only else "ANY")
    assert p.params["timeout_action"].choices == {0: "STOP", 1: "COAST"}
    assert p.params["wheel_radius"].unit == "m"


def test_param_info_parse_and_format() -> None:
    p = Protocol.load()
    action = p.param("timeout_action")
    assert action.parse("coast") == 1.0
    assert action.format(0) == "STOP (0)"
    assert p.param("wheel_radius").format(0.05) == "0.05 m"
    assert p.param("odom_period").format(20) == "20 ms"
    with pytest.raises(OutOfRange):
        p.param("wheel_radius").parse("big")


def test_unknown_param_name_is_a_param_error() -> None:
    with pytest.raises(ParamError) as info:
        Protocol.load().param("wheel_diameter")
    assert info.value.status == "UNKNOWN_INDEX"
    assert "wheel_radius" in str(info.value)


def test_encode_checks_dbc_range() -> None:
    p = Protocol.load()
    msg = p.encode("CMD_VELOCITY", 2, {"linear": 0.5, "angular": -1.0})
    assert msg.arbitration_id == 0x44
    payload = (500).to_bytes(2, "little", signed=True) + (-1000).to_bytes(2, "little", signed=True)
    # counter 0, then the E2E CRC computed by hand (CRC-8 SAE J1850 over id LE + bytes 0..4)
    assert bytes(msg.data[:5]) == payload + b"\x00"
    crc = 0xFF
    for b in bytes((0x44, 0x00)) + payload + b"\x00":
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    assert msg.data[5] == crc ^ 0xFF
    with pytest.raises(OutOfRange, match="linear"):
        p.encode("CMD_VELOCITY", 1, {"linear": 20.0, "angular": 0.0})


def test_bit_names_come_from_the_value_table() -> None:
    p = Protocol.load()
    assert p.bit_names("HEARTBEAT", "faults", 0b10101) == (
        "OVERCURRENT_LEFT",
        "UNDERVOLTAGE",
        "ENCODER_RIGHT",
    )
    assert p.bit_names("HEARTBEAT", "warnings", 0) == ()
    assert p.bit_names("HEARTBEAT", "warnings", 0x82) == ("NVM_DEFAULTS", "0x80")


def test_format_number_shows_one_step_of_the_scale() -> None:
    assert format_number(0.0512, 1e-6) == "0.0512"
    assert format_number(12.0, 1) == "12"
    assert format_number(-0.0, 0.01) == "0"
    assert format_number(-0.001, 0.01, strip=False) == "0.00"
    assert format_number(1.5, 0.01, strip=False) == "1.50"


def test_docs_worked_e2e_example_is_right() -> None:
    """docs/protocol.md computes a CMD_VELOCITY's E2E CRC by hand: its cansend line and its
    table of register values are what the CRC gives, and the frame decodes as it says."""
    import re

    from ddrive.dbc import crc8_j1850, e2e_crc

    doc = (Path(__file__).resolve().parents[2] / "docs" / "protocol.md").read_text()
    section = doc[doc.index("## 9 End-to-end protection"):doc.index("## 10 Clearing a fault")]
    found = re.search(r"cansend vcan0 ([0-9A-F]{3})#([0-9A-F]+)", section)
    assert found is not None
    frame_id, data = found.groups()
    fid, raw = int(frame_id, 16), bytes.fromhex(data)
    assert e2e_crc(fid, raw) == raw[-1] == 0xAA
    assert crc8_j1850(b"123456789") == 0x4B
    # the table: byte, register after the XOR, after the 8 shifts
    rows = re.findall(r"^\| ([0-9A-F]{2}) \| ([0-9A-F]{2}) \| ([0-9A-F]{2}) \|$", section, re.M)
    assert [int(b, 16) for b, _, _ in rows] == [fid & 0xFF, fid >> 8, *raw[:-1]]
    reg = 0xFF
    for b, xored, shifted in rows:
        reg ^= int(b, 16)
        assert reg == int(xored, 16)
        for _ in range(8):
            reg = ((reg << 1) ^ 0x1D) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
        assert reg == int(shifted, 16)
    assert reg ^ 0xFF == raw[-1]
    p = Protocol.load()
    f = p.decode(can.Message(arbitration_id=fid, data=raw, is_extended_id=False))
    assert f is not None and f.name == "CMD_VELOCITY"
    assert f.signals["linear"] == pytest.approx(0.5) and f.signals["angular"] == 0
    assert f.signals["e2e_counter"] == 1
    signals = {"linear": 0.5, "angular": 0.0, "e2e_counter": 1}
    assert p.encode("CMD_VELOCITY", 1, signals).data == raw
