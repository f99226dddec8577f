"""Bit-identical (docs/pil.md): every scenario of the PIL corpus (tests/pil/corpus.py) gives
byte-identical --log, --tx-log, --estop-log and NVM files with `--pil` on each image and
without, as tools/pil-diff judges; and pil-diff names where two runs first differ."""
from __future__ import annotations

import importlib.machinery
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ELFS, PIL_DIFF, ROOT, SIM
from corpus import BY_NAME, SCENARIOS, Scenario


def _args(sc: Scenario, work: Path, saved_nvm: Path | None) -> list[str]:
    log = sc.build().write(work / f"{sc.name}.log")
    args = ["--replay", str(log), "--speed", "0", *sc.args]
    if sc.nvm == "fresh":
        args += ["--nvm", str(work / "fresh-store.bin")]  # absent: each run starts from an erased store
    elif sc.nvm == "saved":
        assert saved_nvm is not None
        args += ["--nvm", str(saved_nvm)]
    return args


@pytest.fixture(scope="module")
def saved_nvm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The store the host build leaves after the "save" scenario."""
    work = tmp_path_factory.mktemp("saved")
    nvm = work / "store.bin"
    r = subprocess.run([str(SIM), *_args(BY_NAME["save"], work, None)[:-2], "--nvm", str(nvm)],
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    assert nvm.read_bytes().strip(b"\xff"), "the save scenario stored nothing"
    return nvm


@pytest.mark.parametrize("sc", SCENARIOS, ids=[s.name for s in SCENARIOS])
def test_pil_runs_are_byte_identical_to_the_host_build(sc: Scenario, tmp_path: Path, saved_nvm: Path) -> None:
    for elf in ELFS:
        assert elf.is_file(), f"{elf}: run make firmware-pil"
    argv = [sys.executable, str(PIL_DIFF), *[x for e in ELFS for x in ("--elf", str(e))], "--work", str(tmp_path),
            "--", *_args(sc, tmp_path, saved_nvm)]
    r = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=900, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count(": identical (") == len(ELFS), r.stdout
    if sc.nvm:
        assert "--nvm" in r.stdout, r.stdout


def _tool():  # tools/pil-diff as a module (it has no .py suffix)
    loader = importlib.machinery.SourceFileLoader("pil_diff", str(PIL_DIFF))
    spec = importlib.util.spec_from_loader("pil_diff", loader)
    assert spec is not None
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


def test_pil_diff_names_the_first_differing_line(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.write_text("t,x\n0.001,1\n0.002,2\n0.003,3\n")
    b.write_text("t,x\n0.001,1\n0.002,5\n0.003,3\n")
    assert _tool().first_difference(a, b) == (3, "0.002,2", "0.002,5")
    b.write_text("t,x\n0.001,1\n")
    assert _tool().first_difference(a, b) == (3, "0.002,2", "(end of file)")
    assert _tool().first_difference(a, a) is None


def test_pil_diff_refuses_the_files_it_sets(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, str(PIL_DIFF), "--elf", str(ELFS[0]), "--", "--log", "x.csv"],
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 2 and "must not name" in r.stderr
