#!/usr/bin/env python3
"""Generate the firmware's C codec and parameter table from proto/ddrive.dbc with cantools.

    gen_codec.py DBC OUTDIR

Writes OUTDIR/ddrive_can.{c,h} (the frame codec), OUTDIR/ddrive_can_sat.h (saturating
packers of the messages the robot and the simulator send) and OUTDIR/ddrive_params.{c,h}
(the parameter table). All come from the DBC alone; nothing here knows a parameter by name.

Adding a parameter is one DBC edit (plus the firmware behaviour that uses it):

    1. a name for its index in the `index` value tables (VAL_ 40 and VAL_ 41), the next
       free index (indices stay 0..N-1 without holes; then move the first id of
       value_unknown's SG_MUL_VAL_ ranges up by one);
    2. a multiplexed signal `value_<name> m<index> : 32|32@1- (scale,0) [min|max] "unit"`
       in PARAM_REQUEST and the same line in PARAM_RESPONSE;
    3. on the PARAM_RESPONSE signal, `BA_ "GenSigStartValue" SG_ 41 value_<name> <raw>;`
       (the default, raw) and `BA_ "ParamAccess" SG_ 41 value_<name> <0 ANY|1 IDLE|2
       READ_ONLY|3 STOPPED>;` (when a write is allowed: STOPPED = IDLE, FAULT or ESTOP).

The firmware gets PARAM_<NAME> (its index), PARAM_<NAME>_DEFAULT_RAW / _MIN_RAW /
_MAX_RAW, PARAM_<NAME>_SCALE_NUM / _DEN (the DBC factor as a fraction, so firmware code
converts raw values to its own units from the DBC, see params.h) and a table row; the
host (`ddrive param list`), the fake robot and the tests read the same signal through
cantools. No name or unit string is emitted: they stay in the DBC, not in flash. Adding
a parameter changes the NVM layout (nvm.h: NVM_FORMAT_VERSION and the slot size).

The frame codec is cantools' C generator with --no-floating-point-numbers, run on a view
of the DBC in which the parameter messages' multiplexed value_* signals are one raw int32
`value` signal: the generator checks that every value_* signal has that one layout
(32|32@1-), so the multiplexer selects no different bits and the firmware's mux get/set
is the generated ddrive_param_value_{get,set}(). The golden-frame test
(tests/unit/firmware/test_codec.c, proto/gen_golden.py) ties those bytes to the real DBC.
The `*_is_in_phys_range(double)` helpers cantools still emits are dropped: the firmware
has no floating point, not even in dead code.

For every message a Robot or Sim node sends whose signals fit 32 bits,
ddrive_can_sat.h has `ddrive_can_<msg>_pack_saturated(dst, <one int32/uint32 per signal>)`:
each raw value saturates to its signal's width (it never wraps) and the codec packs it, so
the firmware's encoders (firmware/src/proto.c) restate no signal width.

Each command's rules are message attributes of the DBC (BA_DEF_ BO_), read by read_rules():
CmdStates (the HEARTBEAT state names it is accepted in, or ANY), CmdE2E (NONE, COUNTER_CRC:
e2e_counter and e2e_crc signals, COUNTER: e2e_counter only), CmdFeedsWatchdog, CmdSafe ("" never,
ALL, or <signal>=<VALUE> for a byte-0 selector: obeyed whenever well-formed, never refused for
freshness) and CmdRepeatFresh (with e2e_mode CHECK a repeated counter counts as fresh). Every
message the Host sends to the Robot must declare CmdStates. OUTDIR/ddrive_rules.{c,h} is the
firmware's dispatch table (indexed by msg, the id's low five bits); ALIVE_COUNTERS must carry one
e2e_<message> signal per protected message, in message order (the E2E slots). The host reads
the same attributes (host/src/ddrive/rules.py), and

    gen_codec.py --rules-table DBC

prints docs/protocol.md's table of command rules (tests/tools/test_command_rules.py checks it).

For the simulator only (never flash, so floating point is allowed there),
OUTDIR/ddrive_json.{c,h} is the DBC as a table for the MCAP writer (sim/mcaplog.c,
docs/foxglove.md): every message's signals (bit position, width, sign, scale, offset,
multiplexer values, value tables), its direction on the raw channel and its JSON schema,
both taken from host/src/ddrive/mcap_log.py (direction(), message_schema(), RAW_SCHEMA), so
`ddrive-sim --log FILE.mcap` and `ddrive record FILE.mcap` describe a message the same way.

The generator refuses to run with another cantools than the one pinned in
host/pyproject.toml (the single pin: this code goes into flash).
"""
from __future__ import annotations

