"""Each command's rules, as the DBC declares them (docs/protocol.md "Command rules").

The DBC's message attributes ``CmdStates``, ``CmdE2E``, ``CmdFeedsWatchdog``, ``CmdSafe`` and
``CmdRepeatFresh`` say, per host->robot message, in which states the robot accepts it, how it
is E2E-protected, whether it feeds the watchdog, whether it is safe-direction (obeyed whenever
well-formed, never refused for freshness) and whether a repeated counter counts as fresh.
``proto/gen_codec.py`` generates the firmware's dispatch table from the same attributes.
"""

from __future__ import annotations

from dataclasses import dataclass

from .dbc import Protocol

STATE_MESSAGE, STATE_SIGNAL = "HEARTBEAT", "state"


@dataclass(frozen=True)
class CommandRule:
    """One command's rules."""

    name: str
    states: tuple[str, ...]  # HEARTBEAT state names it is accepted in
    e2e: str                 # NONE, COUNTER_CRC or COUNTER
    feeds_watchdog: bool
    safe: str                # "" never, "ALL", or "<signal>=<VALUE>"
    repeat_fresh: bool


def _attribute(protocol: Protocol, message: str, name: str) -> str:
    """Attribute ``name`` of ``message`` (the DBC's default when unset), an ENUM by name."""
    db = protocol.db.dbc
    assert db is not None
    definition = db.attribute_definitions[name]
    msg = protocol.message(message)
    attr = msg.dbc.attributes.get(name) if msg.dbc else None
    value = attr.value if attr is not None else definition.default_value
    if definition.choices and not isinstance(value, str):
        value = definition.choices[int(value)]
    return str(value)


def command_rules(protocol: Protocol) -> dict[str, CommandRule]:
    """Every command's rules, by message name (the messages that declare ``CmdStates``)."""
    choices = protocol.message(STATE_MESSAGE).get_signal_by_name(STATE_SIGNAL).choices or {}
    all_states = tuple(str(v) for _, v in sorted(choices.items()))
    out: dict[str, CommandRule] = {}
    for msg in protocol.db.messages:
        states = _attribute(protocol, msg.name, "CmdStates").split()
        if not states:
            continue
        out[msg.name] = CommandRule(
            name=msg.name,
            states=all_states if states == ["ANY"] else tuple(states),
            e2e=_attribute(protocol, msg.name, "CmdE2E"),
            feeds_watchdog=_attribute(protocol, msg.name, "CmdFeedsWatchdog") == "YES",
            safe=_attribute(protocol, msg.name, "CmdSafe"),
            repeat_fresh=_attribute(protocol, msg.name, "CmdRepeatFresh") == "YES",
        )
    return out
