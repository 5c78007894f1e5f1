"""The compiled embedded loop is the Python loop, step for step.

Oracle: the same run with every step in Python (``simulate(compiled=False)``), which calls the
public, checked functions the nodes call (controllers, coordinator, plant, monitors, faults).
The compiled loop (:func:`coop_stewart_control.core._loop.run_steps`) must give the same series
to round-off, the same outcome and message, the same monitor transitions (step, monitor,
level, message), the same monitor step counts and the same dropped messages, and it must have
run most of the steps (else this would compare the Python loop with itself).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from coop_stewart_control.core import _loop as lp
from coop_stewart_sim.scenario import Scenario, load_scenario
from coop_tools import sim
from coop_tools.series import RunSeries

CASES = [
    ("paper", "paper", {}, 1200),
    ("paper", "distributed", {}, 1200),
    ("tri", None, {}, 600),
    ("faults_sensor", None, {}, 1300),  # noise and bias, a drop, a delay
    ("faults_stuck_leg", None, {}, 800),  # stops on actuator_tracking
    ("faults_mass_step", None, {}, 700),  # payload change at 0.5 s
    ("faults_grasp_offset", None, {}, 700),
    # tight bounds: the tracking and internal monitors change level many times (flag)
    (
        "paper",
        "paper",
        {
            "monitors.tracking.position_max_m": 0.012,
            "monitors.tracking.reaction": "flag",
            "monitors.internal_wrench.force_max_N": 150.0,
            "monitors.internal_wrench.moment_max_Nm": 40.0,
        },
        1500,
    ),
]


def _run(scn: Scenario, law: str | None, steps: int, compiled: bool):  # type: ignore[no-untyped-def]
    return sim.simulate(scn, law=law, steps=steps, compiled=compiled)


def _events(outcome: sim.SimOutcome) -> list[tuple[object, ...]]:
    return [(r.step, r.event.monitor, r.event.platform, r.event.level, r.event.message)
            for r in outcome.events]  # fmt: skip


@pytest.mark.unit
@pytest.mark.slow
@pytest.mark.parametrize(("name", "law", "overrides", "steps"), CASES)
def test_compiled_loop_equals_the_python_loop(
    name: str, law: str | None, overrides: dict[str, object], steps: int,
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    scn = load_scenario(name)
    if overrides:
        scn = scn.with_overrides(**overrides)
    ref, ref_out = _run(scn, law, steps, compiled=False)
    compiled_steps = []
    run_steps = lp.run_steps

    def counting(k0: int, *args: object) -> int:
        k = int(run_steps(k0, *args))  # type: ignore[arg-type]
        compiled_steps.append(k - k0)
        return k

    monkeypatch.setattr(lp, "run_steps", counting)
    got, got_out = _run(scn, law, steps, compiled=True)
    assert sum(compiled_steps) >= 0.5 * ref_out.steps_done, compiled_steps
    assert (got_out.state, got_out.message, got_out.steps_done) == (
        ref_out.state, ref_out.message, ref_out.steps_done,
    )  # fmt: skip
    assert _events(got_out) == _events(ref_out)
    assert got_out.monitor_summary == ref_out.monitor_summary
    assert got_out.messages_dropped == ref_out.messages_dropped
    for f in dataclasses.fields(RunSeries):
        if f.name == "info":
            continue
        a = np.asarray(getattr(ref, f.name), dtype=np.float64)
        b = np.asarray(getattr(got, f.name), dtype=np.float64)
        assert a.shape == b.shape, f.name
        scale = max(1.0, float(np.max(np.abs(a)))) if a.size else 1.0
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-11 * scale, err_msg=f.name)
    assert got.info.extra["faults_applied"] == ref.info.extra["faults_applied"]


@pytest.mark.unit
def test_a_run_that_changes_monitor_levels_often_still_runs_compiled() -> None:
    """The tight-bounds case really produces transitions (else it tests nothing new)."""
    scn = load_scenario("paper").with_overrides(**CASES[-1][2])  # type: ignore[arg-type]
    _, out = sim.simulate(scn, steps=CASES[-1][3])
    assert len(out.events) >= 3, [r.as_dict() for r in out.events]


@pytest.mark.unit
@pytest.mark.parametrize("name", ["paper", "faults_sensor"])
def test_a_streamed_run_is_the_held_run_in_blocks(name: str) -> None:
    """``on_block`` hands over every step once, in order, equal to the run held in memory."""
    scn = load_scenario(name)
    whole, out = sim.simulate(scn, steps=1100)
    blocks: list[tuple[int, RunSeries]] = []
    empty, out2 = sim.simulate(
        scn, steps=1100, on_block=lambda b, k0: blocks.append((k0, b)), block_steps=400
    )
    assert empty.n_steps == 0
    assert [(k0, b.n_steps) for k0, b in blocks] == [(0, 400), (400, 400), (800, 300)]
    assert (out2.state, out2.steps_done, len(out2.events)) == (out.state, out.steps_done,
                                                               len(out.events))  # fmt: skip
    for f in dataclasses.fields(RunSeries):
        if f.name == "info":
            continue
        joined = np.concatenate([getattr(b, f.name) for _, b in blocks])
        np.testing.assert_array_equal(joined, getattr(whole, f.name), err_msg=f.name)