import copy
import json
import re
import sys
from dataclasses import astuple, dataclass
from fractions import Fraction
from pathlib import Path

import cantools
from cantools.database.can import Database, Message, Signal
from cantools.database.can.c_source import generate

NAME = "ddrive_can"
SAT = "ddrive_can_sat"
JSON = "ddrive_json"        # the simulator's DBC table for its MCAP writer
SENDERS = ("Robot", "Sim")   # the nodes whose messages get a saturating packer
PARAMS = "ddrive_params"
PARAM_MESSAGES = ("PARAM_REQUEST", "PARAM_RESPONSE")
DECLARES = "PARAM_RESPONSE"  # the message whose value_* signals carry default and access
MUX = "index"
UNKNOWN = "value_unknown"    # the signal of every index that has no parameter
VALUE = "value"              # the one raw field of the collapsed codec
LAYOUT = (32, 32, "little_endian", True)  # start, length, byte order, signed: int32 raw
ACCESS_ATTR, DEFAULT_ATTR = "ParamAccess", "GenSigStartValue"
INT32 = (-(2**31), 2**31 - 1)
PYPROJECT = Path(__file__).resolve().parent.parent / "host" / "pyproject.toml"

DECL = re.compile(r"/\*\*\n(?: \*[^\n]*\n)*? \*/\nbool \w+_is_in_phys_range\(double value\);\n\n?")
DEFN = re.compile(r"bool \w+_is_in_phys_range\(double value\)\n\{\n.*?\n\}\n\n?", re.DOTALL)


class DbcError(Exception):
    """The DBC breaks a rule the firmware's parameter table needs."""


@dataclass(frozen=True)
class Param:
    index: int
    name: str
    default_raw: int
    min_raw: int
    max_raw: int
    scale: Fraction
    access: str
    choices: tuple[tuple[int, str], ...]


def pinned_cantools() -> str | None:
    """The cantools version host/pyproject.toml pins (``cantools==X``), if it pins one."""
    if not PYPROJECT.is_file():
        return None
    m = re.search(r'"cantools==([^"]+)"', PYPROJECT.read_text())
    return m.group(1) if m else None


def to_raw(value: float, sig: Signal, what: str) -> int:
    raw = (Fraction(str(value)) - Fraction(str(sig.offset))) / Fraction(str(sig.scale))
    if raw.denominator != 1 or not INT32[0] <= raw <= INT32[1]:
        raise DbcError(f"{sig.name}: {what} {value} is not an int32 number of steps of {sig.scale}")
    return int(raw)


def read_params(db: Database) -> list[Param]:
    """The parameters, by index, checked against every rule the firmware relies on."""
    msgs = {n: db.get_message_by_name(n) for n in PARAM_MESSAGES}
    tables = {n: {int(k): str(v) for k, v in (m.get_signal_by_name(MUX).choices or {}).items()}
              for n, m in msgs.items()}
    names = tables[DECLARES]
    if any(t != names for t in tables.values()):
        raise DbcError(f"the {MUX} value tables of {' and '.join(PARAM_MESSAGES)} differ")
    if sorted(names) != list(range(len(names))):
        raise DbcError(f"parameter indices must be 0..N-1 without holes, not {sorted(names)}")
    access_def = db.dbc.attribute_definitions.get(ACCESS_ATTR) if db.dbc else None
    if access_def is None or not access_def.choices:
        raise DbcError(f'the DBC lacks BA_DEF_ SG_ "{ACCESS_ATTR}" ENUM ...')
    for msg in msgs.values():
        for sig in msg.signals:
            if sig.multiplexer_ids is None:
                continue
            if (sig.start, sig.length, sig.byte_order, sig.is_signed) != LAYOUT:
                raise DbcError(f"{msg.name}.{sig.name}: every value_* signal must be 32|32@1- "
                               "(the firmware keeps each parameter as an int32 raw value)")
            if sig.name == UNKNOWN:
                want = [i for i in range(256) if i not in names]
                if sorted(sig.multiplexer_ids) != want:
                    raise DbcError(f"{msg.name}.{UNKNOWN} must cover exactly the indices "
                                   f"without a parameter ({len(names)}-255)")
            elif sig.name.removeprefix("value_") not in names.values():
                raise DbcError(f"{msg.name}.{sig.name}: no {MUX} value names it")
    params = []
    for index, name in sorted(names.items()):
        sig = msgs[DECLARES].get_signal_by_name(f"value_{name}")
        if sig.multiplexer_ids != [index]:
            raise DbcError(f"value_{name} is multiplexed on {sig.multiplexer_ids}, not [{index}]")
        for other in msgs.values():
            twin = other.get_signal_by_name(f"value_{name}")
            fields = ("start", "length", "byte_order", "is_signed", "scale", "offset",
                      "minimum", "maximum", "unit", "multiplexer_ids", "choices")
            diff = [f for f in fields if getattr(twin, f) != getattr(sig, f)]
            if diff:
                raise DbcError(f"{other.name}.value_{name} differs from {DECLARES}'s in {diff}")
        if sig.offset != 0:
            raise DbcError(f"value_{name}: offset must be 0 (physical = raw x scale)")
        if sig.minimum is None or sig.maximum is None:
            raise DbcError(f"value_{name}: needs a [min|max] range")
        if sig.raw_initial is None:
            raise DbcError(f'value_{name}: needs BA_ "{DEFAULT_ATTR}" SG_ {msgs[DECLARES].frame_id} '
                           f"value_{name} <raw default>;")
        attr = sig.dbc.attributes.get(ACCESS_ATTR) if sig.dbc else None
        if attr is None:
            raise DbcError(f'value_{name}: needs BA_ "{ACCESS_ATTR}" SG_ ... (one of '
                           f"{access_def.choices})")
        lo, hi = to_raw(sig.minimum, sig, "minimum"), to_raw(sig.maximum, sig, "maximum")
        default = int(sig.raw_initial)
        if default != sig.raw_initial or not lo <= default <= hi:
            raise DbcError(f"value_{name}: default {sig.raw_initial} is not an integer in {lo}..{hi}")
        choices = tuple(sorted((int(k), str(v)) for k, v in (sig.choices or {}).items()))
        params.append(Param(index, name, default, lo, hi, Fraction(str(sig.scale)),
                            str(access_def.choices[int(attr.value)]), choices))
    return params


