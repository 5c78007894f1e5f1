"""Sweep specs: loading, expansion into cases, validation by the scenario schema, case ids."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from coop_stewart_sim.scenario import load_scenario
from coop_tools.sweep.cases import case_id, expand
from coop_tools.sweep.spec import SpecError, load_spec

pytestmark = pytest.mark.unit

GRID = """\
name: g
base: paper
laws: [paper, distributed]
duration_s: 0.5
grid:
  control.lambda_rad_s: [5.0, 10.0, 20.0]
  control.internal_gain_K_f: [10.0, 40.0]
"""
MC = """\
name: mc
base: paper
duration_s: 0.5
overrides:
  faults:
    - grasp_offset: {platform: platform1, offset_O_m: [0.0, 0.0, 0.0]}
monte_carlo:
  cases: 400
  seed: 11
  draws:
    payload: {keys: [object.mass_kg, object.inertia_O_kg_m2], scale_uniform: [0.8, 1.2]}
    grasp: {keys: [faults.0.grasp_offset.offset_O_m], ball: 0.02}
    initial.position_offset_W_m.2: {uniform: [-0.02, 0.0]}
"""


def _spec(tmp_path: Path, text: str, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _scn(case: object) -> dict:  # type: ignore[type-arg]
    return json.loads(case.scenario_json)  # type: ignore[attr-defined]


def test_grid_expands_to_every_combination_with_its_values(tmp_path: Path) -> None:
    cases = expand(load_spec(_spec(tmp_path, GRID)))
    assert len(cases) == 3 * 2 * 2
    seen = set()
    for c in cases:
        d = _scn(c)
        assert d["duration_s"] == 0.5
        assert d["control"]["law"] == c.law
        lam, kf = d["control"]["lambda_rad_s"], d["control"]["internal_gain_K_f"]
        assert (lam, kf) == (
            c.params["control.lambda_rad_s"],
            c.params["control.internal_gain_K_f"],
        )
        seen.add((c.law, lam, kf))
    assert seen == {
        (law, lam, kf)
        for law in ("paper", "distributed")
        for lam in (5.0, 10.0, 20.0)
        for kf in (10.0, 40.0)
    }
    assert len({c.case_id for c in cases}) == len(cases)
    # Everything else is the base scenario's.
    base = load_scenario("paper").model_dump(mode="json")
    d = _scn(cases[0])
    for key in ("object", "platforms", "path", "hexapod"):
        assert d[key] == base[key]


def test_case_id_is_the_scenario_not_the_spec(tmp_path: Path) -> None:
    """The same expanded scenario gets the same id from another spec (other name, other axis
    order, other index); a changed value gets another id."""
    a = expand(load_spec(_spec(tmp_path, GRID)))
    reordered = GRID.replace("name: g", "name: other").replace(
        "  control.lambda_rad_s: [5.0, 10.0, 20.0]\n  control.internal_gain_K_f: [10.0, 40.0]",
        "  control.internal_gain_K_f: [40.0, 10.0]\n  control.lambda_rad_s: [20.0, 10.0, 5.0]",
    )
    b = expand(load_spec(_spec(tmp_path, reordered, "b.yaml")))
    key = {
        (c.law, c.params["control.lambda_rad_s"], c.params["control.internal_gain_K_f"]): c.case_id
        for c in a
    }
    for c in b:
        k = (c.law, c.params["control.lambda_rad_s"], c.params["control.internal_gain_K_f"])
        assert key[k] == c.case_id
    scn = load_scenario("paper")
    assert case_id(scn) == case_id(scn.with_overrides(name="renamed"))
    assert case_id(scn) != case_id(scn.with_overrides(**{"control.lambda_rad_s": 10.000001}))


@pytest.mark.parametrize(
    ("grid", "needle"),
    [
        ("control.lamda_rad_s: [1.0]", "grid.control.lamda_rad_s: no key 'lamda_rad_s' in control"),
        ("platforms.5.grasp_O_m: [[0, 0, 0]]", "platforms has 2 entries, no entry '5'"),
        ("control.lambda_rad_s: [5.0, -1.0]", "control.lambda_rad_s"),
        ("control.lambda_rad_s: [5.0, text]", "control.lambda_rad_s"),
    ],
)
def test_bad_key_or_value_names_the_case_and_the_key(
    tmp_path: Path, grid: str, needle: str
) -> None:
    text = f"name: bad\nbase: paper\nlaws: [paper]\ngrid:\n  {grid}\n"
    with pytest.raises(SpecError) as err:
        expand(load_spec(_spec(tmp_path, text)))
    msg = str(err.value)
    assert needle in msg
    assert "case " in msg
    if "-1.0" in grid or "text" in grid:
        assert "case 1 (law=paper, control.lambda_rad_s=" in msg  # the second value's case


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("name: x\nbase: nosuch\n", "base: unknown scenario 'nosuch'"),
        ("name: x\nbase: paper\nlaws: [paper, magic]\n", "laws.1"),
        ("name: x\nbase: paper\ngrid: {control.law: [paper]}\n", "set it with the spec's laws"),
        ("name: x\nbase: paper\nfrobnicate: 1\n", "frobnicate"),
        (
            "name: x\nbase: paper\nmonte_carlo: {cases: 2, seed: 1, draws: "
            "{a: {uniform: [2, 1]}}}\n",
            "needs low < high",
        ),
        (
            "name: x\nbase: paper\nmonte_carlo: {cases: 2, seed: 1, draws: "
            "{a: {uniform: [0, 1], normal: [0, 1]}}}\n",
            "exactly one of",
        ),
        ("name: x\nbase: paper\n[", "malformed YAML"),
    ],
)
def test_bad_spec_is_one_clear_error(tmp_path: Path, text: str, needle: str) -> None:
    with pytest.raises(SpecError) as err:
        expand(load_spec(_spec(tmp_path, text)))
    assert needle in str(err.value)


def test_monte_carlo_draws_are_seeded_bounded_and_applied(tmp_path: Path) -> None:
    spec = load_spec(_spec(tmp_path, MC))
    cases = expand(spec)
    assert len(cases) == 400
    base = load_scenario("paper")
    m0 = base.object.mass_kg
    I0 = np.asarray(base.object.inertia_O_kg_m2)
    factors, radii, dz = [], [], []
    for c in cases:
        d = _scn(c)
        f = c.params["payload"]
        assert 0.8 <= f <= 1.2
        # One factor for mass and inertia (a scaled body of the same shape).
        assert d["object"]["mass_kg"] == pytest.approx(m0 * f, rel=1e-12)
        np.testing.assert_allclose(d["object"]["inertia_O_kg_m2"], I0 * f, rtol=1e-12)
        off = np.asarray(d["faults"][0]["grasp_offset"]["offset_O_m"])
        assert np.linalg.norm(off) == pytest.approx(c.params["grasp"], rel=1e-12)
        assert np.linalg.norm(off) <= 0.02
        np.testing.assert_allclose(off, [c.params[f"grasp.{a}"] for a in "xyz"], rtol=1e-12)
        z = d["initial"]["position_offset_W_m"][2]
        assert -0.02 <= z <= 0.0 and z == c.params["initial.position_offset_W_m.2"]
        factors.append(f)
        radii.append(np.linalg.norm(off))
        dz.append(z)
    # Distribution oracles (400 draws): uniform mean and sd; uniform in a ball of radius R has
    # P(r < R/2) = 1/8.
    assert np.mean(factors) == pytest.approx(1.0, abs=0.01)
    assert np.std(factors) == pytest.approx(0.4 / np.sqrt(12), rel=0.1)
    assert np.mean(np.asarray(radii) < 0.01) == pytest.approx(1 / 8, abs=0.05)
    assert np.mean(dz) == pytest.approx(-0.01, abs=0.001)
    # Reproducible, and case i does not depend on how many cases there are.
    again = expand(load_spec(_spec(tmp_path, MC.replace("cases: 400", "cases: 10"), "b.yaml")))
    assert [c.case_id for c in again] == [c.case_id for c in cases[:10]]
    other = expand(load_spec(_spec(tmp_path, MC.replace("seed: 11", "seed: 12"), "c.yaml")))
    assert other[0].case_id != cases[0].case_id


def test_draw_on_a_missing_key_names_the_draw(tmp_path: Path) -> None:
    text = MC.replace("initial.position_offset_W_m.2", "initial.position_offset_W_m.7")
    with pytest.raises(SpecError) as err:
        expand(load_spec(_spec(tmp_path, text)))
    msg = str(err.value)
    assert "case 0" in msg and "monte_carlo.draws.initial.position_offset_W_m.7" in msg
