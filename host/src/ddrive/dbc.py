"""The CAN protocol, read from the one DBC: finding it, node-id mapping, encode and decode.

``proto/ddrive.dbc`` describes node 1. A frame for node ``n`` has the id
``(n << 5) | (dbc_id & 0x1F)``; the low five bits say which message it is (``msg``), so
``SIM_TRUTH`` (msg 0x1F) maps the same way. Parameters are the multiplexed ``value_<name>``
signals of ``PARAM_REQUEST``/``PARAM_RESPONSE``; their names come from the value table of
``index``, their unit, scale and range from each signal, their default from its
``GenSigStartValue`` attribute and when they are writable from its ``ParamAccess``
attribute. Indices without a parameter carry ``value_unknown``. The broadcast
``ESTOP_BROADCAST`` (id 0x000) is the one message of node 0. Nothing here repeats a number
the DBC already holds.
"""

from __future__ import annotations

import functools
import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import can
from cantools.database.can import Database, Message, Signal

from .errors import DbcError, OutOfRange, ParamError

#: Environment variable that overrides where the DBC is read from.
DBC_ENV = "DDRIVE_DBC"
DBC_NAME = "ddrive.dbc"
NODE_SHIFT = 5
MSG_MASK = 0x1F
NODE_MIN = 1
NODE_MAX = 62
BROADCAST_NODE = 0

SignalValue = float | int | str


def find_dbc() -> Path:
    """Return the path of the protocol DBC.

    In order: ``$DDRIVE_DBC`` if set; the copy a wheel build put in the package
    (``ddrive/_data/ddrive.dbc``); ``proto/ddrive.dbc`` in the nearest directory above the
    package (a source checkout or an editable install). Raises ``DbcError`` otherwise.
    """
    env = os.environ.get(DBC_ENV)
    if env:
        path = Path(env).expanduser()
        if not path.is_file():
            raise DbcError(
                f"{DBC_ENV}={env} is not a file: point it at proto/{DBC_NAME} or unset it"
            )
        return path
    here = Path(__file__).resolve().parent
    packaged = here / "_data" / DBC_NAME
    if packaged.is_file():
        return packaged
    for parent in here.parents:
        candidate = parent / "proto" / DBC_NAME
        if candidate.is_file():
            return candidate
    raise DbcError(
        f"cannot find {DBC_NAME}: set {DBC_ENV}=/path/to/proto/{DBC_NAME}, "
        "or install ddrive from the repository (pip install -e host)"
    )


def _decimals(scale: float) -> int:
    """Digits after the point that show one step of ``scale``."""
    if scale <= 0 or scale >= 1:
        return 0
    return max(0, math.ceil(-math.log10(scale) - 1e-9))


def format_number(value: float, scale: float, strip: bool = True) -> str:
    """``value`` with as many decimals as one step of ``scale`` needs.

    Trailing zeros are cut unless ``strip`` is false (fixed width, for live views).
    """
    decimals = _decimals(scale)
    if decimals == 0:
        return str(round(value))
    text = f"{value:.{decimals}f}"
    if float(text) == 0:
        text = text.lstrip("-")  # no "-0.00"
    return text.rstrip("0").rstrip(".") if strip else text