RULES = "ddrive_rules"
RULE_ATTRS = ("CmdStates", "CmdE2E", "CmdFeedsWatchdog", "CmdSafe", "CmdRepeatFresh")
STATE = ("HEARTBEAT", "state")   # the value table that names the states
ALIVE_COUNTERS = "ALIVE_COUNTERS"
MSG_MASK = 0x1F
E2E_SIGNALS = {"NONE": set(), "COUNTER": {"e2e_counter"}, "COUNTER_CRC": {"e2e_counter", "e2e_crc"}}


@dataclass(frozen=True)
class Rule:
    msg: int                     # the id's low five bits
    name: str
    states: tuple[str, ...]      # HEARTBEAT state names it is accepted in
    e2e: str                     # NONE, COUNTER_CRC, COUNTER
    e2e_slot: int                # index among the protected messages (-1: none)
    feeds: bool
    safe: str                    # "", "ALL" or "<signal>=<VALUE>"
    safe_byte0: int              # the raw selector value that is safe (safe with "=")
    repeat_fresh: bool


def _attr(msg: Message, name: str, db: Database) -> object:
    """Message attribute ``name`` (its BA_DEF_DEF_ when unset); an ENUM as its choice's name."""
    assert db.dbc is not None and msg.dbc is not None
    d = db.dbc.attribute_definitions[name]
    a = msg.dbc.attributes.get(name)
    value = a.value if a is not None else d.default_value
    if d.choices and not isinstance(value, str):
        value = d.choices[int(value)]
    return value


def state_names(db: Database) -> dict[str, int]:
    """HEARTBEAT state name -> value."""
    sig = db.get_message_by_name(STATE[0]).get_signal_by_name(STATE[1])
    return {str(v): int(k) for k, v in sorted((sig.choices or {}).items())}


