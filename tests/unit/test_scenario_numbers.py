"""Scenario input that used to escape as a traceback or be misread (issue 11, item 7)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from coop_stewart_sim.scenario import SCENARIO_DIR, ScenarioError, load_scenario


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


@pytest.mark.unit
@pytest.mark.parametrize(
    ("text", "value"), [("1e1", 10.0), ("2E+1", 20.0), ("-.5e2", None), ("1.5e1", 15.0)]
)
def test_yaml_1_2_exponent_floats_are_numbers(tmp_path: Path, text: str, value: float) -> None:
    if value is None:  # a negative duration: read as a number, then refused by its bound
        with pytest.raises(ScenarioError, match="duration_s"):
            load_scenario(_write(tmp_path, f"extends: paper\nduration_s: {text}\n"))
        return
    scn = load_scenario(_write(tmp_path, f"extends: paper\nduration_s: {text}\n"))
    assert scn.duration_s == value


@pytest.mark.unit
def test_strings_that_look_like_exponents_stay_strings(tmp_path: Path) -> None:
    assert load_scenario(_write(tmp_path, "extends: paper\nname: 1e\n")).name == "1e"
    assert load_scenario(_write(tmp_path, "extends: paper\nname: e5x\n")).name == "e5x"


@pytest.mark.unit
def test_a_5000_digit_integer_is_one_scenario_error(tmp_path: Path) -> None:
    p = _write(tmp_path, "extends: paper\nduration_s: " + "9" * 5000 + "\n")
    with pytest.raises(ScenarioError, match="a number that cannot be read"):
        load_scenario(p)


@pytest.mark.unit
@pytest.mark.parametrize("key", ["base_center_W_m", "grasp_O_m"])
def test_two_platforms_in_one_place_are_refused(tmp_path: Path, key: str) -> None:
    data = yaml.safe_load((SCENARIO_DIR / "paper.yaml").read_text())
    platforms = data["platforms"]
    platforms[1][key] = platforms[0][key]
    p = _write(tmp_path, "extends: paper\n" + yaml.safe_dump({"platforms": platforms}))
    with pytest.raises(ScenarioError, match=f"platform1 and platform2 have the same {key}"):
        load_scenario(p)
