"""Sweep throughput: cases per second on a local Dask cluster of 1 and of 2 workers.

The same ``cases`` cases (the reference scenario, ``duration_s`` each, lambda varied so that
every case is distinct) run through :func:`coop_tools.sweep.run.run_cases` on a fresh
loopback LocalCluster of 1 worker, then of 2; every worker first runs a few untimed steps
(imports, caches). ``scaling_efficiency = cases_per_s_2 / (2 *
cases_per_s_1)`` (1.0: perfect). On a machine shared with other work the figures are noisy;
the JSON records the load average before and after.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from coop_tools.sweep import run
from coop_tools.sweep.cases import expand
from coop_tools.sweep.spec import load_spec
from coop_tools.sweep.store import CaseStore

__all__ = ["SweepBenchError", "sweep_benchmark"]


class SweepBenchError(RuntimeError):
    """A benchmark case did not finish (the figures would be meaningless)."""


_SPEC = """\
name: bench
base: paper
laws: [paper]
duration_s: {duration}
grid:
  control.lambda_rad_s: [{values}]
metrics: [tracking.pos_err_final_m]
"""
_WARMUP_STEPS = 20


def _warm_up() -> None:
    """Import the core and run a few steps (what a worker's first case would pay once)."""
    from coop_stewart_sim.scenario import load_scenario

    from coop_tools.sim import simulate

    simulate(load_scenario("paper"), steps=_WARMUP_STEPS)


def _spec(folder: Path, name: str, n: int, duration: float) -> Path:
    values = ", ".join(f"{8.0 + 0.25 * i:g}" for i in range(n))
    path = folder / f"{name}.yaml"
    path.write_text(_SPEC.format(duration=duration, values=values).replace("bench", name, 1))
    return path


def sweep_benchmark(cases: int = 8, duration_s: float = 0.5) -> dict[str, Any]:
    """``{"cases_per_s_1", "cases_per_s_2", "scaling_efficiency", ...}`` (see module doc).

    Raises:
        ValueError: ``cases`` < 2 or ``duration_s`` <= 0.
        SweepBenchError: a case did not finish.
    """
    if cases < 2 or not duration_s > 0:
        raise ValueError(
            f"sweep benchmark needs cases >= 2 and duration_s > 0, got {cases}, {duration_s}"
        )
    out: dict[str, Any] = {
        "cases": cases,
        "duration_s": duration_s,
        "steps_per_case": None,
        "load_average_before": list(os.getloadavg()),
    }
    with tempfile.TemporaryDirectory(prefix="coop-sweep-bench-") as tmp:
        folder = Path(tmp)
        timed = expand(load_spec(_spec(folder, "bench", cases, duration_s)))
        first = json.loads(timed[0].scenario_json)
        out["steps_per_case"] = round(first["duration_s"] * first["control"]["rate_hz"])
        for n in (1, 2):
            with run.local_cluster(n) as client:
                store = CaseStore(folder / f"w{n}")
                client.run(_warm_up)  # on every worker: imports, caches
                stats = run.run_cases(
                    timed, client=client, store=store, metric_keys=(), progress=False
                )
            if stats.finished != cases:
                raise SweepBenchError(
                    f"sweep benchmark: {stats.finished} of {cases} cases finished"
                )
            out[f"cases_per_s_{n}"] = cases / stats.wall_s
            out[f"wall_s_{n}"] = stats.wall_s
    out["scaling_efficiency"] = out["cases_per_s_2"] / (2.0 * out["cases_per_s_1"])
    out["load_average_after"] = list(os.getloadavg())
    return out