def read_rules(db: Database) -> list[Rule]:
    """Every command's rules, by msg, checked against what the firmware's table needs."""
    if db.dbc is None or any(a not in db.dbc.attribute_definitions for a in RULE_ATTRS):
        raise DbcError(f"the DBC lacks a BA_DEF_ BO_ of {', '.join(RULE_ATTRS)}")
    states = state_names(db)
    rules: dict[int, Rule] = {}
    slot = 0
    for msg in sorted(db.messages, key=lambda m: m.frame_id):
        st = str(_attr(msg, "CmdStates", db)).split()
        to_robot = "Host" in msg.senders and all("Robot" in s.receivers for s in msg.signals)
        if not st:
            if to_robot:
                raise DbcError(f'{msg.name}: a Host->Robot message needs BA_ "CmdStates" BO_')
            continue
        names = tuple(states) if st == ["ANY"] else tuple(st)
        bad = [n for n in names if n not in states]
        if bad:
            raise DbcError(f"{msg.name}: CmdStates names no state {bad} (HEARTBEAT state: {list(states)})")
        e2e = str(_attr(msg, "CmdE2E", db))
        have = {sg.name for sg in msg.signals} & E2E_SIGNALS["COUNTER_CRC"]
        if have != E2E_SIGNALS[e2e]:
            raise DbcError(f"{msg.name}: CmdE2E {e2e} but E2E signals {sorted(have)}")
        safe, byte0 = str(_attr(msg, "CmdSafe", db)), 0
        if "=" in safe:
            sig_name, value = safe.split("=", 1)
            sig = msg.get_signal_by_name(sig_name)
            inv = {str(v): int(k) for k, v in (sig.choices or {}).items()}
            if (sig.start, sig.length) != (0, 8) or value not in inv:
                raise DbcError(f"{msg.name}: CmdSafe {safe}: needs a byte-0 signal and one of its values")
            byte0 = inv[value]
        elif safe not in ("", "ALL"):
            raise DbcError(f'{msg.name}: CmdSafe must be "", "ALL" or <signal>=<VALUE>, not {safe!r}')
        m = msg.frame_id & MSG_MASK
        rule = Rule(m, msg.name, names, e2e, slot if e2e != "NONE" else -1,
                    _attr(msg, "CmdFeedsWatchdog", db) == "YES", safe, byte0,
                    _attr(msg, "CmdRepeatFresh", db) == "YES")
        if e2e != "NONE":
            slot += 1
        if m in rules:
            first = rules[m]
            if astuple(first)[2:] != astuple(rule)[2:]:
                raise DbcError(f"{msg.name}: msg {m} has other rules than {first.name}")
            rules[m] = Rule(m, rule.name, *astuple(first)[2:])  # ESTOP (and its broadcast)
            continue
        rules[m] = rule
    status = db.get_message_by_name(ALIVE_COUNTERS)
    protected = [r for r in sorted(rules.values(), key=lambda r: r.e2e_slot) if r.e2e != "NONE"]
    if [s.name for s in status.signals] != [f"e2e_{r.name.lower()}" for r in protected]:
        raise DbcError(f"{ALIVE_COUNTERS} must carry e2e_<message> for "
                       f"{[r.name for r in protected]}, in that order")
    return sorted(rules.values(), key=lambda r: r.msg)


def rules_table(rules: list[Rule], db: Database) -> str:
    """docs/protocol.md's table of command rules (markdown)."""
    states = list(state_names(db))
    out = ["| msg | message | accepted in | E2E | feeds watchdog | safe-direction | repeat fresh |",
           "|---|---|---|---|---|---|---|"]
    for r in rules:
        st = "any" if list(r.states) == states else ", ".join(f"`{n}`" for n in r.states)
        safe = {"": "no", "ALL": "always"}.get(r.safe, f"`{r.safe.replace('=', ' ')}`")
        out.append(f"| 0x{r.msg:02X} | `{r.name}` | {st} | {r.e2e.lower().replace('_', ' + ')} | "
                   f"{'yes' if r.feeds else 'no'} | {safe} | {'yes' if r.repeat_fresh else 'no'} |")
    return "\n".join(out) + "\n"


