"""Sweep results without a cluster: the store (resume rules), the table, figures and report from
hand-written case results (the expected values are written here, not computed by the code)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from coop_tools.sweep.cases import expand
from coop_tools.sweep.cli import summarize
from coop_tools.sweep.figures import _grid2, draw_correlations
from coop_tools.sweep.spec import load_spec
from coop_tools.sweep.store import CaseStore

pytestmark = pytest.mark.unit

SPEC = """\
name: r
base: paper
laws: [paper, distributed]
duration_s: 0.1
grid:
  control.lambda_rad_s: [5.0, 10.0]
  control.internal_gain_K_f: [10.0, 20.0, 40.0]
metrics: [tracking.pos_err_final_m]
"""


def _metrics(err: float) -> dict[str, object]:
    return {"tracking": {"pos_err_final_m": err}, "estimate": {"theta_final": [1.0, 2.0]}}


@pytest.fixture
def recorded(tmp_path: Path):  # type: ignore[no-untyped-def]
    spec_path = tmp_path / "spec.yaml"
    spec_path.write_text(SPEC)
    spec = load_spec(spec_path)
    cases = expand(spec)
    store = CaseStore(tmp_path / "out")
    for c in cases:
        lam = c.params["control.lambda_rad_s"]
        kf = c.params["control.internal_gain_K_f"]
        if c.law == "distributed" and kf == 40.0 and lam == 10.0:
            continue  # never run: PENDING
        if c.law == "paper" and kf == 20.0 and lam == 5.0:
            res = {
                "outcome": "STOPPED",
                "message": "monitor tracking: 0.2 m > 0.1 m",
                "steps_done": 3,
                "metrics": _metrics(99.0),
            }
        else:
            # error = lambda / 1000 + K_f / 1e6 (+ 1 for the distributed law)
            err = lam / 1e3 + kf / 1e6 + (1.0 if c.law == "distributed" else 0.0)
            res = {
                "outcome": "FINISHED",
                "message": "",
                "steps_done": 100,
                "metrics": _metrics(err),
            }
        store.prepare(c)
        store.record(c, {**res, "steps": 100, "wall_s": 0.5, "pid": 1}, spec.metrics)
    return spec, cases, store


def test_store_resume_rules(recorded) -> None:  # type: ignore[no-untyped-def]
    _spec, cases, store = recorded
    pending = [c for c in cases if store.needs_run(c, bags=False, rerun_failed=False)]
    assert len(pending) == 1 and pending[0].law == "distributed"
    again = [c for c in cases if store.needs_run(c, bags=False, rerun_failed=True)]
    assert len(again) == 2  # + the STOPPED one
    # With --bags every case with steps and no bag runs again.
    assert all(store.needs_run(c, bags=True, rerun_failed=False) for c in cases)
    # A half-written result (a killed client) is not a result.
    c0 = cases[0]
    (store.case_dir(c0) / "result.json").write_text('{"outcome": "FINI')
    assert store.needs_run(c0, bags=False, rerun_failed=False)
    full = json.loads((store.case_dir(cases[1]) / "metrics.json").read_text())
    assert full["estimate"]["theta_final"] == [1.0, 2.0]


def test_table_figures_and_report(recorded, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    spec, cases, store = recorded
    out = summarize(spec, cases, store, SPEC, wall_s=1.0)
    df = pd.read_parquet(out.table)
    assert len(df) == 12
    assert out.outcomes == {"FINISHED": 10, "STOPPED": 1, "PENDING": 1}
    row = df[
        (df.law == "paper")
        & (df["control.lambda_rad_s"] == 10.0)
        & (df["control.internal_gain_K_f"] == 40.0)
    ].iloc[0]
    assert row["tracking.pos_err_final_m"] == pytest.approx(10 / 1e3 + 40 / 1e6, rel=1e-12)
    assert row["outcome"] == "FINISHED" and row["steps_done"] == 100
    pend = df[df.outcome == "PENDING"].iloc[0]
    assert pend["law"] == "distributed" and np.isnan(pend["tracking.pos_err_final_m"])
    # Heat-map grid: rows K_f, columns lambda; the STOPPED cell is empty, not 99.
    data = df.copy()
    data.loc[data.outcome != "FINISHED", "tracking.pos_err_final_m"] = np.nan
    grid = _grid2(
        data,
        "paper",
        ("control.lambda_rad_s", "control.internal_gain_K_f"),
        "tracking.pos_err_final_m",
    )
    expected = np.array(
        [[lam / 1e3 + kf / 1e6 for lam in (5.0, 10.0)] for kf in (10.0, 20.0, 40.0)]
    )
    expected[1, 0] = np.nan
    np.testing.assert_allclose(grid, expected, rtol=1e-12)
    names = sorted(p.name for p in (store.root / "figures").iterdir())
    assert names == ["heat_outcome.png", "heat_tracking_pos_err_final_m.png"]
    html = out.report.read_text()
    assert "monitor tracking: 0.2 m &gt; 0.1 m" in html
    assert html.count("data:image/png;base64,") == 2
    assert pd.read_csv(out.csv).shape == df.shape


def test_draw_correlations_oracle() -> None:
    x = np.linspace(0.8, 1.2, 9)
    df = pd.DataFrame(
        {
            "law": "paper",
            "outcome": "FINISHED",
            "a": x,
            "b": x[::-1] ** 3,
            "c": np.ones(9),
            "m": 3.0 * x + 1.0,
        }
    )
    r = draw_correlations(df, ["a", "b", "c"], ["m"])["m"]
    assert r["a"] == pytest.approx(1.0)
    assert -1.0 < r["b"] < -0.99
    assert np.isnan(r["c"])
