"""Faults of the scenario in the multi-process run: the same behaviour as the embedded loop.

The launcher runs as a library (every node its own process, recorder on), the bag is read back
and compared with ``coop_tools.sim.simulate`` of the same scenario. Every process started here
carries the marker of ``test_run_cli``; none may be left afterwards.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from coop_stewart_sim.scenario import load_scenario
from coop_tools import bag
from coop_tools.launcher import RunOptions, run
from coop_tools.sim import simulate

from .test_run_cli import marker  # noqa: F401  (fixture)

pytestmark = [pytest.mark.e2e, pytest.mark.usefixtures("marker")]
TOL = 1e-9
COMPARED = [
    "p_W", "q_WO", "v_W", "w_W", "p_d_W", "q_d_WO", "F_e", "F_int", "wrench_cmd", "theta_hat",
    "leg_length", "leg_velocity", "leg_force", "leg_motion", "leg_internal", "saturated",
    "cond_H", "contrib_inertia", "contrib_bias", "v_cmd", "int_ref", "int_meas", "int_out",
]  # fmt: skip
ALL_FAULTS = """\
extends: paper
name: faults_all_short
duration_s: 0.3
faults:
  - ft_sensor: {at_s: 0.05, noise_std: [5.0, 5.0, 5.0, 1.0, 1.0, 1.0],
                bias: [10.0, 0.0, 0.0, 0.0, 0.0, 2.0], seed: 7}
  - payload: {at_s: 0.1, mass_kg: 240.0}
  - grasp_offset: {at_s: 0.12, platform: platform1, offset_O_m: [0.01, 0.0, 0.0]}
  - drop: {at_s: 0.15, steps: 5}
  - delay: {at_s: 0.2, steps: 3, duration_s: 0.05}
"""
KILL = """\
extends: paper
name: faults_kill_short
duration_s: 0.3
faults:
  - kill: {node: position_controller, at_s: 0.1}
"""


def _scenario(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    return path


def _compare(got: object, ref: object, n: int, skip: tuple[str, ...] = ()) -> None:
    for name in (c for c in COMPARED if c not in skip):
        a = np.asarray(getattr(got, name), dtype=float)[:n]
        b = np.asarray(getattr(ref, name), dtype=float)[:n]
        err = float(np.max(np.abs(a - b)))
        assert err <= TOL, f"{name}: max |ros - embedded| = {err:.3e} > {TOL}"


def test_faults_match_the_embedded_loop(tmp_path: Path) -> None:
    # F/T noise and bias, payload step, grasp offset, dropped and delayed wrenches: one run.
    scn_file = _scenario(tmp_path, ALL_FAULTS)
    res = run(
        RunOptions(scenario=str(scn_file), out=tmp_path / "run", report=False),
        echo=lambda s: None,
    )
    assert res.exit_code == 0, res.failure
    got = bag.read_bag(res.bag)  # type: ignore[arg-type]
    ref, outcome = simulate(load_scenario(scn_file))
    assert outcome.state == "FINISHED", outcome.message
    assert got.n_steps == ref.n_steps == 300
    assert outcome.messages_dropped == 5
    # F_int (/<p>/internal_wrench) is P F_e with the true grasp geometry in both runs, also
    # after the grasp offset (step 120) moved the controllers' model of the grasp
    _compare(got, ref, ref.n_steps)
    # The true object's mass on /object/inertia_true steps from 200 to 240 kg at step 100.
    masses = {m.header.stamp.nanosec // 1_000_000: m.inertia.m
              for _, m in bag.iter_topic(res.bag, "/object/inertia_true")}  # type: ignore[arg-type]  # fmt: skip
    assert masses[99] == 200.0 and masses[100] == 240.0


@pytest.mark.parametrize("compose", [False, True], ids=["processes", "composed"])
def test_stuck_leg_is_a_controlled_stop_as_in_the_embedded_loop(
    tmp_path: Path, compose: bool, same_diagnostics: Any
) -> None:
    # Composed too: the stopping node ends its peers in the same process cleanly (each with
    # its own exit code) and the recorder there closes a readable bag.
    scn = load_scenario("faults_stuck_leg").with_overrides(duration_s=0.5)
    published: list[tuple[int, str, Any]] = []
    ref, outcome = simulate(scn, on_diagnostics=lambda *d: published.append(d))
    assert outcome.state == "STOPPED" and outcome.stopped_by is not None
    assert outcome.stopped_by.monitor == "actuator_tracking"
    res = run(
        RunOptions(
            scenario="faults_stuck_leg",
            duration_s=0.5,
            out=tmp_path,
            report=False,
            compose=compose,
        ),
        echo=lambda s: None,
    )
    assert res.exit_code == 3, res.failure
    # The launcher names the node and quotes the monitor's message, word for word the
    # embedded outcome's.
    assert res.failure == f"controlled stop by a monitor: platform1: {outcome.message}"
    assert res.exit_codes["platform1"] == 4, res.exit_codes
    if compose:  # its peers in the same process ended by themselves: stopped (3) or finished
        others = {n: c for n, c in res.exit_codes.items() if n != "platform1"}
        assert set(others.values()) <= {0, 3}, res.exit_codes
    got = bag.read_bag(res.bag)  # type: ignore[arg-type]
    assert got.n_steps == outcome.steps_done == ref.n_steps
    _compare(got, ref, ref.n_steps)
    errors = [s for _, m in bag.iter_topic(res.bag, "/diagnostics")  # type: ignore[arg-type]
              for s in m.status if s.level == 2]  # fmt: skip
    assert errors and errors[-1].name == "platform1/platform1", errors
    assert "actuator_tracking" in " ".join(v.key for v in errors[-1].values)
    # the embedded loop's /diagnostics are the nodes', the stopped step's included (it is not
    # a periodic step: only the node that stops publishes it)
    stop = outcome.steps_done
    assert stop % 100 and max(same_diagnostics(res.bag, published)) == stop
    assert {node for k, node, _ in published if k == stop} == {"platform1"}
    statuses = [m for _, m in bag.iter_topic(res.bag, "/run_status")]  # type: ignore[arg-type]
    assert any(m.node == "platform1" and m.message == outcome.message for m in statuses)


@pytest.mark.parametrize("compose", [False, True], ids=["processes", "composed"])
def test_node_kill_is_reported_by_name_and_the_bag_reads(tmp_path: Path, compose: bool) -> None:
    # With --compose the killed node keeps a process of its own (a kill is a real SIGKILL);
    # the others share one.
    scn_file = _scenario(tmp_path, KILL)
    said: list[str] = []
    res = run(
        RunOptions(
            scenario=str(scn_file),
            out=tmp_path / "run",
            report=False,
            step_timeout_s=1.0,
            compose=compose,
        ),
        echo=said.append,
    )
    if compose:
        assert any("position_controller keeps a process of its own" in s for s in said), said
        assert (tmp_path / "run" / "logs" / "container.codes.json").is_file()
    assert res.exit_code == 1
    assert "position_controller died: killed by SIGKILL (fault injection: the scenario's kill " \
        "at step 100)" in res.failure, res.failure  # fmt: skip
    others = {n: c for n, c in res.exit_codes.items() if n != "position_controller"}
    assert all(c >= 0 for c in others.values()), res.exit_codes  # none needed a signal-kill
    got = bag.read_bag(res.bag)  # type: ignore[arg-type]
    assert got.n_steps == 100  # every step before the kill, and nothing after it