def rules_files(rules: list[Rule], db: Database, dbc: Path) -> dict[str, str]:
    """ddrive_rules.{h,c}: the firmware's table of command rules, by msg."""
    states = state_names(db)
    n = max(r.msg for r in rules) + 1
    slots = sum(r.e2e != "NONE" for r in rules)
    if slots > 4:
        raise DbcError(f"{slots} protected messages: the table's e2e_slot has 2 bits")
    head = [
        f"/* {RULES}.h - generated by proto/gen_codec.py from {dbc.name}: each command's rules",
        " * (the DBC's Cmd* message attributes). Do not edit, do not commit. */",
        "#ifndef DDRIVE_RULES_GEN_H",
        "#define DDRIVE_RULES_GEN_H",
        "",
        "#include <stdint.h>",
        "",
        f"#define DDRIVE_CMD_MSG_COUNT {n}u /* rows: msg 0 .. {n - 1} */",
        f"#define DDRIVE_E2E_SLOTS {slots}u  /* protected messages, each its own counter */",
        "",
        "#define DDRIVE_CMD_E2E_NONE 0u",
        "#define DDRIVE_CMD_E2E_COUNTER_CRC 1u",
        "#define DDRIVE_CMD_E2E_COUNTER 2u",
        "#define DDRIVE_CMD_SAFE_NEVER 0u",
        "#define DDRIVE_CMD_SAFE_ALWAYS 1u",
        "#define DDRIVE_CMD_SAFE_BYTE0 2u /* when data[0] == safe_byte0 */",
        "",
        "/* Three bytes a row (a 16 KiB part's flash). */",
        "typedef struct {",
        "    uint8_t states;             /* bit s: accepted in HEARTBEAT state s; 0: not a command */",
        "    uint8_t e2e : 2;            /* DDRIVE_CMD_E2E_* */",
        "    uint8_t e2e_slot : 2;       /* its counter, 0 .. DDRIVE_E2E_SLOTS - 1 (e2e != NONE) */",
        "    uint8_t feeds_watchdog : 1; /* 1: an obeyed fresh frame feeds the watchdog */",
        "    uint8_t safe : 2;           /* DDRIVE_CMD_SAFE_*: obeyed when well-formed, never refused for freshness */",
        "    uint8_t repeat_fresh : 1;   /* 1: with e2e_mode CHECK a repeated counter counts as fresh */",
        "    uint8_t safe_byte0;         /* the selector value that is safe (SAFE_BYTE0) */",
        "} ddrive_cmd_rule_t;",
        "",
        "/* By msg (the id's low five bits). */",
        "extern const ddrive_cmd_rule_t ddrive_cmd_rules[DDRIVE_CMD_MSG_COUNT];",
        "",
        *[f"#define DDRIVE_E2E_SLOT_{r.name} {r.e2e_slot}u" for r in rules if r.e2e != "NONE"],
        "",
        "#endif /* DDRIVE_RULES_GEN_H */",
        "",
    ]
    by = {r.msg: r for r in rules}
    rows = []
    for m in range(n):
        r = by.get(m)
        if r is None:
            rows.append("    {0, 0, 0, 0, 0, 0, 0},")
            continue
        bits = sum(1 << states[s] for s in r.states)
        safe = "DDRIVE_CMD_SAFE_" + {"": "NEVER", "ALL": "ALWAYS"}.get(r.safe, "BYTE0")
        rows.append(f"    {{0x{bits:02X}u, DDRIVE_CMD_E2E_{r.e2e}, {max(r.e2e_slot, 0)}u, "
                    f"{int(r.feeds)}u, {safe}, {int(r.repeat_fresh)}u, {r.safe_byte0}u}}, /* {r.name} */")
    src = "\n".join([
        f"/* {RULES}.c - generated by proto/gen_codec.py from {dbc.name}. Do not edit. */",
        f'#include "{RULES}.h"',
        "",
        "const ddrive_cmd_rule_t ddrive_cmd_rules[DDRIVE_CMD_MSG_COUNT] = {",
        *rows,
        "};",
        "",
    ])
    return {f"{RULES}.h": "\n".join(head), f"{RULES}.c": src}


def collapsed(db: Database) -> Database:
    """A copy of ``db`` whose parameter messages carry one raw int32 ``value`` signal in
    place of the multiplexed value_* group (read_params checked they share that layout)."""
    view = copy.deepcopy(db)
    for name in PARAM_MESSAGES:
        msg: Message = view.get_message_by_name(name)
        kept = [s for s in msg.signals if s.multiplexer_ids is None]
        for s in kept:
            s.is_multiplexer = False
        start, length, order, signed = LAYOUT
        kept.append(Signal(VALUE, start, length, order, signed,
                           minimum=INT32[0], maximum=INT32[1], receivers=list(kept[0].receivers)))
        msg.signals[:] = kept
        msg.refresh()
    view.refresh()
    return view


def c_int(v: int) -> str:
    return "INT32_MIN" if v == INT32[0] else f"{v}"


