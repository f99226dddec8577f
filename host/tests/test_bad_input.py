"""The bad-input table (issue 23): every numeric option and argument of every command, and
every field of the files the CLI reads, given NaN, +-inf, a negative or huge number, a
wrong unit, an empty or binary value, a directory. Each gets one line and exit 2, and
nothing reaches the bus (the fake robot received no frame)."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

import pytest

from ddrive.cli import build_parser, main
from ddrive.commands._args import Number
from fakebot import ACTIVE, FakeRobot

ROBOTS = Path(__file__).resolve().parents[2] / "robots"

#: Valid positionals of each command (files are made in the test's directory).
POSITIONALS: dict[str, list[str]] = {
    "drive": ["0.1", "0"],
    "wheels": ["1", "1"],
    "goto": ["0.3", "0", "90"],
    "square": ["0.3"],
    "umbmark": ["0.3"],
    "path": ["{dir}/ok.csv"],
    "configure": [str(ROBOTS / "default.ini")],
    "record": ["{dir}/out.log"],
    "plot": ["{dir}/in.log"],
    "param get": ["speed_kp"],
    "param set": ["speed_kp", "1"],
}
REQUIRED = {"drive": ["-d", "0.1"], "wheels": ["-d", "0.1"], "plot": ["-o", "{dir}/x.png"]}
BAD_NUMBERS = ["nan", "inf", "-inf", "1e300", "-1e300", "", "1 m", "90deg", "\x01\x02", "0x"]


def _commands() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    todo: list[tuple[str, argparse.ArgumentParser]] = [("", build_parser())]
    while todo:
        name, parser = todo.pop()
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs and name:
            yield name, parser
        for action in subs:
            todo.extend((f"{name} {n}".strip(), p) for n, p in action.choices.items())


def _cases() -> Iterator[tuple[str, str, str]]:
    for name, parser in sorted(_commands()):
        positionals = [a for a in parser._actions if not a.option_strings]
        for action in parser._actions:
            kind = action.type
            if not isinstance(kind, Number):
                continue
            where = action.option_strings[0] if action.option_strings else positionals.index(action)
            lo, hi = kind.lo, kind.hi
            values = [*BAD_NUMBERS]
            if lo is not None:
                values.append(str(lo - 1))
            if hi is not None:
                values.append(str(hi * 10 + 1))
            if kind.whole:
                values.append("1.5")
            for value in values:
                yield name, str(where), value


def _argv(name: str, where: str, value: str, folder: Path) -> list[str]:
    pos = [p.format(dir=folder) for p in POSITIONALS.get(name, [])]
    opts = [o.format(dir=folder) for o in REQUIRED.get(name, [])]
    if where.isdigit():
        k = int(where)
        pos = [*pos[:k], value, *pos[k + 1 :]] if k < len(pos) else [*pos, value]
    else:
        opts += [where, value]
    return [*name.split(), *pos, *opts]


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    (tmp_path / "ok.csv").write_text("0.1,0\n")
    (tmp_path / "in.log").write_text("(1.0) vcan0 021#0100000000\n")
    return tmp_path


CASES = list(_cases())


def test_the_table_covers_every_numeric_argument() -> None:
    covered = {(name, where) for name, where, _ in CASES}
    assert len(covered) >= 25
    for name in ("drive", "wheels", "goto", "square", "umbmark", "monitor", "record", "status"):
        assert any(c[0] == name for c in covered), name


@pytest.mark.parametrize(("name", "where", "value"), CASES)
def test_a_bad_number_is_one_line_exit_2_and_nothing_sent(
    fake: FakeRobot,
    channel: str,
    folder: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    where: str,
    value: str,
) -> None:
    fake.state = ACTIVE
    argv = ["-i", "virtual", "-c", channel, *_argv(name, where, value, folder)]
    assert main(argv) == 2, argv
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err, err
    assert fake.received == []


#: Files as arguments: missing, a directory, empty, binary, not UTF-8.
FILE_ARGS = {"path": "x.csv", "configure": "x.ini", "plot": "x.log"}


@pytest.mark.parametrize("name", list(FILE_ARGS))
@pytest.mark.parametrize("kind", ["missing", "directory", "binary", "not-utf8"])
def test_a_bad_input_file_is_one_line_exit_2_and_nothing_sent(
    fake: FakeRobot,
    channel: str,
    folder: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    kind: str,
) -> None:
    path = folder / FILE_ARGS[name]
    if kind == "directory":
        path.mkdir()
    elif kind == "binary":
        path.write_bytes(b"\x7fELF\x02\x01\x01\x00" * 8)
    elif kind == "not-utf8":
        path.write_bytes(b"\xff\xfe\xfa,1\n")
    argv = [name, str(path), *[o.format(dir=folder) for o in REQUIRED.get(name, [])]]
    code = main(["-i", "virtual", "-c", channel, *argv])
    err = capsys.readouterr().err
    if name == "plot" and kind in ("binary", "not-utf8"):
        assert code == 1  # a recording that does not decode: an error of the file's content
    else:
        assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert fake.received == []


@pytest.mark.parametrize("name", ["record", "plot"])
@pytest.mark.parametrize(
    "out", ["{dir}", "{dir}/", "{dir}/nonexistent/x.png", "{dir}/x.txt", ""], ids=str
)
def test_a_bad_output_file_is_one_line_exit_2_and_nothing_created(
    fake: FakeRobot,
    channel: str,
    folder: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    out: str,
) -> None:
    """Defects 10, 11: `plot -o x.txt` printed a traceback; `-o /tmp` wrote /tmp.png and said
    `wrote /tmp`; missing directories were created without a word."""
    target = out.format(dir=folder)
    if name == "record":
        target = target.replace(".png", ".log")
        argv = ["record", target, "-d", "0.1"]
    else:
        argv = ["plot", str(folder / "in.log"), "-o", target]
    before = sorted(folder.rglob("*"))
    assert main(["-i", "virtual", "-c", channel, *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err, err
    assert sorted(folder.rglob("*")) == before
    assert fake.received == []


ROBOT_FIELDS = ["mass_kg", "com_offset_m", "wheel_separation_m"]
FIELD_CASES = [
    pytest.param(field, value)
    for field in ROBOT_FIELDS
    for value in ["nan", "inf", "-inf", "-1", "1e30", "", "4 kg"]
]


@pytest.mark.parametrize(("field", "value"), FIELD_CASES)
def test_a_bad_robot_file_field_is_one_line_exit_2_and_nothing_sent(
    fake: FakeRobot,
    channel: str,
    folder: Path,
    capsys: pytest.CaptureFixture[str],
    field: str,
    value: str,
) -> None:
    ini = folder / "r.ini"
    ini.write_text(f"[body]\n{field} = {value}\n")
    code = main(["-i", "virtual", "-c", channel, "configure", str(ini)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "error:" in err, err
    assert fake.received == []
