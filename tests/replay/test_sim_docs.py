"""docs/simulator.md against the simulator itself (issue 23): every option of
`ddrive-sim --help` in §2, every fault kind in §6, every --log column in §3, and the exit
status §7 gives for a file that cannot be opened is the one the simulator returns."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from conftest import BUILD, ROOT

SIM = BUILD / "ddrive-sim"
DOC = (ROOT / "docs" / "simulator.md").read_text()


def section(n: int) -> str:
    m = re.search(rf"^## {n} .*?(?=^## {n + 1} |\Z)", DOC, re.MULTILINE | re.DOTALL)
    assert m, f"docs/simulator.md has no §{n}"
    return m.group(0)


def help_text() -> str:
    return subprocess.run([SIM, "--help"], capture_output=True, text=True, check=True, timeout=30).stdout


def test_every_option_of_help_is_in_section_2() -> None:
    options = set(re.findall(r"(?<![\w-])--[a-z][a-z-]+", help_text()))
    assert len(options) > 15
    missing = sorted(o for o in options if f"`{o}" not in section(2) and f"[{o}" not in section(2))
    assert not missing, f"docs/simulator.md §2 lacks {missing}"


def test_every_fault_kind_of_help_is_in_section_6() -> None:
    kinds = re.findall(r"^ {6}([a-z][a-z-]+(?:\|[a-z]+)?)(?::[A-Z]+)?\s", help_text(), re.MULTILINE)
    assert len(kinds) >= 7
    table = section(6)
    missing = [k for k in kinds if f"`{k.replace('|', chr(92) + '|')}" not in table]
    assert not missing, f"docs/simulator.md §6 lacks {missing}"


def test_every_log_column_is_in_section_3(tmp_path: Path) -> None:
    log, out = tmp_path / "in.log", tmp_path / "run.csv"
    log.write_text("(0.000000) vcan0 000#\n")
    subprocess.run([SIM, "--replay", log, "--speed", "0", "--duration", "0.01", "--log", out],
                   check=True, timeout=60)
    columns = out.read_text().splitlines()[0].split(",")
    text = section(3).replace("\n  ", "")
    missing = [c for c in columns if not re.search(rf"[`,]{c}[`,]", text)]
    assert not missing, f"docs/simulator.md §3 lacks {missing}"


@pytest.mark.parametrize("argv", [
    ["--open-loop", "/nonexistent/v.csv", "--out", "/nonexistent/s.csv"],
    ["--replay", "/nonexistent/x.log", "--speed", "0"],
    ["--robot", "/nonexistent/r.ini", "--print-factory"],
], ids=["open-loop", "replay", "robot"])
def test_a_file_that_cannot_be_opened_exits_as_section_7_says(argv: list[str]) -> None:
    rc = subprocess.run([SIM, *argv], capture_output=True, text=True, timeout=60).returncode
    row = re.search(rf"^\| {rc} \|(.*)$", section(7), re.MULTILINE)
    assert row, f"§7 has no row for exit status {rc}"
    assert f"`{argv[0]}`" in row.group(1) or f"/`{argv[0]}`" in row.group(1), \
        f"{argv[0]}: exit {rc}, and §7's row {rc} does not list it"
