"""``ddrive campaign run|rerun|report``: seeded simulator campaigns (docs/campaigns.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._args import Subparsers, add_command, count_of


def add_subparser(subparsers: Subparsers) -> None:
    parser = add_command(subparsers, "campaign", _usage)
    sub = parser.add_subparsers(dest="campaign_command", metavar="ACTION")
    sub.required = True
    run = add_command(sub, "run", _do_run)
    run.add_argument("spec", type=Path, metavar="CAMPAIGN.toml")
    run.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        metavar="DIR",
        help="results folder (run again with the same DIR to resume)",
    )
    run.add_argument(
        "--engine",
        choices=("local", "dask"),
        default="local",
        help="local: processes on this machine (default); dask: a Dask cluster",
    )
    run.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="with --engine dask: an existing scheduler (default: a LocalCluster)",
    )
    run.add_argument(
        "--workers",
        type=count_of("worker"),
        metavar="N",
        help="processes (local, LocalCluster; default: every core)",
    )
    rerun = add_command(sub, "rerun", _do_rerun)
    rerun.add_argument("dir", type=Path, metavar="DIR")
    rerun.add_argument("run_id", type=int, metavar="RUN_ID")
    report = add_command(sub, "report", _do_report)
    report.add_argument("dir", type=Path, metavar="DIR")


def _needs(*modules: str) -> None:
    """One error line, not a traceback, where the campaign extra is not installed."""
    import importlib.util

    from ..errors import DdriveError

    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise DdriveError(
            f"ddrive campaign needs {', '.join(missing)}: pip install 'ddrive[campaign]' "
            "(tools/bootstrap installs it)"
        )


def _usage(_args: argparse.Namespace) -> int:
    """run, rerun and report seeded simulator campaigns"""
    return 2


def _do_run(args: argparse.Namespace) -> int:
    """run a campaign: every run of CAMPAIGN.toml, bus-free, results as Parquet in DIR

    Runs are batched into tasks on local processes or a Dask cluster; DIR/results holds one
    row per run, written as batches finish. Running again with the same DIR resumes.
    A bad spec is one error line, before any run.
    """
    _needs("pyarrow", *(("dask", "distributed") if args.engine == "dask" else ()))
    from ..campaign.engine import run_campaign
    from ..campaign.spec import SpecError

    if args.scheduler and args.engine != "dask":
        print("error: --scheduler needs --engine dask", file=sys.stderr)
        return 2
    try:
        with _bar() as update:  # type: ignore[no-untyped-call]
            summary = run_campaign(
                args.spec,
                args.output,
                engine=args.engine,
                scheduler=args.scheduler,
                workers=args.workers,
                progress=update,
            )
    except SpecError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"interrupted: the finished runs are in {args.output}; run again to resume",
            file=sys.stderr,
        )
        return 130
    print(summary.line(args.output))
    return 1 if summary.lost else 0


def _do_rerun(args: argparse.Namespace) -> int:
    """run one run of a campaign again, bit for bit, keeping its files"""
    _needs("pyarrow")
    from ..campaign.engine import differences, rerun

    row, stored, folder = rerun(args.dir, args.run_id)
    print(
        f"run {args.run_id}: {row['verdict']}"
        + (f" ({row['failed']})" if row["failed"] else "")
        + (f" {row['error']}" if row["error"] else "")
    )
    if row["sim_args"].startswith("--lockstep"):  # a host script: it starts the simulator
        hand = f"python -m ddrive.campaign.hostscript {folder}  # ddrive-sim {row['sim_args']}"
    else:
        hand = f"(cd {folder} && ddrive-sim {row['sim_args']})"
    print(f"files in {folder}; by hand: {hand}")
    if stored is None:
        print("(the campaign has no row for it yet)")
        return 0
    diff = differences(row, stored)
    if diff:
        print(f"run {args.run_id} differs from the stored row: " + "; ".join(diff), file=sys.stderr)
        return 1
    print(f"identical to the stored row (--log sha256 {row['csv_sha256'][:16]})")
    return 0


def _do_report(args: argparse.Namespace) -> int:
    """write DIR/report.md with its figures, from the results (DuckDB)"""
    _needs("pyarrow", "duckdb")
    from ..campaign.report import write_report

    path = write_report(args.dir)
    print(f"report: {path}")
    return 0


def _bar():  # type: ignore[no-untyped-def]
    """A progress bar on stderr: runs done, pass/fail/error so far, ETA."""
    from contextlib import contextmanager

    @contextmanager
    def bar():  # type: ignore[no-untyped-def]
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeRemainingColumn,
        )

        with Progress(
            TextColumn("campaign"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[tally]}"),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=True,
        ) as p:
            task = p.add_task("runs", total=None, tally="")

            def update(done: int, total: int, ok: int, bad: int, err: int) -> None:
                p.update(
                    task, completed=done, total=total, tally=f"pass {ok} fail {bad} error {err}"
                )

            yield update

    return bar()
