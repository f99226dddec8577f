"""Faults in the guest (docs/pil.md): a HardFault, a lockup, a stack overflow and a step that
never returns each end a --pil run with exit 1 and one error line naming the PC, LR and the
fault status, never a hang; a run that ends well reports the stack's high-water mark. The
faults are the PIL board's test-only triggers (--pil-trigger), not the firmware's."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from conftest import ELFS, ROOT, SIM
from corpus import BY_NAME

HEX = r"0x[0-9a-f]{8}"
# what each trigger's line must say, after "ddrive-sim: --pil ELF: guest "
EXPECT = {
    "hardfault": rf"(HardFault|UsageFault) at t=500000 us: PC {HEX} LR {HEX} xPSR {HEX} SP {HEX} CFSR {HEX} HFSR {HEX}",
    "lockup": rf"lockup \(a fault while handling a fault\) at t=500000 us: PC {HEX} LR {HEX} xPSR {HEX} SP {HEX} "
              r"\(QEMU: Lockup",
    # M0: the guard words, checked when the step returns; M4: its MPU guard, at the write
    "stack-overflow": r"stack overflow at t=500000 us: (the step overwrote the guard words below the stack .*|"
                      rf"MemManage fault while stacking \(the stack ran into its MPU guard at MMFAR {HEX}, .* "
                      rf"CFSR 0x000000[9b][0-9a-f] .*)stack (\d+) of (\d+) bytes used",
    "hang": rf"step never returned \(2\^24 SysTick ticks\) at t=500000 us: PC {HEX} LR {HEX} xPSR {HEX}",
}


@pytest.fixture(scope="module")
def replay(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return BY_NAME["drive-watchdog"].build().write(tmp_path_factory.mktemp("faults") / "drive.log")


def _run(elf: Path, replay: Path, *extra: str) -> subprocess.CompletedProcess:
    # the timeout only bounds a failure (a hang would be the defect under test)
    return subprocess.run([str(SIM), "--pil", str(elf), "--replay", str(replay), "--speed", "0", *extra],
                          capture_output=True, text=True, timeout=300, check=False)


@pytest.mark.parametrize("elf", ELFS, ids=[e.parent.name for e in ELFS])
@pytest.mark.parametrize("kind", list(EXPECT))
def test_a_guest_fault_ends_the_run_with_one_line(elf: Path, replay: Path, kind: str) -> None:
    r = _run(elf, replay, "--pil-trigger", f"{kind}@500000")
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    m = re.fullmatch(rf"ddrive-sim: --pil {re.escape(str(elf))}: guest {EXPECT[kind]}.*", lines[0])
    assert m, lines[0]
    if kind == "stack-overflow":
        assert int(m.group(2)) == int(m.group(3)) > 0  # the paint is gone to the guard
    if kind == "hardfault":
        assert " PC 0x00000000 " not in lines[0]


@pytest.mark.parametrize("elf", ELFS, ids=[e.parent.name for e in ELFS])
def test_a_good_run_reports_its_stack_high_water_mark(elf: Path, replay: Path) -> None:
    r = _run(elf, replay)
    assert r.returncode == 0, r.stderr
    m = re.search(r"stack high-water mark (\d+) of (\d+) bytes; instructions per step over (\d+) steps: "
                  r"mean (\d+), p99 (\d+), worst (\d+)", r.stderr)
    assert m, r.stderr
    used, size, steps, mean, p99, worst = map(int, m.groups())
    assert 0 < used < size
    assert steps > 1000 and 0 < mean <= p99 <= worst


def test_a_bad_trigger_is_refused(replay: Path) -> None:
    r = _run(ELFS[0], replay, "--pil-trigger", "meltdown@5")
    assert r.returncode == 2, r.stderr
    assert "--pil-trigger" in r.stderr and len(r.stderr.strip().splitlines()) == 2  # the line and the hint


@pytest.mark.parametrize("what", ["missing", "not-elf", "host-elf"])
def test_a_file_that_is_no_pil_image_is_refused(replay: Path, tmp_path: Path, what: str) -> None:
    elf = {"missing": tmp_path / "none.elf", "not-elf": replay, "host-elf": SIM}[what]
    r = _run(elf, replay, "--log", str(tmp_path / "out.csv"))
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and f"--pil {elf}" in r.stderr, r.stderr


def test_pil_options_need_pil(replay: Path) -> None:
    r = subprocess.run([str(SIM), "--replay", str(replay), "--speed", "0", "--pil-stats", "x.csv"],
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 2 and "--pil-stats: only with --pil" in r.stderr


def test_a_product_image_is_no_pil_image_and_says_so(replay: Path) -> None:
    # the 16 KiB product image links its flash at 0x08000000: QEMU's core finds no vector table
    elf = ROOT / "build" / "arm-m0p" / "ddrive-fw.elf"
    if not elf.is_file():
        subprocess.run(["make", "--no-print-directory", "build/arm-m0p/ddrive-fw.elf"], cwd=ROOT, check=True,
                       capture_output=True, timeout=600)
    r = _run(elf, replay)
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "stopped before its HELLO (not a PIL image?" in lines[0], r.stderr
