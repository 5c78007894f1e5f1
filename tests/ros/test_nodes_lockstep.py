"""The multi-process system agrees with the embedded simulation, and its protocol holds.

The run goes through the launcher as a library (every node its own process, recorder on); the
bag it records is read back and compared, step by step, with ``coop_tools.sim.simulate`` of the
same scenario: the two call the same core functions in the same order, so they agree to
round-off.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from coop_stewart_sim.nodes.graph import lockstep_nodes
from coop_stewart_sim.scenario import load_scenario
from coop_tools import bag
from coop_tools.launcher import RunOptions, run
from coop_tools.sim import simulate

DURATION_S = 0.3
TOL = 1e-9
COMPARED = [
    "p_W", "q_WO", "v_W", "w_W", "acc_W", "p_d_W", "q_d_WO", "F_e", "F_int", "wrench_cmd",
    "theta_hat", "leg_length", "leg_velocity", "leg_force", "leg_motion", "leg_internal",
    "saturated", "cond_H", "contrib_inertia", "contrib_bias", "v_cmd", "int_ref", "int_meas",
    "int_out",
]  # fmt: skip


@pytest.mark.ros
@pytest.mark.parametrize(
    "deployment",
    [
        {},
        {"compose": True},
        {"compose": True, "intra_process": False},
        {"groups": (("position_controller", "internal_force_controller", "coordinator"),
                    ("object_world", "platform1", "platform2", "recorder"))},
    ],
    ids=["processes", "composed", "composed-dds", "two-containers"],
)  # fmt: skip
def test_multi_process_run_matches_embedded_simulation(
    tmp_path: Path, deployment: dict[str, Any], same_diagnostics: Any
) -> None:
    # Both deployments: one process per node, and every node (recorder included) composed in
    # one process on one executor (--compose), its nodes talking intra-process (the default)
    # or through DDS; and two containers (--group), intra-process inside each, DDS between.
    res = run(
        RunOptions(
            scenario="paper", duration_s=DURATION_S, out=tmp_path, report=False, **deployment
        ),
        echo=lambda s: None,
    )
    assert res.exit_code == 0, res.failure
    steps = round(DURATION_S * 1000)
    counts = bag.message_counts(res.bag)  # type: ignore[arg-type]
    per_step = {
        t: n
        for t, n in counts.items()
        if t not in ("/diagnostics", "/run_status", "/run_info", "/scene", "/tf", "/tf_static")
    }
    assert set(per_step.values()) == {steps}, per_step  # nothing lost, nothing doubled
    got = bag.read_bag(res.bag)  # type: ignore[arg-type]
    assert got.info.mode == "ros" and got.n_steps == steps
    published: list[tuple[int, str, Any]] = []
    ref, outcome = simulate(
        load_scenario("paper").with_overrides(duration_s=DURATION_S),
        on_diagnostics=lambda k, node, events: published.append((k, node, events)),
    )
    assert outcome.state == "FINISHED" and ref.n_steps == steps
    # /diagnostics: what every node published, the embedded loop judges each role's share the
    # same way at the same steps (every 100, the last)
    steps_published = same_diagnostics(res.bag, published)
    assert steps_published == {0, 100, 200, steps - 1}
    for name in COMPARED:
        a = np.asarray(getattr(got, name), dtype=float)
        b = np.asarray(getattr(ref, name), dtype=float)
        if name == "acc_W":  # the last step's acceleration is in no message
            a, b = a[:-1], b[:-1]
        err = float(np.max(np.abs(a - b)))
        assert err <= TOL, f"{name}: max |ros - embedded| = {err:.3e} > {TOL}"
    assert (tmp_path / "metrics.json").is_file()
    assert sorted(res.exit_codes) == sorted(
        ["recorder", *lockstep_nodes(["platform1", "platform2"])]
    )
    assert set(res.exit_codes.values()) == {0}, res.exit_codes
    for name in res.exit_codes:  # each node's own log, in either deployment
        assert (tmp_path / "logs" / f"{name}.log").stat().st_size > 0, name


@pytest.mark.ros
def test_missing_node_is_a_named_discovery_fault(tmp_path: Path) -> None:
    # Everything but platform2: its peers give up at their discovery deadline and say what is
    # missing (object_world: no RunStatus from platform2; coordinator: no subscriber of
    # /platform2/command); the launcher reports the first of them and stops the rest. The
    # deadline leaves the others time to come up on two loaded cores: at 8 s, in a suite run,
    # the recorder had not subscribed yet once, and platform1 gave up first, for it.
    only = ("recorder", "object_world", "platform1", "position_controller",
            "internal_force_controller", "coordinator")  # fmt: skip
    res = run(
        RunOptions(scenario="paper", duration_s=0.05, out=tmp_path, only=only, report=False,
                   discovery_timeout_s=15.0, step_timeout_s=1.0),
        echo=lambda s: None,
    )  # fmt: skip
    assert res.exit_code != 0
    assert "discovery not complete within 15 s" in res.failure, res.failure
    assert "platform2" in res.failure, res.failure
    assert any(code == 1 for code in res.exit_codes.values()), res.exit_codes
