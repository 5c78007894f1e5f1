"""The sweep's table: one row per case (parameters, law, outcome, every collected metric).

Columns, in order: ``case`` (index in the spec), ``case_id``, ``law``, the grid axes (their
scenario keys), ``draw`` and the draws' columns for Monte Carlo, ``outcome`` (FINISHED, STOPPED,
FAULT, REFUSED, ERROR, or PENDING for a case not run yet), ``message``, ``steps``,
``steps_done``, ``wall_s``, then the spec's metrics (dotted names of ``metrics.json``; empty
where the case produced none). Written as Parquet (``table.parquet``) and CSV (``table.csv``).
The metrics come from each case's ``metrics.json``, so a rerun with other ``metrics:`` rebuilds
the table without running anything.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from coop_tools.sweep.cases import Case
from coop_tools.sweep.store import CaseStore

__all__ = ["build_table", "write_table"]

_RUN_COLUMNS = ("outcome", "message", "steps", "steps_done", "wall_s")


def build_table(
    cases: Sequence[Case], store: CaseStore, metric_keys: Sequence[str]
) -> pd.DataFrame:
    rows = []
    for case in cases:
        row: dict[str, object] = {"case": case.index, "case_id": case.case_id, "law": case.law}
        row.update(case.params)
        res = store.result(case)
        if res is None:
            row.update({"outcome": "PENDING", "message": "not run yet (rerun the sweep)"})
            metrics: dict[str, object] = {}
        else:
            row.update({k: res.get(k) for k in _RUN_COLUMNS})
            metrics = store.metrics_of(case) or {}
        for key in metric_keys:
            value = metrics.get(key)
            row[key] = float(value) if isinstance(value, int | float) else None
        rows.append(row)
    df = pd.DataFrame(rows)
    for col in ("steps", "steps_done"):
        if col in df:
            df[col] = df[col].astype("Int64")
    for key in (*metric_keys, "wall_s"):
        if key in df:
            df[key] = df[key].astype("float64")
    return df


def write_table(df: pd.DataFrame, out: Path) -> tuple[Path, Path]:
    """Write ``table.parquet`` and ``table.csv`` in ``out``; returns both paths."""
    parquet, csv = out / "table.parquet", out / "table.csv"
    df.to_parquet(parquet, engine="pyarrow", index=False)
    df.to_csv(csv, index=False)
    return parquet, csv
