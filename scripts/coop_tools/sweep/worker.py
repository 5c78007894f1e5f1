"""What a Dask worker runs for one case: the embedded simulation, its metrics, optionally a bag.

Only the expanded scenario (JSON text) goes to the worker and only the outcome and the metrics
(a small JSON-ready dict) come back. A bag, when asked for, is written by the worker straight
into the case's folder (with ``--scheduler`` that folder must be on a file system the workers
share with the client).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from coop_stewart_sim.scenario import ScenarioError, scenario_from_data

__all__ = ["flat_metrics", "metric_names", "run_case"]


def flat_metrics(metrics: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested metrics as dotted scalar columns; list entries by index (``theta_final.0``)."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flat_metrics(value, f"{name}."))
        elif isinstance(value, list | tuple):
            out.update(flat_metrics({str(i): v for i, v in enumerate(value)}, f"{name}."))
        else:
            out[name] = value
    return out


def run_case(scenario_json: str, bag_dir: str | None = None) -> dict[str, Any]:
    """Simulate one expanded scenario; returns outcome, message, steps, wall time and metrics.

    Outcomes: ``FINISHED``, ``STOPPED`` (a monitor stopped the run), ``FAULT`` (non-finite value
    or an infeasible state inside the loop), ``REFUSED`` (the pre-run check rejected the
    scenario: stroke, joint cones, cond(H) along the path). ``metrics`` is None when no step
    completed.

    Raises:
        whatever the core raises outside the loop's own fault handling; the sweep records it
        as outcome ``ERROR`` with the exception's type and message.
    """
    from coop_stewart_control import build
    from coop_tools.metrics import compute_metrics, jsonable
    from coop_tools.sim import simulate

    scn = scenario_from_data(json.loads(scenario_json), source="of this case")
    t0 = time.perf_counter()
    base: dict[str, Any] = {"steps": scn.steps, "pid": os.getpid()}
    try:
        build.check_scenario(scn)
    except ScenarioError as exc:
        return {
            **base,
            "outcome": "REFUSED",
            "message": str(exc),
            "steps_done": 0,
            "wall_s": time.perf_counter() - t0,
            "metrics": None,
        }
    diagnostics: list[tuple[int, str, tuple[Any, ...]]] = []  # /diagnostics, for its bag
    series, outcome = simulate(
        scn,
        law=scn.control.law,
        record=True,
        on_diagnostics=None if bag_dir is None else lambda *d: diagnostics.append(d),
    )
    metrics = None
    if series.n_steps > 0:
        metrics = jsonable(compute_metrics(series, wall_s=outcome.wall_s))
    if bag_dir is not None:
        from coop_tools import bag

        series.info.extra["wall_s"] = outcome.wall_s
        bag.write_bag(
            series,
            Path(bag_dir),
            final_state=outcome.state,
            final_message=outcome.message,
            monitor_diagnostics=diagnostics,
        )
    return {
        **base,
        "outcome": outcome.state,
        "message": outcome.message,
        "steps_done": outcome.steps_done,
        "wall_s": time.perf_counter() - t0,
        "metrics": metrics,
    }


def metric_names(scenario_json: str) -> list[str]:
    """The dotted metric names a case produces (from a 2-step run of it, in this process)."""
    from coop_tools.metrics import compute_metrics
    from coop_tools.sim import simulate

    scn = scenario_from_data(json.loads(scenario_json), source="of the first case")
    series, _ = simulate(scn, steps=2)
    if series.n_steps == 0:
        return []
    return list(flat_metrics(compute_metrics(series, wall_s=1.0)))
