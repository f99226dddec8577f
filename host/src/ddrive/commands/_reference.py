"""``docs/cli.md``, the command and option reference, generated from the argparse
definitions (ranges and units from ``_args.Number``, the DBC's resolved): one fact, one
place. ``python -m ddrive.commands._reference [--write FILE]`` prints or writes it;
``host/tests/test_cli.py`` fails when the committed page is stale."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from ._args import Number, capitalized

#: The global options: documented once, at the top, not under every command.
GLOBAL = {"-i", "-c", "-n", "--lockstep", "--debug", "-h"}
HEADER = """\
# `ddrive` command reference

Generated from the CLI's argparse definitions by `python -m ddrive.commands._reference
--write docs/cli.md` (do not edit by hand; `host/tests/test_cli.py` fails when this page
is stale). Every number has a range: a value outside it, NaN, an infinity or a value that
is not a number is refused with one line and exit 2 before anything is sent. Ranges that
say "DBC" are read from `proto/ddrive.dbc`. Headings are in degrees everywhere (the CLI
and path files). Exit status: 0 done, 1 an error of the robot, the bus or a file (one
`error:` line), 2 bad input or a refusal before anything was sent, 128 + N after signal N
(SIGINT 130, SIGHUP 129, SIGTERM 143) once the robot is stopped, 141 when stdout's reader
has gone (docs/host.md §4).
"""


def _walk(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser, str]]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield (*path, name), sub, helps.get(name, "")
                yield from _walk(sub, (*path, name))


def _own(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    return [
        a
        for a in parser._actions
        if not isinstance(a, argparse._SubParsersAction)
        and not (set(a.option_strings) & GLOBAL)
    ]


def _range(action: argparse.Action) -> str:
    kind = action.type
    if isinstance(kind, Number):
        text = kind.range_text(resolve=True)
        return f"{text} (DBC)" if kind.dbc else text
    if action.choices:
        return ", ".join(map(str, action.choices))
    return ""


def _help(action: argparse.Action) -> str:
    text = (action.help or "").split("; range ")[0]
    text = text % {"default": action.default, "prog": ""} if "%(" in text else text
    return text.replace("|", "\\|")


def _name(action: argparse.Action) -> str:
    if not action.option_strings:
        return f"`{action.metavar or action.dest.upper()}`"
    flags = ", ".join(action.option_strings)
    takes = action.nargs != 0
    meta = action.metavar or action.dest.upper()
    return f"`{flags} {meta}`" if takes else f"`{flags}`"


def _usage(parser: argparse.ArgumentParser) -> str:
    fmt = argparse.HelpFormatter(parser.prog, width=96)
    fmt.add_usage(None, _own(parser), [])
    return fmt.format_help().strip().removeprefix("usage: ")


def _table(actions: Sequence[argparse.Action]) -> list[str]:
    rows = ["| argument | meaning | range | default |", "|---|---|---|---|"]
    for a in actions:
        if a.dest == "help":
            continue
        default = "" if a.default in (None, False, argparse.SUPPRESS) or a.required else a.default
        rows.append(f"| {_name(a)} | {_help(a)} | {_range(a)} | {default} |")
    return rows


def render() -> str:
    """The page."""
    from ..cli import build_parser

    parser = build_parser()
    out = [HEADER, "## Global options", "", "They may also follow the command.", ""]
    out += _table([a for a in parser._actions if set(a.option_strings) & (GLOBAL - {"-h"})])
    for path, sub, summary in _walk(parser):
        if any(isinstance(a, argparse._SubParsersAction) for a in sub._actions):
            out += ["", f"## `ddrive {' '.join(path)}`", "", f"{capitalized(summary)}."]
            continue
        out += ["", f"## `ddrive {' '.join(path)}`", "", f"{capitalized(summary)}.", ""]
        out += ["```", _usage(sub), "```", ""]
        if sub.description and sub.description != f"{capitalized(summary)}.":
            out += [" ".join(sub.description.split()), ""]
        out += _table(_own(sub))
    return "\n".join(out).rstrip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    text = render()
    if args[:1] == ["--write"] and len(args) == 2:
        Path(args[1]).write_text(text)
        return 0
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
