"""Closed-loop expectations on short runs of the embedded simulation (PHYSICS.md 6.8, 6.9).

Oracles: the desired path itself (tracking), the scenario's true parameters (adaptation), the
internal subspace (distributed mode leaves no internal error with exact parameters), and the
stroke limits of the scenario.
"""

from __future__ import annotations

import numpy as np
import pytest
from coop_stewart_sim.scenario import Scenario, load_scenario
from coop_tools.sim import simulate

THETA_TRUE_PAPER = [200.0, 38.0, 0.0, 0.0, 17.0, 0.0, 54.0]  # PHYSICS.md finding L / eq. 36


def _exact(scn: Scenario, law: str) -> Scenario:
    return scn.with_overrides(
        **{
            "control.law": law,
            "control.adaptation.theta_initial": THETA_TRUE_PAPER,
            "control.adaptation.law": "none",
        }
    )


def _pos_err(series) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.linalg.norm(series.p_W - series.p_d_W, axis=1)


@pytest.mark.unit
@pytest.mark.slow
@pytest.mark.parametrize("law", ["paper", "distributed"])
def test_exact_parameters_track_the_path(law: str) -> None:
    scn = _exact(load_scenario("paper"), law)
    series, out = simulate(scn, steps=2500)
    assert out.state == "FINISHED", out.message
    e = _pos_err(series)
    # the scenario's initial offset (+10 mm in x, -20 mm in z)
    assert e[0] == pytest.approx(np.linalg.norm(scn.initial.position_offset_W_m), abs=1e-12)
    # (s + 5)^2 error dynamics: after 2.5 s the transient is (1 + 12.5) e^-12.5 ~ 5e-5 of e[0]
    # (1e-6 m); what is left is the first-order discretisation error of the 1 kHz loop,
    # about 0.2 v dt (0.1 mm at 0.5 m/s): test_tracking_error_vanishes_with_the_step checks it.
    assert e[-1] < 1.5e-4
    assert e[-1] < 0.01 * e[0]


@pytest.mark.unit
@pytest.mark.slow
def test_tracking_error_vanishes_with_the_step() -> None:
    """Exact parameters give e -> 0 (PHYSICS.md 6.9): the residual is O(dt), halving with dt."""
    residual = {}
    for rate in (1000.0, 2000.0):
        scn = _exact(load_scenario("paper"), "paper").with_overrides(
            **{"control.rate_hz": rate, "duration_s": 2.5}
        )
        series, out = simulate(scn)
        assert out.state == "FINISHED", out.message
        residual[rate] = _pos_err(series)[-1]
    ratio = residual[1000.0] / residual[2000.0]
    assert ratio == pytest.approx(2.0, rel=0.05), residual


@pytest.mark.unit
@pytest.mark.slow
def test_internal_error_zero_in_distributed_bounded_in_paper_mode() -> None:
    base = load_scenario("paper")
    err = {}
    for law in ("paper", "distributed"):
        series, out = simulate(_exact(base, law), steps=3000)
        assert out.state == "FINISHED", out.message
        # e_f = P F_e - P F_int_d at the same state: independent of the controller's bookkeeping.
        e_f = series.F_int - series.int_ref
        err[law] = np.abs(e_f[-1000:]).max()
    assert err["distributed"] < 1e-6, err
    assert 1e-3 < err["paper"] < 1e3, err  # bounded, not zero (PHYSICS.md finding I)


@pytest.mark.unit
def test_literal_paper_law_drops_the_object_corrected_law_holds_it() -> None:
    scn = load_scenario("paper").with_overrides(**{"initial.position_offset_W_m": [0.0, 0.0, 0.0]})
    steps = 400
    good, out_good = simulate(scn, steps=steps)
    bad, out_bad = simulate(scn, law="paper_literal", steps=steps)
    assert out_good.state == "FINISHED"
    z_drop_good = good.p_d_W[-1, 2] - good.p_W[-1, 2]
    z_drop_bad = bad.p_d_W[bad.n_steps - 1, 2] - bad.p_W[bad.n_steps - 1, 2]
    assert abs(z_drop_good) < 0.01
    # The sign error subtracts the object's weight: within 0.4 s it has fallen by decimetres
    # (or the plant left the workspace and the run stopped with a fault).
    assert out_bad.state == "FAULT" or z_drop_bad > 0.2, (out_bad, z_drop_bad)


@pytest.mark.unit
@pytest.mark.slow
def test_mass_estimate_converges_inertia_stays_on_the_paper_path() -> None:
    scn = load_scenario("paper").with_overrides(
        **{"control.adaptation.gains": [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]}
    )
    series, out = simulate(scn, steps=3000)
    assert out.state == "FINISHED", out.message
    th = series.theta_hat
    assert abs(th[-1, 0] - 200.0) / 200.0 < 0.005
    # R_d = I: the inertia is not excited (finding M): it stays near its projected start.
    assert np.abs(th[-1, 1:] - th[1, 1:]).max() < 0.5
    tracking = _pos_err(series)
    assert tracking[-500:].max() < 1e-3


@pytest.mark.unit
@pytest.mark.slow
def test_legs_stay_inside_stroke_and_h_well_conditioned() -> None:
    scn = load_scenario("paper")
    series, out = simulate(scn, steps=2000)
    assert out.state == "FINISHED", out.message
    hx = scn.hexapod
    assert series.leg_length.min() > hx.leg_min_m
    assert series.leg_length.max() < hx.leg_max_m
    assert series.cond_H.max() < hx.cond_max
    assert np.isfinite(series.leg_force).all()
    # Leg forces are not all alike (the sign error would make them nearly equal: PHYSICS 5).
    assert series.leg_force[-1].std() > 50.0


@pytest.mark.unit
@pytest.mark.slow
def test_three_platforms_track() -> None:
    scn = load_scenario("tri")
    series, out = simulate(scn, steps=2500)
    assert out.state == "FINISHED", out.message
    assert series.F_e.shape[1] == 3
    e = _pos_err(series)
    assert e[-1] < 0.5 * e[0]
    assert series.leg_length.min() > scn.hexapod.leg_min_m
