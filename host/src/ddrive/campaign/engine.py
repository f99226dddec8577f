"""Running a campaign: batches of runs on local processes or a Dask cluster, results as
Parquet written as they come, resume, and rerunning one run (docs/campaigns.md §7-§8).

Only the process that runs ``run_campaign`` writes results: a batch's rows go into one
Parquet file of their own (written to a temporary name, then renamed), so a killed campaign
keeps every finished batch whole, and a batch that a dead worker's replacement redoes is
written once. ``run`` again skips the run ids already in the files.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import DdriveError
from .spec import FAULT_MEASURES, INVARIANTS, Spec, SpecError, load

RESULTS = "results"
META = "campaign.json"
#: Columns that differ between two runs of the same spec (timings, where it ran).
VOLATILE = ("wall_s", "command")


class CampaignError(DdriveError):
    """A campaign that cannot go on (another campaign's folder, a cluster that went away)."""


# --------------------------------------------------------------------------- schema
def schema(spec: Spec) -> Any:
    """The Parquet schema of this campaign's rows: the same for every batch and engine."""
    import pyarrow as pa  # type: ignore[import-untyped]

    fields = [
        ("run_id", pa.int64()),
        ("scenario", pa.string()),
        ("robot", pa.string()),
        ("fault", pa.string()),
        ("fault_kind", pa.string()),
        ("fault_t", pa.float64()),
        ("seed", pa.int64()),
    ]
    fields += [(f"d.{d.name}", pa.float64()) for d in spec.dispersions if d.name != "seed"]
    for name in [e.name for e in spec.expectations] + list(spec.invariants):
        fields += [(f"e.{name}", pa.float64()), (f"ok.{name}", pa.bool_())]
    fields += [
        ("fault_state", pa.string()),
        ("fault_latched", pa.string()),
        ("fault_warned", pa.string()),
        ("fault_reaction_ms", pa.float64()),
        ("fault_stop_ms", pa.float64()),
    ]
    if any(sc.get("umbmark") for sc in spec.scenarios):
        fields += [(k, pa.float64()) for k in ("umb.e_b", "umb.e_d", "umb.e_max_mm")]
    if any(sc.get("script") for sc in spec.scenarios):
        fields += [("script_values", pa.string())]  # what each host script returned, JSON
    fields += [
        ("verdict", pa.string()),
        ("failed", pa.string()),
        ("error", pa.string()),
        ("csv_sha256", pa.string()),
        ("sim_args", pa.string()),
        ("command", pa.string()),
        ("wall_s", pa.float64()),
    ]
    return pa.schema(fields)


def write_part(folder: Path, rows: list[dict[str, Any]], sch: Any) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq  # type: ignore[import-untyped]

    rows = sorted(rows, key=lambda r: r["run_id"])
    table = pa.Table.from_pylist([{f.name: r.get(f.name) for f in sch} for r in rows], schema=sch)
    folder.mkdir(parents=True, exist_ok=True)
    name = f"part-{rows[0]['run_id']:07d}-{rows[-1]['run_id']:07d}-{uuid.uuid4().hex[:8]}.parquet"
    tmp = folder / f".{name}.tmp"
    pq.write_table(table, tmp)
    tmp.replace(folder / name)
    return folder / name


def done_ids(out: Path) -> set[int]:
    """The run ids already in the results (each finished batch's file)."""
    import pyarrow.parquet as pq

    ids: set[int] = set()
    for p in sorted((out / RESULTS).glob("part-*.parquet")):
        ids.update(pq.read_table(p, columns=["run_id"]).column("run_id").to_pylist())
    return ids


def read_rows(out: Path) -> list[dict[str, Any]]:
    """Every row, by run id (tests and ``rerun``)."""
    import pyarrow.parquet as pq

    rows: list[dict[str, Any]] = []
    for p in sorted((out / RESULTS).glob("part-*.parquet")):
        rows += pq.read_table(p).to_pylist()
    return sorted(rows, key=lambda r: r["run_id"])


# --------------------------------------------------------------------------- batches
def run_batch(spec: Spec, run_ids: list[int]) -> list[dict[str, Any]]:
    """Run ``run_ids`` of ``spec`` one after the other (one task of an engine)."""
    from .run import execute

    return [execute(spec.plan(i)) for i in run_ids]


def _worker_init(campaign_pid: int) -> None:
    """A local engine worker: Ctrl-C is for the campaign process (it stops the campaign and
    shuts the pool down), and the worker exits by itself if that process dies (kill -9)."""
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            try:
                os.kill(campaign_pid, 0)
            except ProcessLookupError:
                os._exit(1)

    threading.Thread(target=watch, name="campaign-watch", daemon=True).start()


def batches(todo: list[int], size: int) -> list[list[int]]:
    return [todo[i : i + size] for i in range(0, len(todo), size)]


def batch_size(spec: Spec, todo: int, workers: int) -> int:
    """The spec's ``batch``, else about 8 tasks per worker, between 1 and 50 runs."""
    if spec.batch > 0:
        return spec.batch
    return max(1, min(50, math.ceil(todo / (8 * max(1, workers)))))


Results = Iterator[tuple[list[int], list[dict[str, Any]] | None, str]]


def local_engine(spec: Spec, tasks: list[list[int]], workers: int) -> Results:
    """All cores, no server: one process per worker (``concurrent.futures``)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("forkserver")
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
    )
    try:
        futures = {pool.submit(run_batch, spec, ids): ids for ids in tasks}
        for fut in as_completed(futures):
            ids = futures.pop(fut)  # its rows are freed once written: memory stays flat
            try:
                yield ids, fut.result(), ""
            except Exception as exc:  # the pool broke (a worker died)
                yield ids, None, f"{type(exc).__name__}: {exc}"
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def dask_engine(spec: Spec, tasks: list[list[int]], workers: int, scheduler: str | None) -> Results:
    """A Dask cluster: the one at ``scheduler`` (tcp://HOST:PORT), else a LocalCluster on
    127.0.0.1 with ``workers`` single-threaded worker processes."""
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.CRITICAL,
        )
        client = Client(cluster)  # type: ignore[no-untyped-call]
    else:
        try:
            client = Client(scheduler, timeout=30)  # type: ignore[no-untyped-call]
        except OSError as exc:
            raise CampaignError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    try:
        futures = {}
        for ids in tasks:
            f = client.submit(
                run_batch,
                spec,
                ids,
                key=f"ddrive-{spec.digest}-{ids[0]}-{ids[-1]}",
                pure=False,
                retries=3,
            )
            futures[f] = ids
        for fut in as_completed(futures):  # type: ignore[no-untyped-call]
            ids = futures.pop(fut)  # its rows are freed once written: memory stays flat
            try:
                yield ids, fut.result(), ""
            except Exception as exc:
                yield ids, None, f"{type(exc).__name__}: {exc}"
    finally:
        client.close()  # type: ignore[no-untyped-call]
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------- campaign
@dataclass
class Summary:
    total: int
    skipped: int  # already in the results (resume)
    done: int
    passed: int
    failed: int
    errors: int
    lost: int  # runs of tasks that failed (not in the results; `run` again retries them)
    wall_s: float

    def line(self, out: Path) -> str:
        rate = self.done / self.wall_s if self.wall_s > 0 else 0.0
        s = (
            f"campaign: {self.done + self.skipped}/{self.total} runs in {out} "
            f"({self.passed} pass, {self.failed} fail, {self.errors} error"
            + (f"; {self.skipped} were already done" if self.skipped else "")
            + f"); {self.done} run now in {self.wall_s:.1f} s ({rate:.1f} runs/s)"
        )
        if self.lost:
            s += f"; {self.lost} runs lost with their tasks: run again to retry them"
        return s


def prepare(spec_path: Path, out: Path) -> Spec:
    """Load the spec (all checks before any run) and claim or resume ``out``."""
    spec = load(spec_path)
    meta = out / META
    if meta.exists():
        have = json.loads(meta.read_text())
        if have.get("digest") != spec.digest:
            raise CampaignError(
                f"{out} holds campaign {have.get('name')!r} of another spec (digest "
                f"{have.get('digest')}, this spec {spec.digest}): use another -o"
            )
    else:
        out.mkdir(parents=True, exist_ok=True)
        meta.write_text(
            json.dumps(
                {
                    "name": spec.name,
                    "digest": spec.digest,
                    "spec": str(spec_path.resolve()),
                    "total": spec.total(),
                },
                indent=1,
            )
            + "\n"
        )
    return spec


def run_campaign(
    spec_path: Path,
    out: Path,
    engine: str = "local",
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Callable[..., Any] | None = None,
    limit: int | None = None,
) -> Summary:
    """Run what is left of the campaign into ``out``; ``progress(done, total, p, f, e)``
    after each batch. ``limit`` runs at most that many new runs (benchmarks)."""
    spec = prepare(spec_path, out)
    total = spec.total()
    have = done_ids(out)
    todo = [i for i in range(total) if i not in have]
    if limit is not None:
        todo = todo[:limit]
    workers = workers or os.cpu_count() or 1
    tasks = batches(todo, batch_size(spec, len(todo), workers))
    sch = schema(spec)
    sm = Summary(
        total=total, skipped=len(have), done=0, passed=0, failed=0, errors=0, lost=0, wall_s=0.0
    )
    t0 = time.perf_counter()
    if not tasks:
        return sm
    results: Results
    if engine == "local":
        results = local_engine(spec, tasks, workers)
    elif engine == "dask":
        results = dask_engine(spec, tasks, workers, scheduler)
    else:
        raise CampaignError(f"unknown engine {engine!r}: use local or dask")
    command = f"ddrive campaign rerun {out}"
    for ids, rows, why in results:
        if rows is None:
            sm.lost += len(ids)
            print(f"campaign: task of runs {ids[0]}..{ids[-1]} failed ({why})", file=sys.stderr)
            continue
        for r in rows:
            r["command"] = f"{command} {r['run_id']}"
            sm.passed += r["verdict"] == "pass"
            sm.failed += r["verdict"] == "fail"
            sm.errors += r["verdict"] == "error"
        write_part(out / RESULTS, rows, sch)
        sm.done += len(rows)
        sm.wall_s = time.perf_counter() - t0
        if progress is not None:
            progress(sm.done + sm.skipped, total, sm.passed, sm.failed, sm.errors)
    sm.wall_s = time.perf_counter() - t0
    return sm


def rerun(out: Path, run_id: int) -> tuple[dict[str, Any], dict[str, Any] | None, Path]:
    """Run ``run_id`` of the campaign in ``out`` again, keeping its files in
    ``out/rerun/RUN_ID``; returns (new row, stored row or None, folder)."""
    from .run import execute

    meta = out / META
    if not meta.exists():
        raise CampaignError(f"{out} is not a campaign folder (no {META})")
    have = json.loads(meta.read_text())
    spec = load(Path(have["spec"]))
    if spec.digest != have["digest"]:
        raise CampaignError(
            f"{have['spec']} (or a robot file) changed since the campaign ran: "
            "the run cannot be reproduced from it"
        )
    if not 0 <= run_id < spec.total():
        raise CampaignError(f"run {run_id} is not in the campaign (0..{spec.total() - 1})")
    folder = out / "rerun" / str(run_id)
    row = execute(spec.plan(run_id), folder)
    row["command"] = f"ddrive campaign rerun {out} {run_id}"
    stored = next((r for r in read_rows(out) if r["run_id"] == run_id), None)
    return row, stored, folder


def differences(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """Columns whose values differ (NaN equals NaN; timings and the command aside)."""
    out = []
    for k in sorted(set(a) | set(b)):
        if k in VOLATILE:
            continue
        x, y = a.get(k), b.get(k)
        if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            out.append(f"{k}: {y!r} -> {x!r}")
    return out


def names_of(spec: Spec) -> Iterable[str]:
    return [e.name for e in spec.expectations] + list(INVARIANTS) + list(FAULT_MEASURES)


__all__ = [
    "CampaignError",
    "SpecError",
    "Summary",
    "differences",
    "read_rows",
    "rerun",
    "run_campaign",
]
