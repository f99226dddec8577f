"""Campaign tests (docs/campaigns.md): real ddrive-sim runs, bus-free, on local processes,
a LocalCluster and real `dask scheduler` / `dask worker` processes on 127.0.0.1."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "build" / "rel" / "ddrive-sim"
VENV_BIN = Path(sys.executable).parent
DDRIVE = VENV_BIN / "ddrive"
DASK = VENV_BIN / "dask"
#: bounds only a failure: every wait below ends on the event it waits for
GENEROUS_S = 300.0


def wait_for(what: str, cond: Callable[[], bool], timeout: float = GENEROUS_S) -> None:
    """Wait for an event (a file, a row count); the timeout only bounds a failure."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def gate_sim(tmp: Path, gated_from: int = 0) -> tuple[Path, Path]:
    """A ddrive-sim wrapper: runs with id >= gated_from wait until the gate file exists
    (the run id is in the scratch folder's name, ``ddrive-run{ID}-...``). Returns (wrapper,
    gate)."""
    gate = tmp / "gate"
    w = tmp / "gated-sim"
    w.write_text(f"""#!/bin/bash
id=$(basename "$PWD" | sed -n 's/^ddrive-run\\([0-9]*\\)-.*/\\1/p')
if [ -n "$id" ] && [ "$id" -ge {gated_from} ]; then
  while [ ! -e {gate} ]; do sleep 0.05; done
fi
exec {SIM} "$@"
""")
    w.chmod(0o755)
    return w, gate


def env_with(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update(extra)
    return env


class Cluster:
    """A `dask scheduler` and `dask worker` processes from the venv, on 127.0.0.1 only."""

    def __init__(self, tmp: Path, workers: int, env: dict[str, str]) -> None:
        self.file = tmp / "scheduler.json"
        self.procs: list[subprocess.Popen[bytes]] = []
        self.log = (tmp / "cluster.log").open("wb")
        self.procs.append(subprocess.Popen(
            [DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", self.file], stdout=self.log, stderr=subprocess.STDOUT, env=env))
        wait_for("the scheduler file", self.file.exists)
        self.workers = [self._worker(env) for _ in range(workers)]
        from dask.distributed import Client

        with Client(scheduler_file=str(self.file), timeout=GENEROUS_S) as c:
            c.wait_for_workers(workers, timeout=GENEROUS_S)
            self.address = c.scheduler.address
            self.listening = [self.address, *c.scheduler_info()["workers"]]

    def _worker(self, env: dict[str, str]) -> subprocess.Popen[bytes]:
        p = subprocess.Popen(
            [DASK, "worker", "--scheduler-file", self.file, "--host", "127.0.0.1", "--nworkers", "1",
             "--nthreads", "1", "--no-nanny", "--no-dashboard"],
            stdout=self.log, stderr=subprocess.STDOUT, env=env)
        self.procs.append(p)
        return p

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.log.close()


@pytest.fixture
def cluster_factory(tmp_path: Path) -> Iterator[Callable[..., Cluster]]:
    made: list[Cluster] = []

    def make(workers: int = 2, env: dict[str, str] | None = None) -> Cluster:
        c = Cluster(tmp_path, workers, env or env_with())
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()
