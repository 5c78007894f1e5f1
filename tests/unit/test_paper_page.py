"""The reproduction page: generated from runs, its numbers equal the metrics it was made from."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from coop_tools import paper_page

DOCS = Path(__file__).parents[2] / "docs"
VERDICTS = {"holds", "holds with a correction", "does not hold"}


def _numbers_on_page(text: str) -> set[float]:
    return {float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]\d+)?", text)}


def _check_page_against_data(page: str, data: dict[str, Any]) -> None:
    # The page is exactly the rendering of the data it was made from: no number typed by hand.
    assert page == paper_page.render_page(data)
    # Each run's page numbers are the ones of the metrics stored beside them.
    for law in ("paper", "distributed"):
        run = data["runs"][law]
        nums, m = run["numbers"], run["metrics"]
        assert m["law"] == law and m["scenario"] == "paper"
        assert nums["mass_final_kg"] == m["estimate"]["theta_final"][0]
        assert nums["inertia_err_final_rel"] == m["estimate"]["inertia_err_final_rel"]
        iw = m["internal_wrench"]
        assert nums["internal_force_max_last5s_N"] == iw["force_max_last5s_N"]
        assert nums["internal_moment_max_last5s_Nm"] == iw["moment_max_last5s_Nm"]
        assert nums["internal_error_force_max_last5s_N"] == iw["error_force_max_last5s_N"]
        assert nums["pos_err_rms_last5s_m"] == m["tracking"]["pos_err_rms_last5s_m"]
        assert nums["cond_H_max"] == m["cond_H_max"]
        # the after-the-first-second range lies inside the whole run's range
        assert m["legs"]["force_min_N"] <= nums["leg_force_min_after_1s_N"]
        assert nums["leg_force_max_after_1s_N"] <= m["legs"]["force_max_N"]
        # and the table of numbers shows every one of them, to 6 significant digits
        for key, value in nums.items():
            assert f"| `{key}` | " in page
            shown = _numbers_on_page(page)
            assert any(abs(x - value) <= 1e-5 * abs(value) + 1e-300 for x in shown), (key, value)
    verdicts = paper_page.verdicts(data)
    assert {v.verdict for v in verdicts} <= VERDICTS
    for v in verdicts:
        assert f"**{v.verdict}**" in page and v.claim in page


@pytest.mark.unit
def test_committed_page_is_the_rendering_of_its_data() -> None:
    data = json.loads((DOCS / "paper_data.json").read_text())
    assert data["duration_s"] >= 4 * 3.141592653589793  # at least one period of z_d
    _check_page_against_data((DOCS / "paper.md").read_text(), data)
    for name in data["figures"]:
        assert (DOCS / "paper" / name).stat().st_size > 10_000, name
    # What the paper claims and what we found (PHYSICS.md findings B, I, G, M):
    by_claim = {v.claim: v.verdict for v in paper_page.verdicts(data)}
    assert by_claim["Tracking converges (Figs. 2-4)"] == "holds with a correction"
    assert by_claim["(35): the internal error e_f goes to zero (paper law)"] == "does not hold"
    assert by_claim["(35) with the distributed law (ours)"] == "holds with a correction"
    assert by_claim["(30): the inertia estimate converges to the true inertia"] == "does not hold"
    assert by_claim["(30): the mass estimate converges to the true mass"] == "holds"
    assert by_claim["The paper's literal equations (10)/(15) on the true plant"] == "does not hold"


@pytest.mark.unit
@pytest.mark.slow
def test_the_command_regenerates_page_data_and_figures(tmp_path: Path) -> None:
    assert paper_page.main(["--docs", str(tmp_path), "--duration", "1.5"]) == 0
    data = json.loads((tmp_path / "paper_data.json").read_text())
    assert data["duration_s"] == 1.5
    _check_page_against_data((tmp_path / "paper.md").read_text(), data)
    for name in data["figures"]:
        assert (tmp_path / "paper" / name).is_file(), name
    assert "literal_law_z.png" in data["figures"]
    # the literal law drops the object within 0.4 s (finding B)
    assert data["literal"]["fell"] and data["literal"]["z_drop_m"] > paper_page.FALL_M


@pytest.mark.unit
def test_too_short_a_duration_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert paper_page.main(["--docs", "/nonexistent", "--duration", "0.5"]) == 2
    assert "--duration 0.5 must exceed" in capsys.readouterr().err