def params_header(params: list[Param], access: list[str], dbc: Path) -> str:
    n = len(params)
    out = [
        (f"/* {PARAMS}.h - generated by proto/gen_codec.py from {dbc.name} with cantools "
        f"{cantools.__version__}. Do not edit, do not commit. */"),
        "#ifndef DDRIVE_PARAMS_GEN_H",
        "#define DDRIVE_PARAMS_GEN_H",
        "",
        "#include <stdint.h>",
        "",
        "/* Parameter indices (PARAM_REQUEST/PARAM_RESPONSE `index`). */",
        "typedef enum {",
        *[f"    PARAM_{p.name.upper()} = {p.index}," for p in params],
        f"    PARAM_COUNT = {n}",
        "} param_index_t;",
        "",
        f"/* When a write is allowed (the DBC's {ACCESS_ATTR} attribute). */",
        "typedef enum {",
        *[f"    PARAM_ACCESS_{a.upper()} = {i}," for i, a in enumerate(access)],
        "} param_access_t;",
        "",
        "/* Per parameter: default, range (raw) and scale, physical = raw x SCALE_NUM / SCALE_DEN",
        " * in the DBC signal's unit. */",
    ]
    for p in params:
        u = f"PARAM_{p.name.upper()}"
        out += [f"#define {u}_DEFAULT_RAW {c_int(p.default_raw)}",
                f"#define {u}_MIN_RAW {c_int(p.min_raw)}",
                f"#define {u}_MAX_RAW {c_int(p.max_raw)}",
                f"#define {u}_SCALE_NUM {p.scale.numerator}",
                f"#define {u}_SCALE_DEN {p.scale.denominator}",
                f"#define {u}_ACCESS PARAM_ACCESS_{p.access.upper()}"]
        out += [f"#define {u}_{label.upper()} {number} /* value table */"
                for number, label in p.choices]
    out += [
        "",
        "/* One parameter's row of the table. */",
        "typedef struct {",
        "    int32_t default_raw; /* value after LOAD_DEFAULTS, or with no valid store */",
        "    int32_t min_raw;     /* smallest writable / storable raw value */",
        "    int32_t max_raw;     /* largest writable / storable raw value */",
        "} param_desc_t;",
        "",
        "/* The table, indexed by param_index_t; each one's param_access_t in a byte array of",
        " * its own (12 bytes a row instead of a padded 16: flash on a 16 KiB part). */",
        "extern const param_desc_t ddrive_params_table[PARAM_COUNT];",
        "extern const uint8_t ddrive_params_access[PARAM_COUNT];",
        "",
        "/* The multiplexer get/set of PARAM_REQUEST/PARAM_RESPONSE: every value_<name> signal",
        " * is the same int32 at bytes 4..7 (checked by the generator), so the codec's `value`",
        " * field is the raw value of index; an index without a parameter (value_unknown)",
        " * carries 0 both ways. */",
        "static inline int32_t ddrive_param_value_get(uint32_t index, int32_t value)",
        "{",
        "    return index < (uint32_t)PARAM_COUNT ? value : 0;",
        "}",
        "static inline int32_t ddrive_param_value_set(uint32_t index, int32_t value)",
        "{",
        "    return index < (uint32_t)PARAM_COUNT ? value : 0;",
        "}",
        "",
        "#endif /* DDRIVE_PARAMS_GEN_H */",
        "",
    ]
    return "\n".join(out)


def params_source(params: list[Param], dbc: Path) -> str:
    rows = [f"    {{PARAM_{p.name.upper()}_DEFAULT_RAW, PARAM_{p.name.upper()}_MIN_RAW, "
            f"PARAM_{p.name.upper()}_MAX_RAW}},"
            for p in params]
    access = [f"    (uint8_t)PARAM_{p.name.upper()}_ACCESS," for p in params]
    return "\n".join([
        f"/* {PARAMS}.c - generated by proto/gen_codec.py from {dbc.name}. Do not edit. */",
        f'#include "{PARAMS}.h"',
        "",
        "const param_desc_t ddrive_params_table[PARAM_COUNT] = {",
        *rows,
        "};",
        "",
        "const uint8_t ddrive_params_access[PARAM_COUNT] = {",
        *access,
        "};",
        "",
    ])


def c_type(bits: int, signed: bool) -> str:
    """The type cantools gives a signal of this width in its message struct."""
    width = next(w for w in (8, 16, 32, 64) if bits <= w)
    return f"{'' if signed else 'u'}int{width}_t"


def saturated(sig: Signal) -> str:
    """C expression: the int32/uint32 argument named like ``sig``, clamped to its width."""
    if sig.length == 32:
        return sig.name
    helper = "ddrive_can_sat_signed" if sig.is_signed else "ddrive_can_sat_unsigned"
    return f"({c_type(sig.length, sig.is_signed)}){helper}({sig.name}, {sig.length}u)"


