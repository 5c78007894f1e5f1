"""Strict scenario loading: every bad input names the key, the value and the limit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from coop_stewart_sim.scenario import (
    ScenarioError,
    builtin_scenarios,
    load_scenario,
    load_scenario_data,
)

from coop_stewart_sim import build


def _write(tmp_path: Path, data: object, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


def _paper() -> dict:  # type: ignore[type-arg]
    return load_scenario_data("paper")


@pytest.mark.unit
def test_builtins_load_and_are_feasible() -> None:
    names = builtin_scenarios()
    assert {"paper", "excited", "tri", "quad"} <= set(names)
    for name in names:
        scn = load_scenario(name)
        build.check_path_feasible(scn)


# The paper's section IV values, typed from PHYSICS.md section 7 (not read from the scenario).
PAPER_MASS_KG = 200.0  # eq. 36
PAPER_INERTIA = [[38.0, 0.0, 0.0], [0.0, 17.0, 0.0], [0.0, 0.0, 54.0]]  # eq. 36
PAPER_ESTIMATE_MASS_KG = 195.0  # eq. 37
PAPER_ESTIMATE_INERTIA = [[35.0, -2.0, 1.0], [-2.0, 15.0, 0.5], [1.0, 0.5, 56.0]]  # eq. 37
PAPER_LAMBDA, PAPER_K_F, PAPER_GAMMA = 5.0, 8.0, 0.05  # eqs. 16, 32, 22


def _paper_path_m(t: float) -> np.ndarray:  # eq. 38
    return np.array([0.5 * np.sin(t), 0.5 * np.cos(t), 1.0 + 0.5 * np.sin(t / 2.0)])


@pytest.mark.unit
def test_paper_scenario_is_the_papers_experiment_item_by_item() -> None:
    scn = load_scenario("paper")
    # true object (36)
    assert scn.object.mass_kg == PAPER_MASS_KG
    assert np.array_equal(scn.object.inertia_O_kg_m2, PAPER_INERTIA)
    # initial estimate (37): theta = [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (matrix entries)
    th = scn.control.adaptation.theta_initial
    assert th[0] == PAPER_ESTIMATE_MASS_KG
    inertia = [[th[1], th[2], th[3]], [th[2], th[4], th[5]], [th[3], th[5], th[6]]]
    assert np.array_equal(inertia, PAPER_ESTIMATE_INERTIA)
    # principal moments 14.79, 35.16, 56.05: not realizable (finding K)
    assert np.allclose(np.linalg.eigvalsh(inertia), [14.79, 35.16, 56.05], atol=0.01)
    # desired path (38) with R_d = I, evaluated through the path the controllers use
    pth = build.path(scn)
    for t in np.linspace(0.0, 4.0 * np.pi, 37):
        d = pth.sample(float(t))
        np.testing.assert_allclose(d.p, _paper_path_m(float(t)), atol=1e-14)
        np.testing.assert_allclose(d.R, np.eye(3), atol=0.0)
        h = 1e-6
        v_fd = (_paper_path_m(float(t) + h) - _paper_path_m(float(t) - h)) / (2 * h)
        np.testing.assert_allclose(d.v, v_fd, atol=1e-8)
        np.testing.assert_allclose(d.w, 0.0, atol=0.0)
    # desired internal wrench zero at each grasp
    assert len(scn.control.internal_setpoint_O) in (0, 2)
    assert all(v == 0.0 for row in scn.control.internal_setpoint_O for v in row)
    # gains: lambda (16), K_f (32), gamma for all 7 parameters (22); the paper's laws
    assert scn.control.lambda_rad_s == PAPER_LAMBDA
    assert scn.control.internal_gain_K_f == PAPER_K_F
    assert scn.control.adaptation.gains == (PAPER_GAMMA,) * 7
    assert scn.control.adaptation.law == "gradient"
    assert scn.control.law == "paper"
    assert scn.faults == ()


@pytest.mark.unit
def test_paper_scenario_has_the_reference_geometry_and_states_our_choices() -> None:
    scn = load_scenario("paper")
    # PHYSICS.md section 5
    assert [p.grasp_O_m for p in scn.platforms] == [(0.0, -1.10, -0.10), (0.0, 1.10, -0.10)]
    assert [p.base_center_W_m for p in scn.platforms] == [(0.0, -1.10, -1.39), (0.0, 1.10, -1.39)]
    assert all(
        p.grasp_euler_zyx_rad == (0.0, 0.0, 0.0) and p.hexapod is None for p in scn.platforms
    )
    hx = scn.hexapod
    assert (hx.base_radius_m, hx.platform_radius_m) == (0.90, 0.50)
    assert hx.base_angles_deg == (12.0, 108.0, 132.0, 228.0, 252.0, 348.0)
    assert hx.platform_angles_deg == (48.0, 72.0, 168.0, 192.0, 288.0, 312.0)
    # leg 2k: base(120k + 12) -> platform(120k + 48); leg 2k+1: base(120k + 108) -> (120k + 72)
    for k in range(3):
        b0, q0 = hx.leg_pairs[2 * k]
        b1, q1 = hx.leg_pairs[2 * k + 1]
        assert (hx.base_angles_deg[b0], hx.platform_angles_deg[q0]) == (120 * k + 12, 120 * k + 48)
        assert (hx.base_angles_deg[b1], hx.platform_angles_deg[q1]) == (120 * k + 108, 120 * k + 72)
    assert (hx.leg_min_m, hx.leg_max_m) == (1.74, 3.04)
    assert (hx.force_continuous_N, hx.force_peak_N) == (2000.0, 3000.0)
    assert (hx.base_cone_max_deg, hx.top_cone_max_deg) == (32.0, 36.0)
    assert (hx.body_mass_kg, hx.body_com_P_m) == (80.0, (0.0, 0.0, -0.05))
    assert np.array_equal(hx.body_inertia_com_kg_m2, np.diag([7.0, 7.0, 12.0]))
    legs = hx.legs
    assert (legs.cylinder_mass_kg, legs.cylinder_com_from_base_m) == (30.0, 0.60)
    assert (legs.rod_mass_kg, legs.rod_com_from_top_m) == (10.0, 0.75)
    assert (legs.cylinder_inertia_kg_m2, legs.rod_inertia_kg_m2) == (7.2, 2.1)
    # our choices (issue 9): on the path with its velocity, +10 mm x, -20 mm z, 1 deg about x
    assert scn.initial.velocity == "path"
    assert scn.initial.position_offset_W_m == (0.01, 0.0, -0.02)
    assert scn.initial.rotation_offset_W_rad == pytest.approx((np.deg2rad(1.0), 0.0, 0.0))
    assert scn.control.rate_hz == 1000.0 and scn.duration_s == 20.0
    assert scn.steps == 20000
    # every value the paper does not state is marked as ours in the file
    text = (Path(__file__).parents[2] / "scenarios" / "paper.yaml").read_text()
    for key in ("duration_s:", "initial:", "rate_hz:", "regressor:", "force_limit:"):
        line = next(ln for ln in text.splitlines() if ln.strip().startswith(key))
        block = text[: text.index(line) + len(line)].splitlines()[-6:]
        assert any("[ours]" in ln for ln in block), (key, block)


@pytest.mark.unit
def test_initial_velocity_path_or_rest() -> None:
    scn = load_scenario("paper")
    d0 = build.path(scn).sample(0.0)
    moving = build.initial_state(scn)
    np.testing.assert_allclose(moving.v_W, d0.v, atol=0.0)
    np.testing.assert_allclose(moving.v_W, [0.5, 0.0, 0.25], atol=1e-15)  # eq. 38 at t = 0
    np.testing.assert_allclose(moving.p_W, d0.p + np.array([0.01, 0.0, -0.02]), atol=1e-15)
    rest = build.initial_state(scn.with_overrides(**{"initial.velocity": "rest"}))
    assert np.array_equal(rest.v_W, np.zeros(3)) and np.array_equal(rest.w_W, np.zeros(3))
    np.testing.assert_allclose(rest.p_W, moving.p_W, atol=0.0)
    with pytest.raises(ScenarioError, match=r"initial\.velocity"):
        scn.with_overrides(**{"initial.velocity": "fast"})


@pytest.mark.unit
def test_unknown_key_is_named(tmp_path: Path) -> None:
    d = _paper()
    d["control"]["lamda_rad_s"] = 3.0
    with pytest.raises(ScenarioError, match=r"control\.lamda_rad_s.*Extra inputs"):
        load_scenario(_write(tmp_path, d))


@pytest.mark.unit
def test_wrong_type_is_named(tmp_path: Path) -> None:
    d = _paper()
    d["duration_s"] = "twenty"
    with pytest.raises(ScenarioError, match=r"duration_s.*'twenty'"):
        load_scenario(_write(tmp_path, d))


@pytest.mark.unit
@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
def test_non_finite_is_rejected(tmp_path: Path, value: str) -> None:
    text = _write(tmp_path, _paper()).read_text()
    text = text.replace("mass_kg: 200.0", f"mass_kg: {value}")
    with pytest.raises(ScenarioError, match=r"object\.mass_kg"):
        load_scenario(_write(tmp_path, text, "nan.yaml"))


@pytest.mark.unit
def test_out_of_range_names_the_limit(tmp_path: Path) -> None:
    d = _paper()
    d["hexapod"]["top_cone_max_deg"] = 95.0
    with pytest.raises(ScenarioError, match=r"hexapod\.top_cone_max_deg.*less than 90"):
        load_scenario(_write(tmp_path, d))


@pytest.mark.unit
def test_malformed_yaml_and_duplicates(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="malformed YAML"):
        load_scenario(_write(tmp_path, "name: [unclosed\n", "bad.yaml"))
    with pytest.raises(ScenarioError, match="duplicate key 'name'"):
        load_scenario(_write(tmp_path, "name: a\nname: b\n", "dup.yaml"))


@pytest.mark.unit
def test_unknown_scenario_name_lists_builtins() -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario 'nope'.*paper"):
        load_scenario("nope")


@pytest.mark.unit
def test_extends_merges_and_detects_cycles(tmp_path: Path) -> None:
    p = _write(tmp_path, {"extends": "paper", "name": "child", "duration_s": 2.0})
    scn = load_scenario(p)
    assert scn.name == "child" and scn.duration_s == 2.0 and scn.object.mass_kg == 200.0
    a = tmp_path / "a.yaml"
    b = tmp_path / "b.yaml"
    a.write_text("extends: b.yaml\n")
    b.write_text("extends: a.yaml\n")
    with pytest.raises(ScenarioError, match="cycle"):
        load_scenario(a)


@pytest.mark.unit
def test_infeasible_path_is_named(tmp_path: Path) -> None:
    d = _paper()
    d["path"]["z"]["offset"] = 2.5  # legs would need about 3.8 m
    scn = load_scenario(_write(tmp_path, d))
    with pytest.raises(ScenarioError, match=r"platform1.*stroke|stroke.*platform1"):
        build.check_path_feasible(scn)


@pytest.mark.unit
def test_one_platform_is_rejected(tmp_path: Path) -> None:
    d = _paper()
    d["platforms"] = d["platforms"][:1]
    with pytest.raises(ScenarioError, match="at least 2"):
        load_scenario(_write(tmp_path, d))