@dataclass(frozen=True)
class ParamInfo:
    """One robot parameter as the DBC describes it (physical value = raw x ``scale``)."""

    name: str
    index: int
    unit: str
    scale: float
    minimum: float | None
    maximum: float | None
    choices: Mapping[int, str]
    default: float | None = None  #: physical, from GenSigStartValue
    access: str = "ANY"  #: ParamAccess: ANY, IDLE (in IDLE only), STOPPED (IDLE/FAULT/ESTOP), READ_ONLY

    @property
    def signal(self) -> str:
        """The multiplexed signal carrying this parameter's value."""
        return f"value_{self.name}"

    def format(self, value: float) -> str:
        """The value for people: a choice name where the DBC has one, else number and unit."""
        if self.choices and round(value) in self.choices and value == round(value):
            return f"{self.choices[round(value)]} ({round(value)})"
        text = format_number(value, self.scale)
        return f"{text} {self.unit}" if self.unit else text

    def parse(self, text: str) -> float:
        """A value typed by a person: a choice name (``COAST``) or a number in ``unit``."""
        for number, label in self.choices.items():
            if text.strip().upper() == label.upper():
                return float(number)
        try:
            return float(text)
        except ValueError:
            names = ", ".join(self.choices.values())
            hint = f" or one of {names}" if names else ""
            raise OutOfRange(f"{self.name}: {text!r} is not a number{hint}") from None

    def range_text(self) -> str:
        """``min..max unit`` as the DBC states it."""
        if self.minimum is None or self.maximum is None:
            return "unbounded"
        lo = format_number(self.minimum, self.scale)
        hi = format_number(self.maximum, self.scale)
        return f"{lo}..{hi} {self.unit}".rstrip()


@dataclass(frozen=True)
class Frame:
    """One decoded frame: which node and message, its signals, and the bus timestamp (s)."""

    node: int
    name: str
    signals: dict[str, SignalValue]
    timestamp: float


E2E_COUNTER = "e2e_counter"
E2E_CRC = "e2e_crc"


def crc8_j1850(data: bytes, crc: int = 0xFF) -> int:
    """CRC-8 SAE J1850: poly 0x1D, MSB first, init 0xFF, final XOR 0xFF ("123456789": 0x4B)."""
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def e2e_crc(arbitration_id: int, payload: bytes) -> int:
    """The E2E CRC of a protected frame (docs/protocol.md): over the 11-bit id as two bytes,
    little-endian, then every payload byte but the last (the CRC's own)."""
    return crc8_j1850(bytes((arbitration_id & 0xFF, arbitration_id >> 8)) + payload[:-1])


def frame_id_for(dbc_frame_id: int, node: int) -> int:
    """The 11-bit id of a DBC message (described for node 1) sent to or by ``node``."""
    return (node << NODE_SHIFT) | (dbc_frame_id & MSG_MASK)


def split_id(arbitration_id: int) -> tuple[int, int]:
    """``(node, msg)`` of an 11-bit id."""
    return arbitration_id >> NODE_SHIFT, arbitration_id & MSG_MASK


def check_node(node: object) -> int:
    """``node`` if it is a valid robot node id (an integer 1..62), else ``OutOfRange``."""
    import operator

    if isinstance(node, bool):
        raise OutOfRange(
            f"node id {node!r} is not a node id: give an integer {NODE_MIN}..{NODE_MAX}"
        )
    try:
        value = operator.index(node)  # type: ignore[arg-type]
    except TypeError:
        raise OutOfRange(
            f"node id {node!r} is not an integer: give an integer {NODE_MIN}..{NODE_MAX}"
        ) from None
    if not NODE_MIN <= value <= NODE_MAX:
        raise OutOfRange(f"node id {value} is out of range: use {NODE_MIN}..{NODE_MAX}")
    return value