def sat_header(view: Database, dbc: Path) -> str:
    """ddrive_can_sat.h: one saturating packer per message a SENDERS node sends."""
    out = [
        (f"/* {SAT}.h - generated by proto/gen_codec.py from {dbc.name}. Do not edit, "
         "do not commit. */"),
        "#ifndef DDRIVE_CAN_SAT_H",
        "#define DDRIVE_CAN_SAT_H",
        "",
        "#include <stdint.h>",
        "",
        f'#include "{NAME}.h"',
        "",
        "/* v clamped to a signed signal of `bits` bits (2..31). */",
        "static inline int32_t ddrive_can_sat_signed(int32_t v, uint32_t bits)",
        "{",
        "    const int32_t max = (int32_t)((1u << (bits - 1u)) - 1u);",
        "    return v > max ? max : v < -max - 1 ? -max - 1 : v;",
        "}",
        "",
        "/* v clamped to an unsigned signal of `bits` bits (1..31). */",
        "static inline uint32_t ddrive_can_sat_unsigned(uint32_t v, uint32_t bits)",
        "{",
        "    const uint32_t max = (1u << bits) - 1u;",
        "    return v > max ? max : v;",
        "}",
    ]
    for msg in view.messages:
        if not set(msg.senders) & set(SENDERS) or any(s.length > 32 for s in msg.signals):
            continue
        name = f"{NAME}_{msg.name.lower()}"
        args = ", ".join(f"{'int32_t' if s.is_signed else 'uint32_t'} {s.name}"
                         for s in msg.signals)
        out += [
            "",
            f"/* {msg.name}: pack one raw value per signal into dst ({msg.length} bytes, the DBC's",
            " * order); a value beyond its signal's width saturates to the nearest one it carries. */",
            f"static inline void {name}_pack_saturated(uint8_t *dst, {args})",
            "{",
            f"    struct {name}_t m;",
            *[f"    m.{s.name} = {saturated(s)};" for s in msg.signals],
            f"    (void){name}_pack(dst, &m, {NAME.upper()}_{msg.name}_LENGTH);",
            "}",
        ]
    out += ["", "#endif /* DDRIVE_CAN_SAT_H */", ""]
    return "\n".join(out)


def c_str(text: str) -> str:
    """A C string literal of ``text``."""
    return json.dumps(text)  # JSON's escapes of ASCII text are C's


def json_files(db: Database, dbc: Path) -> dict[str, str]:
    """ddrive_json.{c,h}: the DBC as a table for the simulator's MCAP writer."""
    from ddrive.dbc import NODE_SHIFT, Protocol, frame_id_for
    from ddrive import mcap_log
    from ddrive.mcap_log import RAW_SCHEMA, direction, message_schema

    protocol = Protocol(db, dbc)
    head = [
        f"/* {JSON}.h - generated by proto/gen_codec.py from {dbc.name}. Do not edit, do not commit. */",
        "#ifndef DDRIVE_JSON_GEN_H",
        "#define DDRIVE_JSON_GEN_H",
        "",
        "#include <stdbool.h>",
        "#include <stdint.h>",
        "",
        "typedef struct {",
        "    int64_t value;",
        "    const char *name;",
        "} ddrive_json_choice_t;",
        "",
        "/* One signal: little-endian (the DBC has no other), `start` its lowest bit. */",
        "typedef struct {",
        "    const char *name;",
        "    uint8_t start, length;",
        "    bool is_signed;",
        "    bool is_int;                 /* scale and offset integers: an integer in JSON */",
        "    bool is_multiplexer;",
        "    double scale, offset;",
        "    const uint16_t *mux_ids;     /* the multiplexer values selecting it; NULL: always */",
        "    uint16_t mux_count;",
        "    const ddrive_json_choice_t *choices; /* its value table, by value */",
        "    uint16_t choice_count;",
        "} ddrive_json_signal_t;",
        "",
        "typedef struct {",
        "    const char *name;",
        "    uint16_t frame_id;           /* the DBC's (node 1, or the broadcast id) */",
        "    bool broadcast;              /* node 0: the id as it is */",
        "    uint8_t length;",
        "    bool rx;                     /* direction on the raw channel: rx (else tx) */",
        "    const ddrive_json_signal_t *signals;",
        "    uint16_t signal_count;",
        "    const char *schema;          /* JSON schema of the decoded message */",
        "} ddrive_json_message_t;",
        "",
        f"#define DDRIVE_JSON_NODE_SHIFT {NODE_SHIFT}u",
        f"#define DDRIVE_JSON_MESSAGE_COUNT {len(db.messages)}u",
        "extern const ddrive_json_message_t ddrive_json_messages[DDRIVE_JSON_MESSAGE_COUNT];",
        "/* mcap_log.py's period of the world->odom transform */",
        f"#define DDRIVE_JSON_SCENE_PERIOD_NS {mcap_log.SCENE_PERIOD_NS}u",
        "/* the raw channel's JSON schema (ddrive.CanFrame) */",
        "extern const char ddrive_json_raw_schema[];",
        "",
        "#endif /* DDRIVE_JSON_GEN_H */",
        "",
    ]
    src = [f"/* {JSON}.c - generated by proto/gen_codec.py from {dbc.name}. Do not edit, do not commit. */",
           f'#include "{JSON}.h"', "", "#include <stddef.h>", ""]
    rows = []
    for mi, msg in enumerate(db.messages):
        sigs = []
        for si, sig in enumerate(msg.signals):
            mux, choices = "NULL, 0", "NULL, 0"
            if sig.multiplexer_ids is not None:
                ids = ", ".join(str(i) for i in sig.multiplexer_ids)
                src.append(f"static const uint16_t mux_{mi}_{si}[] = {{ {ids} }};")
                mux = f"mux_{mi}_{si}, {len(sig.multiplexer_ids)}"
            if sig.choices:
                items = ", ".join(f"{{ {int(k)}, {c_str(str(v))} }}"
                                  for k, v in sorted(sig.choices.items()))
                src.append(f"static const ddrive_json_choice_t choices_{mi}_{si}[] = {{ {items} }};")
                choices = f"choices_{mi}_{si}, {len(sig.choices)}"
            if sig.byte_order != "little_endian" or sig.is_float:
                raise DbcError(f"{msg.name}.{sig.name}: the simulator's MCAP writer decodes "
                               "little-endian integer signals only")
            is_int = sig.scale == int(sig.scale) and sig.offset == int(sig.offset)
            sigs.append(f"    {{ {c_str(sig.name)}, {sig.start}, {sig.length}, "
                        f"{str(sig.is_signed).lower()}, {str(is_int).lower()}, "
                        f"{str(sig.is_multiplexer).lower()}, {float(sig.scale)!r}, "
                        f"{float(sig.offset)!r}, {mux}, {choices} }},")
        if sigs:  # C has no empty arrays
            src += [f"static const ddrive_json_signal_t signals_{mi}[] = {{", *sigs, "};"]
        broadcast = msg.frame_id >> NODE_SHIFT == 0
        arb = msg.frame_id if broadcast else frame_id_for(msg.frame_id, 1)
        rx = direction(protocol, arb) == "rx"
        schema = json.dumps(message_schema(msg), separators=(",", ":"))
        rows.append(f"    {{ {c_str(msg.name)}, 0x{msg.frame_id:03X}u, {str(broadcast).lower()}, "
                    f"{msg.length}, {str(rx).lower()}, {f'signals_{mi}' if sigs else 'NULL'}, {len(sigs)}, "
                    f"{c_str(schema)} }},")
    src += ["", "const ddrive_json_message_t ddrive_json_messages[DDRIVE_JSON_MESSAGE_COUNT] = {",
            *rows, "};", "",
            f"const char ddrive_json_raw_schema[] = {c_str(json.dumps(RAW_SCHEMA, separators=(',', ':')))};",
            ""]
    return {f"{JSON}.h": "\n".join(head), f"{JSON}.c": "\n".join(src)}


