"""The sweep's folder: one sub-folder per case, keyed by the case id.

::

    OUT/spec.yaml                    the spec as given
    OUT/cases/<id>/scenario.json     the expanded scenario (what the worker received)
    OUT/cases/<id>/result.json       outcome, message, steps, wall time, params, selected metrics
    OUT/cases/<id>/metrics.json      every metric of the run (when a step completed)
    OUT/cases/<id>/bag/              only with --bags
    OUT/table.parquet, table.csv     one row per case
    OUT/figures/, OUT/report.html

``result.json`` is written last, atomically (temporary file + rename): a case is finished when
it exists, so a sweep interrupted at any moment leaves no half-recorded case.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

from coop_tools.metrics import write_metrics
from coop_tools.sweep.cases import Case

__all__ = ["RECORDED_FAILURES", "CaseStore"]

#: Outcomes other than FINISHED that a case is recorded with (it is not rerun by default).
RECORDED_FAILURES = ("STOPPED", "FAULT", "REFUSED", "ERROR")


class CaseStore:
    """Reads and writes the per-case files under ``root``."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.cases_dir = self.root / "cases"

    def case_dir(self, case: Case) -> Path:
        return self.cases_dir / case.case_id

    def bag_dir(self, case: Case) -> Path:
        return self.case_dir(case) / "bag"

    def result(self, case: Case) -> dict[str, Any] | None:
        """The recorded result, or None if the case has not finished (or its file is unreadable,
        which a rerun then replaces)."""
        path = self.case_dir(case) / "result.json"
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def needs_run(self, case: Case, *, bags: bool, rerun_failed: bool) -> bool:
        res = self.result(case)
        if res is None:
            return True
        if rerun_failed and res.get("outcome") != "FINISHED":
            return True
        # A bag is wanted and the case has steps but no bag yet: run it again for the bag.
        return bags and int(res.get("steps_done", 0)) > 0 and not self.bag_dir(case).is_dir()

    def prepare(self, case: Case) -> None:
        """Create the case folder, write its scenario, drop a stale result (it is being rerun)."""
        d = self.case_dir(case)
        d.mkdir(parents=True, exist_ok=True)
        (d / "scenario.json").write_text(case.scenario_json + "\n", encoding="utf-8")
        (d / "result.json").unlink(missing_ok=True)
        # A bag left by an earlier attempt (a worker killed while writing it) is ours to replace.
        shutil.rmtree(self.bag_dir(case), ignore_errors=True)

    def record(
        self, case: Case, result: dict[str, Any], metric_keys: tuple[str, ...]
    ) -> dict[str, Any]:
        """Write metrics.json (if any) and then result.json; returns the result as recorded."""
        from coop_tools.sweep.worker import flat_metrics

        d = self.case_dir(case)
        d.mkdir(parents=True, exist_ok=True)
        metrics = result.get("metrics")
        flat = flat_metrics(metrics) if metrics else {}
        if metrics:
            write_metrics(metrics, d / "metrics.json")
        recorded = {
            "case_id": case.case_id,
            "law": case.law,
            "params": case.params,
            "outcome": result["outcome"],
            "message": result.get("message", ""),
            "steps": result.get("steps"),
            "steps_done": result.get("steps_done", 0),
            "wall_s": result.get("wall_s"),
            "pid": result.get("pid"),  # of the worker process that ran it
            "metrics": {k: flat.get(k) for k in metric_keys},
        }
        tmp = d / "result.json.tmp"
        tmp.write_text(json.dumps(recorded, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(tmp, d / "result.json")
        return recorded

    def metrics_of(self, case: Case) -> dict[str, Any] | None:
        """Every metric of a finished case (flat), from its metrics.json."""
        from coop_tools.sweep.worker import flat_metrics

        try:
            data = json.loads((self.case_dir(case) / "metrics.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return flat_metrics(data) if isinstance(data, dict) else None
