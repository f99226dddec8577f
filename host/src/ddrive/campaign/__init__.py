"""Campaigns: thousands of seeded, bus-free simulator runs, each judged, on all cores or a
Dask cluster (docs/campaigns.md).

- ``spec``: the TOML campaign file, checked whole before any run (``SpecError`` names the
  file, line and key), and the runs it plans (``Spec.plan()``: one ``RunPlan`` per run, each
  with its drawn values, all from the campaign seed);
- ``frames``: a scripted scenario's frames into a ``candump -L`` log, encoded from the DBC;
- ``umbmark_stage``: a scenario's UMBmark squares on the run's robot, then ``--apply``;
- ``run``: one run (``ddrive-sim --replay LOG --speed 0 --log CSV --tx-log TX``), its
  expectations and the safety invariants, as one result row;
- ``engine``: the local (processes) and Dask engines, the Parquet results, resume, rerun;
- ``report``: the Markdown page, from DuckDB queries over the Parquet files.
"""

from __future__ import annotations