def main() -> int:
    if len(sys.argv) == 3 and sys.argv[1] == "--rules-table":
        db = cantools.database.load_file(sys.argv[2], strict=True)
        assert isinstance(db, Database)
        try:
            sys.stdout.write(rules_table(read_rules(db), db))
        except DbcError as exc:
            print(f"gen_codec: {sys.argv[2]}: {exc}", file=sys.stderr)
            return 1
        return 0
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    dbc, out = Path(sys.argv[1]), Path(sys.argv[2])
    pin = pinned_cantools()
    if pin is not None and pin != cantools.__version__:
        print(f"gen_codec: cantools {cantools.__version__} installed, host/pyproject.toml pins "
              f"{pin}: run tools/bootstrap", file=sys.stderr)
        return 1
    db = cantools.database.load_file(str(dbc), strict=True)
    assert isinstance(db, Database)
    try:
        params = read_params(db)
        rules = read_rules(db)
    except DbcError as exc:
        print(f"gen_codec: {dbc}: {exc}", file=sys.stderr)
        return 1
    assert db.dbc is not None
    access = [str(c) for c in db.dbc.attribute_definitions[ACCESS_ATTR].choices]

    view = collapsed(db)
    header, source, _, _ = generate(view, NAME, f"{NAME}.h", f"{NAME}.c",
                                    f"{NAME}_fuzzer.c", floating_point_numbers=False)
    files = {f"{NAME}.h": DECL.sub("", header), f"{NAME}.c": DEFN.sub("", source),
             f"{SAT}.h": sat_header(view, dbc),
             f"{PARAMS}.h": params_header(params, access, dbc),
             f"{PARAMS}.c": params_source(params, dbc), **rules_files(rules, db, dbc)}
    out.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        if re.search(r"\b(double|float)\b", text):
            print(f"gen_codec: floating point left in {name}", file=sys.stderr)
            return 1
    try:
        files.update(json_files(db, dbc))  # the simulator's: floating point allowed, not checked
    except DbcError as exc:
        print(f"gen_codec: {dbc}: {exc}", file=sys.stderr)
        return 1
    for name, text in files.items():
        tmp = out / f"{name}.tmp"
        tmp.write_text(text)
        tmp.replace(out / name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
