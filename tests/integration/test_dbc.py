"""proto/ddrive.dbc against the product contract (docs/protocol.md §3-4, docs/firmware.md §7).

Needs no CAN interface: it only loads the DBC with cantools. The expected
values below are transcribed from docs/protocol.md §3-4, docs/firmware.md §7 and the
parameter table the project started from, not from the DBC, so the two cannot silently drift apart.
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cantools
import pytest

DBC = Path(__file__).resolve().parents[2] / "proto" / "ddrive.dbc"
NODE = 1  # the DBC describes node 1: id = node << 5 | msg
PI = math.pi


@dataclass(frozen=True)
class Sig:
    unit: str = ""  # the documented unit ("" = none)
    resolution: float | None = None  # upper bound on the scale
    lo: float | None = None  # the DBC range must include [lo, hi]
    hi: float | None = None


@dataclass(frozen=True)
class Msg:
    msg: int
    sender: str  # DBC node: Host, Robot, Sim
    cycle_ms: int | None  # None: event
    signals: dict[str, Sig]
    dlc: int | None = None  # when docs/protocol.md fixes it
    node: int = NODE  # 0: a broadcast message, its id is the same for every node


POSE = {
    "x": Sig("m", 0.0001, -800, 800),
    "y": Sig("m", 0.0001, -800, 800),
    "theta": Sig("rad", 0.0001, -PI, PI),
}

E2E = {"e2e_counter": Sig("", 1, 0, 15), "e2e_crc": Sig("", 1, 0, 255)}

# docs/protocol.md §3-4 tables; rates: 10 Hz = 100 ms, odom_period default 20 ms.
MESSAGES: dict[str, Msg] = {
    "ESTOP_BROADCAST": Msg(0x00, "Host", None, {}, dlc=0, node=0),
    "ESTOP": Msg(0x00, "Host", None, {}, dlc=0),
    "HEARTBEAT": Msg(0x01, "Robot", 100, {
        "state": Sig(), "faults": Sig(), "warnings": Sig(), "rx_errors": Sig(), "counter": Sig(),
    }),
    # E2E (docs/protocol.md "End-to-end protection"): an alive counter and a CRC-8 close
    # SET_STATE, CMD_VELOCITY and CMD_WHEELS, whose DLCs grew for them
    "SET_STATE": Msg(0x02, "Host", None, {"request": Sig(), **E2E}, dlc=3),
    "CLEAR_FAULTS": Msg(0x03, "Host", None, {}, dlc=0),
    "CMD_VELOCITY": Msg(0x04, "Host", None, {
        "linear": Sig("m/s", 0.001, -10, 10),
        "angular": Sig("rad/s", 0.001, -30, 30),
        **E2E,
    }, dlc=6),
    "CMD_WHEELS": Msg(0x05, "Host", None, {
        "left": Sig("rad/s", 0.001, -100, 100),
        "right": Sig("rad/s", 0.001, -100, 100),
        **E2E,
    }),
    "CMD_GOTO": Msg(0x06, "Host", None, {  # docs/goto.md
        "x": Sig("m", 0.001, -32.768, 32.767), "y": Sig("m", 0.001, -32.768, 32.767),
        "theta": Sig("rad", 0.0001, -PI, PI), "goal_id": Sig("", 1, 1, 255), "flags": Sig(),
        "e2e_counter": Sig("", 1, 0, 15),  # E2E counter only: no room for a CRC
    }, dlc=8),
    "SET_POSE": Msg(0x07, "Host", None, POSE),
    "PARAM_REQUEST": Msg(0x08, "Host", None, {"op": Sig(), "index": Sig()}),
    "PARAM_RESPONSE": Msg(0x09, "Robot", None, {"op": Sig(), "index": Sig(), "status": Sig()}),
    "ODOM_POSE": Msg(0x0A, "Robot", 20, POSE),
    "ODOM_TWIST": Msg(0x0B, "Robot", 20, {
        "linear": Sig("m/s", 0.001), "angular": Sig("rad/s", 0.001),
    }),
    "WHEEL_STATE": Msg(0x0C, "Robot", 20, {
        "left_speed": Sig("rad/s", 0.01, -100, 100),
        "right_speed": Sig("rad/s", 0.01, -100, 100),
        "left_voltage": Sig("V", 0.01, -30, 30),
        "right_voltage": Sig("V", 0.01, -30, 30),
    }),
    "POWER_STATE": Msg(0x0D, "Robot", 100, {  # 24-bit currents: 100 A drives (issue 28)
        "left_current": Sig("A", 0.001, -150, 150),
        "right_current": Sig("A", 0.001, -150, 150),
        "battery_voltage": Sig("V", 0.01, 0, 60),
    }),
    # calibration progress (docs/calibration.md): event, 100 ms while CALIBRATING
    "CALIB_STATUS": Msg(0x0F, "Robot", None, {
        "step": Sig(), "side": Sig(), "progress": Sig("%", 1, 0, 100), "result": Sig(),
    }, dlc=4),
    "GOAL_STATUS": Msg(0x0E, "Robot", 100, {  # on change, and 10 Hz while a goal is active
        "goal_id": Sig(), "status": Sig(), "reason": Sig(), "queued": Sig("", 1, 0, 15),
        "distance": Sig("m", 0.001, 0, 16000), "heading_error": Sig("rad", 0.0001, -PI, PI),
    }, dlc=8),
    # E2E (docs/protocol.md section 9): where each protected message's sequence stands
    "ALIVE_COUNTERS": Msg(0x10, "Robot", None, {
        "e2e_set_state": Sig("", 1, 0, 15), "e2e_cmd_velocity": Sig("", 1, 0, 15),
        "e2e_cmd_wheels": Sig("", 1, 0, 15), "e2e_cmd_goto": Sig("", 1, 0, 15),
    }, dlc=2),
    "SIM_TRUTH": Msg(0x1F, "Sim", 20, POSE),
    # --lockstep (docs/lockstep.md): simulator-only, like SIM_TRUTH
    "SIM_STEP": Msg(0x1D, "Host", None, {"steps": Sig("", 1, 1, 65535), "seq": Sig("", 1, 0, 255)},
                    dlc=3),
    "SIM_CLOCK": Msg(0x1E, "Sim", None, {"time_us": Sig("us", 1, 0, 2**63)}, dlc=8),
}

ENUMS: dict[tuple[str, str], dict[int, str]] = {
    ("HEARTBEAT", "state"): {0: "BOOT", 1: "IDLE", 2: "ACTIVE", 3: "FAULT", 4: "ESTOP",
                             5: "CALIBRATING"},
    ("HEARTBEAT", "faults"): {1: "OVERCURRENT_LEFT", 2: "OVERCURRENT_RIGHT", 4: "UNDERVOLTAGE",
                              8: "ENCODER_LEFT", 16: "ENCODER_RIGHT"},
    ("HEARTBEAT", "warnings"): {1: "CMD_TIMEOUT", 2: "NVM_DEFAULTS", 4: "RX_OVERRUN", 8: "E2E_ERROR",
                                16: "CAN_ERROR", 32: "CALIBRATION_FAILED", 64: "CLEAR_REFUSED"},
    ("SET_STATE", "request"): {0: "DISABLE", 1: "ENABLE", 2: "CALIBRATE"},
    ("CALIB_STATUS", "step"): {0: "NONE", 1: "SETTLE", 2: "RAMP", 3: "HOLD", 4: "REVERSE", 5: "STOP"},
    ("CALIB_STATUS", "result"): {0: "RUNNING", 1: "OK", 2: "ABORTED", 3: "DISAGREE", 4: "NO_TURN",
                                 5: "BATTERY", 6: "NOT_STILL", 7: "IMPLAUSIBLE"},
    ("PARAM_REQUEST", "op"): {0: "READ", 1: "WRITE", 2: "SAVE", 3: "LOAD_DEFAULTS"},
    ("PARAM_RESPONSE", "op"): {0: "READ", 1: "WRITE", 2: "SAVE", 3: "LOAD_DEFAULTS"},
    ("PARAM_RESPONSE", "status"): {0: "OK", 1: "UNKNOWN_INDEX", 2: "OUT_OF_RANGE", 3: "READ_ONLY",
                                   4: "NOT_IN_THIS_STATE", 5: "NVM_ERROR"},
    ("PARAM_REQUEST", "value_timeout_action"): {0: "STOP", 1: "COAST"},
    ("PARAM_RESPONSE", "value_timeout_action"): {0: "STOP", 1: "COAST"},
}

# Parameter units, and the DBC spellings accepted for each.
UNITS = {
    "": {""},
    "m": {"m"},
    "counts per wheel revolution": {"counts/rev", "count/rev", "counts"},
    "m/s": {"m/s"},
    "rad/s": {"rad/s"},
    "m/s²": {"m/s^2", "m/s2", "m/s²"},
    "rad/s²": {"rad/s^2", "rad/s2", "rad/s²"},
    "V per rad/s": {"V/(rad/s)", "V*s/rad", "Vs/rad", "V.s/rad"},
    "ohm": {"Ohm"},
    "V": {"V"},
    "Hz": {"Hz"},
    "rad": {"rad"},
    "V per rad": {"V/rad"},
    "A": {"A"},
    "s": {"s"},
    "ms": {"ms"},
}


@dataclass(frozen=True)
class Param:
    index: int
    name: str
    unit: str  # physical unit


# docs/firmware.md's parameters and units. Scale, range, default and access are the DBC's alone
# (proto/ddrive.dbc declares each once); the tests below check they are well formed.
PARAMS = [
    Param(0, "node_id", ""),
    Param(1, "wheel_radius", "m"),
    Param(2, "wheel_separation", "m"),
    Param(3, "encoder_cpr", "counts per wheel revolution"),
    Param(4, "max_linear_speed", "m/s"),
    Param(5, "max_angular_speed", "rad/s"),
    Param(6, "max_linear_accel", "m/s²"),
    Param(7, "max_angular_accel", "rad/s²"),
    Param(8, "speed_kp", "V per rad/s"),
    Param(9, "speed_ki", "V per rad"),
    Param(10, "current_limit", "A"),
    Param(11, "cmd_timeout", "s"),
    Param(12, "timeout_action", ""),
    Param(13, "odom_period", "ms"),
    Param(14, "heartbeat_period", "ms"),
    Param(15, "firmware_version", ""),
    # version 2 (docs/protocol.md): any robot, goto, end-to-end protection
    Param(16, "gear_ratio", ""),
    Param(17, "motor_resistance", "ohm"),
    Param(18, "motor_back_emf", "V per rad/s"),
    Param(19, "undervoltage_trip", "V"),
    Param(20, "control_bandwidth", "Hz"),
    Param(21, "goal_pos_tol", "m"),
    Param(22, "goal_heading_tol", "rad"),
    Param(23, "goal_blend", "m"),
    Param(24, "e2e_mode", ""),
    Param(25, "e2e_max_delta", ""),
    # UMBmark's per-side radius (docs/imperfections.md §10)
    Param(26, "wheel_diameter_ratio", ""),
]
ACCESS = {"node_id": "IDLE", "wheel_radius": "IDLE", "wheel_separation": "IDLE",
          "encoder_cpr": "IDLE", "firmware_version": "READ_ONLY", "gear_ratio": "IDLE",
          "motor_resistance": "IDLE", "motor_back_emf": "IDLE", "wheel_diameter_ratio": "IDLE",
          # the protection parameters: never while driven (issue 22, docs/firmware.md section 7)
          "current_limit": "STOPPED", "cmd_timeout": "STOPPED", "timeout_action": "STOPPED",
          "undervoltage_trip": "STOPPED", "e2e_mode": "STOPPED", "e2e_max_delta": "STOPPED"}

EPS = 1e-9


@pytest.fixture(scope="module")
def db() -> Any:
    return cantools.database.load_file(str(DBC), strict=True)


def width_range(sig: Any) -> tuple[float, float]:
    """Physical range the raw bit width can carry."""
    if sig.is_signed:
        lo, hi = -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    else:
        lo, hi = 0, (1 << sig.length) - 1
    return lo * sig.scale + sig.offset, hi * sig.scale + sig.offset


def assert_covers(sig: Any, lo: float, hi: float, what: str) -> None:
    assert sig.minimum is not None and sig.maximum is not None, f"{what}: no range in the DBC"
    assert sig.minimum <= lo + EPS * max(1.0, abs(lo)), f"{what}: DBC min {sig.minimum} > {lo}"
    assert sig.maximum >= hi - EPS * max(1.0, abs(hi)), f"{what}: DBC max {sig.maximum} < {hi}"
    wlo, whi = width_range(sig)
    assert wlo <= lo + EPS and whi >= hi - EPS, f"{what}: {sig.length}-bit raw cannot carry {lo}..{hi}"


def unit_of(sig: Any) -> str:
    return sig.unit or ""


def test_dbc_loads_strict_without_warnings(caplog: pytest.LogCaptureFixture) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with caplog.at_level(logging.DEBUG):
            cantools.database.load_file(str(DBC), strict=True)
    noisy = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert not noisy, [r.getMessage() for r in noisy]


def test_dbc_has_exactly_the_spec_messages(db: Any) -> None:
    assert {m.name for m in db.messages} == set(MESSAGES)


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_message_id_dlc_sender(db: Any, name: str) -> None:
    spec = MESSAGES[name]
    m = db.get_message_by_name(name)
    assert m.frame_id == (spec.node << 5) | spec.msg
    assert not m.is_extended_frame
    assert m.senders == [spec.sender]
    assert 0 <= m.length <= 8
    if spec.dlc is not None:
        assert m.length == spec.dlc
    # One DLC per message, and no padding: the last signal ends in the last byte.
    end_bit = max((s.start + s.length for s in m.signals), default=0)
    assert m.length == (end_bit + 7) // 8


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_message_cycle_time(db: Any, name: str) -> None:
    spec = MESSAGES[name]
    m = db.get_message_by_name(name)
    if spec.cycle_ms is None:
        assert not m.cycle_time, f"{name} is an event message"
    else:
        assert m.cycle_time == spec.cycle_ms
        assert m.send_type == "Cyclic"


@pytest.mark.parametrize("name", sorted(MESSAGES))
def test_message_signals_units_resolution_range(db: Any, name: str) -> None:
    spec = MESSAGES[name]
    m = db.get_message_by_name(name)
    plain = {s.name for s in m.signals if s.multiplexer_ids is None}
    assert plain == set(spec.signals)
    for sname, want in spec.signals.items():
        s = m.get_signal_by_name(sname)
        what = f"{name}.{sname}"
        assert s.byte_order == "little_endian", what
        assert unit_of(s) == want.unit, f"{what}: unit {s.unit!r}"
        assert s.offset == 0, what
        if want.resolution is not None:
            assert s.scale <= want.resolution * (1 + EPS), f"{what}: scale {s.scale}"
        if want.lo is not None and want.hi is not None:
            assert_covers(s, want.lo, want.hi, what)


@pytest.mark.parametrize(("msg", "sig"), sorted(ENUMS))
def test_enum_value_tables(db: Any, msg: str, sig: str) -> None:
    s = db.get_message_by_name(msg).get_signal_by_name(sig)
    assert s.choices is not None, f"{msg}.{sig} has no value table"
    assert {int(k): str(v) for k, v in s.choices.items()} == ENUMS[(msg, sig)]
    # every enum value fits the signal's raw range
    lo, hi = width_range(s)
    assert all(lo <= k <= hi for k in ENUMS[(msg, sig)])


@pytest.mark.parametrize("msg", ["PARAM_REQUEST", "PARAM_RESPONSE"])
def test_parameter_multiplexer_has_each_spec_parameter(db: Any, msg: str) -> None:
    m = db.get_message_by_name(msg)
    index = m.get_signal_by_name("index")
    assert index.is_multiplexer
    assert index.length >= 4
    assert {int(k): str(v) for k, v in index.choices.items()} == {p.index: p.name for p in PARAMS}

    muxed = [s for s in m.signals if s.multiplexer_ids is not None and s.name != "value_unknown"]
    unknown = m.get_signal_by_name("value_unknown")  # every other index decodes too
    assert sorted(unknown.multiplexer_ids) == list(range(len(PARAMS), 256))
    assert index.length == 8 and index.maximum == 255
    by_index: dict[int, list[Any]] = {}
    for s in muxed:
        assert s.multiplexer_signal == "index"
        for i in s.multiplexer_ids:
            by_index.setdefault(i, []).append(s)
    assert set(by_index) == {p.index for p in PARAMS}

    for p in PARAMS:
        sigs = by_index[p.index]
        assert len(sigs) == 1, f"{msg} index {p.index}: {[s.name for s in sigs]}"
        s = sigs[0]
        what = f"{msg}.{s.name}"
        assert s.name == f"value_{p.name}"
        assert s.is_signed and s.length == 32, f"{what}: parameters travel as int32"
        assert s.byte_order == "little_endian"
        assert s.offset == 0
        assert unit_of(s) in UNITS[p.unit], f"{what}: unit {s.unit!r} for the expected {p.unit!r}"
        assert s.minimum is not None and s.maximum is not None, f"{what}: no range"
        assert_covers(s, s.minimum, s.maximum, what)
        twin = db.get_message_by_name("PARAM_RESPONSE").get_signal_by_name(s.name)
        assert (s.scale, s.minimum, s.maximum, s.unit) == (
            twin.scale, twin.minimum, twin.maximum, twin.unit), f"{what} differs from PARAM_RESPONSE"
        if msg == "PARAM_RESPONSE":
            assert s.raw_initial is not None, f"{what}: no GenSigStartValue (default)"
            assert s.minimum <= s.raw_initial * s.scale <= s.maximum, f"{what}: default out of range"
            access = db.dbc.attribute_definitions["ParamAccess"].choices[
                s.dbc.attributes["ParamAccess"].value]
            assert access == ACCESS.get(p.name, "ANY"), f"{what}: ParamAccess {access}"


def test_parameter_values_round_trip_through_cantools(db: Any) -> None:
    """Each parameter's raw limits survive physical encode/decode (the scale is usable)."""
    m = db.get_message_by_name("PARAM_REQUEST")
    for p in PARAMS:
        s = m.get_signal_by_name(f"value_{p.name}")
        for raw in {round(s.minimum / s.scale), round(s.maximum / s.scale)}:
            phys = raw * s.scale
            data = m.encode({"op": 1, "index": p.index, f"value_{p.name}": phys}, strict=True)
            dec = m.decode(data, decode_choices=False, scaling=False)
            assert dec[f"value_{p.name}"] == raw, p.name
