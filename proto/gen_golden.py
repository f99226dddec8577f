#!/usr/bin/env python3
"""Write golden CAN vectors for the C protocol layer, computed by cantools.

    .venv/bin/python proto/gen_golden.py [proto/ddrive.dbc] [build/gen/golden.h]

For every message of the DBC, a few sets of physical values (zero, typical,
negative, the DBC's limits, the raw bit-width limits, enum names) are encoded
with cantools; each vector records the node, the 11-bit id, the DLC, the bytes
and the raw integer value of every signal (decoded back by cantools, so the
raw values are cantools' and not this script's arithmetic).

For the robot->host messages the C encoders saturate raw values to the
signal's bit width; `golden_sat_<msg>` vectors give inputs beyond the width and
the bytes cantools produces for the clamped value.

tests/unit/firmware/test_codec.c includes the header and checks the C side against it.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import cantools

NODE_STRIDE = 32  # DBC comment: for node n add (n - 1) * 32 to each id
NODES = (1, 62, 2)  # vector k is for node NODES[k % 3]

# Physical value sets per message. Strings are enum names from the DBC.
# "raw:" entries are raw integers (for bit-width limits beyond the DBC range).
VALUES: dict[str, list[dict[str, Any]]] = {
    "ESTOP_BROADCAST": [{}],
    "ESTOP": [{}, {}],
    "CLEAR_FAULTS": [{}, {}],
    "HEARTBEAT": [
        {"state": "BOOT", "faults": 0, "warnings": 0, "rx_errors": 0, "counter": 0},
        {"state": "ESTOP", "faults": 31, "warnings": 127, "rx_errors": 65535, "counter": 255},
        {"state": "ACTIVE", "faults": 0b10101, "warnings": 4, "rx_errors": 1234, "counter": 17},
        {"state": "FAULT", "faults": 8, "warnings": 2, "rx_errors": 256, "counter": 128},
        {"state": "IDLE", "faults": 1, "warnings": 1, "rx_errors": 0x8001, "counter": 1},
        {"state": "CALIBRATING", "faults": 0, "warnings": 32, "rx_errors": 3, "counter": 9},
    ],
    "SET_STATE": [{"request": "DISABLE"}, {"request": "ENABLE"}, {"request": "CALIBRATE"}],
    "CALIB_STATUS": [
        {"step": "NONE", "side": 0, "progress": 0, "result": "RUNNING"},
        {"step": "REVERSE", "side": 2, "progress": 100, "result": "IMPLAUSIBLE"},
        {"step": "HOLD", "side": 1, "progress": 37, "result": "OK"},
    ],
    "SET_STATE": [
        {"request": "DISABLE", "e2e_counter": 0, "e2e_crc": 0},
        {"request": "ENABLE", "e2e_counter": 15, "e2e_crc": 255},
        {"request": "CALIBRATE", "e2e_counter": 3, "e2e_crc": 7},
    ],
    "CMD_VELOCITY": [
        {"linear": 0.0, "angular": 0.0, "e2e_counter": 0, "e2e_crc": 0},
        {"linear": 10.0, "angular": 30.0, "e2e_counter": 15, "e2e_crc": 255},
        {"linear": -10.0, "angular": -30.0, "e2e_counter": 1, "e2e_crc": 0x5A},
        {"linear": 0.5, "angular": -1.234, "e2e_counter": 7, "e2e_crc": 0xA5},
        {"linear": -0.001, "angular": 0.001, "e2e_counter": 8, "e2e_crc": 1},
        {"linear": "raw:32767", "angular": "raw:-32768", "e2e_counter": 3, "e2e_crc": 0x80},
    ],
    "CMD_WHEELS": [
        {"left": 0.0, "right": 0.0, "e2e_counter": 0, "e2e_crc": 0},
        {"left": 100.0, "right": -100.0, "e2e_counter": 15, "e2e_crc": 255},
        {"left": -12.345, "right": 10.0, "e2e_counter": 9, "e2e_crc": 0x3C},
        {"left": -0.001, "right": 0.001, "e2e_counter": 6, "e2e_crc": 0xC3},
        {"left": "raw:8388607", "right": "raw:-8388608", "e2e_counter": 10, "e2e_crc": 0x11},
    ],
    "SET_POSE": [
        {"x": 0.0, "y": 0.0, "theta": 0.0},
        {"x": 800.0, "y": -800.0, "theta": 3.1416},
        {"x": -800.0, "y": 800.0, "theta": -3.1416},
        {"x": 1.2345, "y": -0.0001, "theta": -1.5708},
        {"x": "raw:8388607", "y": "raw:-8388608", "theta": "raw:-32768"},
        {"x": "raw:-1", "y": "raw:1", "theta": "raw:32767"},
    ],
    "PARAM_REQUEST": [
        {"op": "READ", "index": "node_id", "value_node_id": 1},
        {"op": "WRITE", "index": "wheel_radius", "value_wheel_radius": 0.05},
        {"op": "WRITE", "index": "wheel_separation", "value_wheel_separation": 2.0},
        {"op": "WRITE", "index": "encoder_cpr", "value_encoder_cpr": 1000000},
        {"op": "WRITE", "index": "max_linear_speed", "value_max_linear_speed": 1.5},
        {"op": "WRITE", "index": "max_angular_speed", "value_max_angular_speed": 30.0},
        {"op": "WRITE", "index": "max_linear_accel", "value_max_linear_accel": 100.0},
        {"op": "WRITE", "index": "max_angular_accel", "value_max_angular_accel": 500.0},
        {"op": "WRITE", "index": "speed_kp", "value_speed_kp": 0.123},
        {"op": "WRITE", "index": "speed_ki", "value_speed_ki": 1000.0},
        {"op": "WRITE", "index": "current_limit", "value_current_limit": 4.0},
        {"op": "WRITE", "index": "cmd_timeout", "value_cmd_timeout": 60.0},
        {"op": "WRITE", "index": "timeout_action", "value_timeout_action": "COAST"},
        {"op": "WRITE", "index": "odom_period", "value_odom_period": 1000},
        {"op": "WRITE", "index": "heartbeat_period", "value_heartbeat_period": 10},
        {"op": "READ", "index": "firmware_version", "value_firmware_version": 0x000100},
        {"op": "SAVE", "index": "node_id", "value_node_id": "raw:0"},
        {"op": "LOAD_DEFAULTS", "index": "node_id", "value_node_id": "raw:0"},
        # out of the DBC's range (params rejects them): passed through raw
        {"op": "WRITE", "index": "max_linear_speed", "value_max_linear_speed": "raw:-2147483648"},
        {"op": "WRITE", "index": "speed_ki", "value_speed_ki": "raw:2147483647"},
        {"op": "WRITE", "index": "wheel_radius", "value_wheel_radius": "raw:-5"},
        # indices without a parameter (value_unknown, SG_MUL_VAL_): value 0
        {"op": "READ", "index": 27, "value_unknown": "raw:0"},
        {"op": "WRITE", "index": "wheel_diameter_ratio", "value_wheel_diameter_ratio": 1.0030045},
        {"op": "WRITE", "index": 255, "value_unknown": "raw:0"},
    ],
    "PARAM_RESPONSE": [
        {"op": "READ", "index": "node_id", "status": "OK", "value_node_id": 62},
        {"op": "WRITE", "index": "wheel_radius", "status": "OUT_OF_RANGE", "value_wheel_radius": 0.5},
        {"op": "WRITE", "index": "encoder_cpr", "status": "NOT_IN_THIS_STATE", "value_encoder_cpr": 1920},
        {"op": "WRITE", "index": "firmware_version", "status": "READ_ONLY", "value_firmware_version": 0xFFFFFF},
        {"op": "SAVE", "index": "cmd_timeout", "status": "NVM_ERROR", "value_cmd_timeout": 0.25},
        {"op": "LOAD_DEFAULTS", "index": "timeout_action", "status": "OK", "value_timeout_action": "STOP"},
        {"op": "READ", "index": "heartbeat_period", "status": "UNKNOWN_INDEX", "value_heartbeat_period": 10000},
        {"op": "READ", "index": "speed_kp", "status": "OK", "value_speed_kp": "raw:-2147483648"},
        {"op": "READ", "index": "max_angular_accel", "status": "OK", "value_max_angular_accel": "raw:2147483647"},
        {"op": "READ", "index": 27, "status": "UNKNOWN_INDEX", "value_unknown": "raw:0"},
        {"op": "WRITE", "index": 200, "status": "UNKNOWN_INDEX", "value_unknown": "raw:0"},
    ],
    "ODOM_POSE": [
        {"x": 0.0, "y": 0.0, "theta": 0.0},
        {"x": 800.0, "y": -800.0, "theta": 3.1416},
        {"x": -800.0, "y": 800.0, "theta": -3.1416},
        {"x": 3.5, "y": -0.0001, "theta": 0.7854},
        {"x": "raw:8388607", "y": "raw:-8388608", "theta": "raw:32767"},
        {"x": "raw:-8388608", "y": "raw:8388607", "theta": "raw:-32768"},
    ],
    "ODOM_TWIST": [
        {"linear": 0.0, "angular": 0.0},
        {"linear": 1.728, "angular": -7.93},
        {"linear": -10.0, "angular": 30.0},
        {"linear": "raw:32767", "angular": "raw:-32768"},
    ],
    "WHEEL_STATE": [
        {"left_speed": 0.0, "right_speed": 0.0, "left_voltage": 0.0, "right_voltage": 0.0},
        {"left_speed": 100.0, "right_speed": -100.0, "left_voltage": 30.0, "right_voltage": -30.0},
        {"left_speed": -34.56, "right_speed": 10.01, "left_voltage": -12.0, "right_voltage": 6.25},
        {"left_speed": "raw:32767", "right_speed": "raw:-32768", "left_voltage": "raw:-32768", "right_voltage": "raw:32767"},
    ],
    "POWER_STATE": [
        {"left_current": 0.0, "right_current": 0.0, "battery_voltage": 0.0},
        {"left_current": 30.0, "right_current": -30.0, "battery_voltage": 60.0},
        {"left_current": -5.5, "right_current": 0.2, "battery_voltage": 12.0},
        {"left_current": "raw:32767", "right_current": "raw:-32768", "battery_voltage": "raw:65535"},
    ],
    "CMD_GOTO": [
        {"x": 1.0, "y": 0.5, "theta": 1.5708, "goal_id": 1, "flags": 0, "e2e_counter": 0},
        {"x": -32.768, "y": 32.767, "theta": -3.1416, "goal_id": 255, "flags": 7, "e2e_counter": 15},
        {"x": "raw:-1", "y": "raw:1", "theta": "raw:32767", "goal_id": "raw:0", "flags": "raw:15",
         "e2e_counter": "raw:9"},
    ],
    "ALIVE_COUNTERS": [
        {"e2e_set_state": 0, "e2e_cmd_velocity": 0, "e2e_cmd_wheels": 0, "e2e_cmd_goto": 0},
        {"e2e_set_state": 1, "e2e_cmd_velocity": 9, "e2e_cmd_wheels": 14, "e2e_cmd_goto": 15},
    ],
    "GOAL_STATUS": [
        {"goal_id": 0, "status": "NONE", "reason": "NONE", "queued": 0, "distance": 0.0,
         "heading_error": 0.0},
        {"goal_id": 255, "status": "ABORTED", "reason": "QUEUE_FULL", "queued": 15,
         "distance": 12.345, "heading_error": -3.1416},
    ],
    "SIM_STEP": [
        {"steps": 1, "seq": 0},
        {"steps": 20, "seq": 7},
        {"steps": 65535, "seq": 255},
        {"steps": "raw:0", "seq": 1},
    ],
    "SIM_CLOCK": [  # time_us up to 2^63 - 1: the C vectors hold int64_t
        {"time_us": 0},
        {"time_us": 1000},
        {"time_us": 4294968296},
        {"time_us": "raw:9223372036854775807"},
    ],
    "SIM_TRUTH": [
        {"x": 0.0, "y": 0.0, "theta": 0.0},
        {"x": -800.0, "y": 800.0, "theta": 3.1416},
        {"x": 1.0, "y": -2.0, "theta": -0.0001},
        {"x": "raw:-8388608", "y": "raw:8388607", "theta": "raw:-32768"},
    ],
}

# Robot->host messages whose C encoder saturates; inputs beyond the width.
SATURATING = ("ODOM_POSE", "SIM_TRUTH", "ODOM_TWIST", "WHEEL_STATE", "POWER_STATE")
INT32_MIN, INT32_MAX, UINT32_MAX = -(2**31), 2**31 - 1, 2**32 - 1


def c_name(name: str) -> str:
    return name.lower()


def width_limits(sig: Any) -> tuple[int, int]:
    if sig.is_signed:
        return -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    return 0, (1 << sig.length) - 1


def value_fields(msg: Any) -> list[str]:
    """C field names of a vector: plain signals, and one `value` for the mux group."""
    fields: list[str] = []
    for sig in msg.signals:
        if sig.multiplexer_ids is not None:
            if "value" not in fields:
                fields.append("value")
        else:
            fields.append(sig.name)
    return fields


def encode(msg: Any, values: dict[str, Any]) -> bytes:
    raw_mode = any(isinstance(v, str) and v.startswith("raw:") for v in values.values())
    if raw_mode:
        # Raw integers (bit-width limits may lie beyond the DBC's physical range).
        raw: dict[str, Any] = {}
        for name, v in values.items():
            sig = msg.get_signal_by_name(name)
            if isinstance(v, str) and v.startswith("raw:"):
                raw[name] = int(v[4:])
            elif isinstance(v, str):
                raw[name] = sig.choice_to_number(v)
            elif isinstance(v, int) and sig.choices:
                raw[name] = v  # a number the value table does not name
            else:
                raw[name] = round(v / sig.scale)
        return bytes(msg.encode(raw, scaling=False, strict=False))
    return bytes(msg.encode(values, strict=True))


def raw_values(msg: Any, data: bytes) -> dict[str, int]:
    dec = msg.decode(data, decode_choices=False, scaling=False)
    out: dict[str, int] = {}
    for name, v in dec.items():
        sig = msg.get_signal_by_name(name)
        out["value" if sig.multiplexer_ids is not None else name] = int(v)
    return out


def c_bytes(data: bytes) -> str:
    padded = data + bytes(8 - len(data))
    return "{" + ", ".join(f"0x{b:02x}" for b in padded) + "}"


def main(argv: list[str]) -> int:
    dbc = Path(argv[1]) if len(argv) > 1 else Path("proto/ddrive.dbc")
    out = Path(argv[2]) if len(argv) > 2 else Path("build/gen/golden.h")
    db = cantools.database.load_file(str(dbc), strict=True)
    assert isinstance(db, cantools.database.can.Database)

    # every parameter the list above does not name: a WRITE of its maximum, so the
    # vectors cover every index the DBC declares (test_codec checks that they do)
    req = db.get_message_by_name("PARAM_REQUEST")
    named = {v["index"] for v in VALUES["PARAM_REQUEST"]}
    for sig in req.signals:
        name = sig.name.removeprefix("value_")
        if sig.name.startswith("value_") and name != "unknown" and name not in named:
            VALUES["PARAM_REQUEST"].append({"op": "WRITE", "index": name, sig.name: sig.maximum})

    names = {m.name for m in db.messages}
    if names != set(VALUES):
        print(f"gen_golden: DBC messages {sorted(names)} != value sets {sorted(VALUES)}",
              file=sys.stderr)
        return 1

    lines = [
        (f"/* golden.h - generated by proto/gen_golden.py from {dbc} with cantools "
         f"{cantools.__version__}. Do not edit, do not commit. */"),
        "#ifndef DDRIVE_GOLDEN_H",
        "#define DDRIVE_GOLDEN_H",
        "#include <stdint.h>",
        "",
    ]
    k = 0
    for msg in db.messages:
        fields = value_fields(msg)
        lname = c_name(msg.name)
        members = "".join(f" int64_t {f};" for f in fields)
        lines.append(f"/* {msg.name}: {len(VALUES[msg.name])} vectors */")
        lines.append(f"typedef struct {{ const char *what; uint8_t node_id; uint16_t id; "
                     f"uint8_t dlc; uint8_t data[8];{members} }} golden_{lname}_t;")
        lines.append(f"static const golden_{lname}_t golden_{lname}[] = {{")
        for values in VALUES[msg.name]:
            node = NODES[k % len(NODES)]
            k += 1
            data = encode(msg, values)
            assert len(data) == msg.length
            raw = raw_values(msg, data)
            if msg.frame_id < NODE_STRIDE:  # a broadcast id (node 0): the same for every node
                node = 0
            frame_id = msg.frame_id + (node - 1) * NODE_STRIDE if node else msg.frame_id
            what = ", ".join(f"{n}={v}" for n, v in values.items()) or "no signals"
            vals = "".join(f", INT64_C({raw[f]})" for f in fields)
            lines.append(f'    {{"{what}", {node}, 0x{frame_id:03x}, {msg.length}, '
                         f"{c_bytes(data)}{vals}}},")
        lines.append("};")
        lines.append(f"#define GOLDEN_{msg.name}_N "
                     f"(sizeof golden_{lname} / sizeof golden_{lname}[0])")
        lines.append("")

    for name in SATURATING:
        msg = db.get_message_by_name(name)
        lname = c_name(name)
        sigs = list(msg.signals)
        members = "".join(f" int64_t in_{s.name};" for s in sigs)
        lines.append(f"/* {name}: raw inputs beyond the bit width; bytes of the clamped value */")
        lines.append(f"typedef struct {{ uint8_t data[8];{members} }} golden_sat_{lname}_t;")
        lines.append(f"static const golden_sat_{lname}_t golden_sat_{lname}[] = {{")
        for case in range(4):
            inputs: dict[str, int] = {}
            clamped: dict[str, int] = {}
            for j, s in enumerate(sigs):
                lo, hi = width_limits(s)
                if s.is_signed:
                    choices = (hi + 1, lo - 1, INT32_MAX, INT32_MIN)
                else:
                    choices = (hi + 1, UINT32_MAX, hi + 12345, 0)
                v = choices[(case + j) % 4]
                inputs[s.name] = v
                clamped[s.name] = min(max(v, lo), hi)
            data = bytes(msg.encode(clamped, scaling=False, strict=False))
            vals = "".join(f", INT64_C({inputs[s.name]})" for s in sigs)
            lines.append(f"    {{{c_bytes(data)}{vals}}},")
        lines.append("};")
        lines.append(f"#define GOLDEN_SAT_{name}_N "
                     f"(sizeof golden_sat_{lname} / sizeof golden_sat_{lname}[0])")
        lines.append("")

    lines.append("#endif /* DDRIVE_GOLDEN_H */")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".h.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
