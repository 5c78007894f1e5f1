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

from coop_stewart_control import build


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


@pytest.mark.unit
def test_paper_values() -> None:
    scn = load_scenario("paper")
    assert scn.object.mass_kg == 200.0
    assert np.allclose(np.diag(scn.object.inertia_O_kg_m2), [38.0, 17.0, 54.0])
    assert scn.control.rate_hz == 1000.0 and scn.duration_s == 20.0
    assert scn.steps == 20000
    # The initial estimate has principal moments 14.79, 35.16, 56.05 (paper eq. 37).
    th = scn.control.adaptation.theta_initial
    inertia = np.array([[th[1], th[2], th[3]], [th[2], th[4], th[5]], [th[3], th[5], th[6]]])
    assert np.allclose(np.linalg.eigvalsh(inertia), [14.79, 35.16, 56.05], atol=0.01)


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