class Protocol:
    """The ddrive protocol as one loaded DBC: encode, decode and the parameter table."""

    PARAM_MESSAGE = "PARAM_RESPONSE"

    def __init__(self, db: Database, path: Path | None = None) -> None:
        self.db = db
        self.path = path
        broadcast = [m for m in db.messages if m.frame_id >> NODE_SHIFT == BROADCAST_NODE]
        self._broadcast: dict[int, Message] = {m.frame_id: m for m in broadcast}
        self._by_msg: dict[int, Message] = {
            m.frame_id & MSG_MASK: m for m in db.messages if m not in broadcast
        }
        self._params = self._read_params()

    @classmethod
    def load(cls, path: str | os.PathLike[str] | None = None) -> Protocol:
        """Load the DBC at ``path`` (default: ``find_dbc()``); loaded once per path."""
        resolved = Path(path) if path is not None else find_dbc()
        return _load_cached(str(resolved.resolve()))

    # ----------------------------------------------------------------- messages
    def message(self, name: str) -> Message:
        """The DBC message called ``name``; ``DbcError`` if the DBC has none."""
        try:
            return self.db.get_message_by_name(name)
        except KeyError:
            raise DbcError(f"{self.path or 'the DBC'} has no message {name}") from None

    def frame_id(self, name: str, node: int) -> int:
        """The id of message ``name`` for ``node`` (a broadcast message keeps its id)."""
        frame_id = self.message(name).frame_id
        if frame_id >> NODE_SHIFT == BROADCAST_NODE:
            return frame_id
        return frame_id_for(frame_id, node)

    def message_for(self, arbitration_id: int) -> tuple[int, Message] | None:
        """``(node, message)`` for a frame id, or ``None`` if no DBC message has its msg bits."""
        node, msg = split_id(arbitration_id)
        if node == BROADCAST_NODE:
            message = self._broadcast.get(arbitration_id)
            return None if message is None else (node, message)
        message = self._by_msg.get(msg)
        return None if message is None else (node, message)

    def choices(self, message: str, signal: str) -> dict[int, str]:
        """The value table of a signal as ``{number: name}`` (empty if it has none)."""
        sig = self._signal(message, signal)
        return {int(k): str(v) for k, v in (sig.choices or {}).items()}

    def bit_names(self, message: str, signal: str, value: int) -> tuple[str, ...]:
        """Names of the bits set in a bit-field signal, from its value table.

        A set bit the table does not name comes out as ``0x..``.
        """
        table = self.choices(message, signal)
        names: list[str] = []
        bit = 1
        while bit <= value:
            if value & bit:
                names.append(table.get(bit, f"0x{bit:02x}"))
            bit <<= 1
        return tuple(names)

    def encode(
        self, name: str, node: int, signals: Mapping[str, SignalValue] | None = None
    ) -> can.Message:
        """A ``can.Message`` of DBC message ``name`` for ``node``.

        Values are physical; each is checked against its signal's range first
        (``OutOfRange``). Multiplexed values outside their signal's range are left to
        the robot to judge (``PARAM_REQUEST`` carries a value the robot may refuse).
        """
        import can

        message = self.message(name)
        data_in = dict(signals or {})
        for sig in message.signals:
            if sig.name not in data_in or sig.multiplexer_ids is not None:
                continue
            value = data_in[sig.name]
            if isinstance(value, str):
                continue
            checked: object = value  # a caller's value may be anything
            if isinstance(checked, bool) or not isinstance(checked, numbers.Real):
                raise OutOfRange(f"{name}.{sig.name} = {value!r} is not a number")
            if not math.isfinite(value):
                raise OutOfRange(f"{name}.{sig.name} = {value} is not a finite number")
            lo, hi = sig.minimum, sig.maximum
            if (lo is not None and value < lo) or (hi is not None and value > hi):
                unit = f" {sig.unit}" if sig.unit else ""
                raise OutOfRange(
                    f"{name}.{sig.name} = {value:g}{unit} is out of range {lo:g}..{hi:g}{unit}"
                )
        from cantools.database.errors import EncodeError

        names = {sig.name for sig in message.signals}
        protected = E2E_CRC in names
        if E2E_COUNTER in names:  # the caller's counter (Robot), else 0
            data_in.setdefault(E2E_COUNTER, 0)
        if protected:  # filled below
            data_in[E2E_CRC] = 0
        try:
            data = message.encode(data_in, strict=False)
        except (EncodeError, KeyError, ValueError, OverflowError) as exc:
            raise OutOfRange(f"cannot encode {name} {data_in}: {exc}") from exc
        arbitration_id = frame_id_for(message.frame_id, node)
        if protected:
            data = bytes(data[:-1]) + bytes((e2e_crc(arbitration_id, bytes(data)),))
        return can.Message(
            arbitration_id=arbitration_id,
            data=data,
            is_extended_id=False,
            dlc=len(data),
        )

    def is_protected(self, name: str) -> bool:
        """True when DBC message ``name`` carries an E2E alive counter (and maybe a CRC:
        CMD_GOTO has the counter only; docs/protocol.md section 9)."""
        return any(sig.name == E2E_COUNTER for sig in self.message(name).signals)

    def decode(self, msg: can.Message, decode_choices: bool = False) -> Frame | None:
        """Decode a received frame, or ``None`` if it is not a ddrive frame.

        Raises ``cantools`` ``DecodeError`` if the frame has a ddrive id but cannot be decoded
        (wrong length, unknown multiplexer index).
        """
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return None
        found = self.message_for(msg.arbitration_id)
        if found is None:
            return None
        node, message = found
        decoded: Any = message.decode(bytes(msg.data), decode_choices=decode_choices)
        signals: dict[str, SignalValue] = {
            k: (str(v) if decode_choices and not isinstance(v, int | float) else v)
            for k, v in dict(decoded).items()
        }
        return Frame(node=node, name=message.name, signals=signals, timestamp=msg.timestamp)

    # ----------------------------------------------------------------- parameters
    @property
    def params(self) -> dict[str, ParamInfo]:
        """Every parameter by name, in index order."""
        return dict(self._params)

    def param(self, name: str) -> ParamInfo:
        """The parameter called ``name``; ``ParamError`` (``UNKNOWN_INDEX``) if none is."""
        try:
            return self._params[name]
        except KeyError:
            names = ", ".join(self._params)
            raise ParamError(
                f"unknown parameter {name!r}: use one of {names}", "UNKNOWN_INDEX", name
            ) from None

    def param_by_index(self, index: int) -> ParamInfo | None:
        """The parameter with index ``index``, if the DBC has one."""
        for info in self._params.values():
            if info.index == index:
                return info
        return None

    def _signal(self, message: str, signal: str) -> Signal:
        try:
            return self.message(message).get_signal_by_name(signal)
        except KeyError:
            raise DbcError(f"{self.path or 'the DBC'}: {message} has no signal {signal}") from None

    def _access(self, sig: Signal) -> str:
        """The signal's ``ParamAccess`` attribute by name (``ANY`` when the DBC has none)."""
        attr = sig.dbc.attributes.get("ParamAccess") if sig.dbc is not None else None
        if attr is None:
            return "ANY"
        choices = attr.definition.choices or []
        value = attr.value
        if isinstance(value, int) and 0 <= value < len(choices):
            return str(choices[value])
        return str(value)

    def _read_params(self) -> dict[str, ParamInfo]:
        if self.PARAM_MESSAGE not in {m.name for m in self.db.messages}:
            return {}
        params: dict[str, ParamInfo] = {}
        for index, name in sorted(self.choices(self.PARAM_MESSAGE, "index").items()):
            sig = self._signal(self.PARAM_MESSAGE, f"value_{name}")
            if sig.multiplexer_ids != [index]:
                raise DbcError(
                    f"{self.path or 'the DBC'}: value_{name} is multiplexed on "
                    f"{sig.multiplexer_ids}, but index names {index} {name}"
                )
            params[name] = ParamInfo(
                name=name,
                index=index,
                unit=sig.unit or "",
                scale=float(sig.scale),
                minimum=None if sig.minimum is None else float(sig.minimum),
                maximum=None if sig.maximum is None else float(sig.maximum),
                choices={int(k): str(v) for k, v in (sig.choices or {}).items()},
                default=None
                if sig.raw_initial is None
                else float(
                    Fraction(str(sig.raw_initial)) * Fraction(str(sig.scale))
                    + Fraction(str(sig.offset))
                ),
                access=self._access(sig),
            )
        return params


@functools.lru_cache(maxsize=8)
def _load_cached(path: str) -> Protocol:
    import cantools
    from cantools.database.can import Database

    try:
        db = cantools.database.load_file(path, strict=True)
    except OSError as exc:
        raise DbcError(f"cannot read {path}: {exc.strerror or exc}") from exc
    except Exception as exc:
        raise DbcError(f"cannot parse {path}: {exc}") from exc
    if not isinstance(db, Database):
        raise DbcError(f"{path} is not a CAN database")
    return Protocol(db, Path(path))
