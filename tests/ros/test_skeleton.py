"""The bench's yardstick: the bare lockstep of the run's graph completes every step."""

from __future__ import annotations

import os

import pytest
from coop_stewart_sim.nodes import graph
from coop_tools import skeleton

STEPS = 120


@pytest.mark.ros
@pytest.mark.parametrize("platforms", [["platform1", "platform2"], ["p1", "p2", "p3"]])
def test_composed_skeleton_runs_every_node_through_every_step(platforms: list[str]) -> None:
    res = skeleton.run_composed(platforms, STEPS, record=True, env=dict(os.environ))
    # every lockstep node of the graph, and the raw recorder (which counts /object/state), took part
    assert res["steps"] == {n: STEPS for n in [*graph.lockstep_nodes(platforms), "recorder"]}
    assert res["steps_per_s"] > 0.0


@pytest.mark.ros
def test_skeleton_in_processes_runs_every_step() -> None:
    platforms = ["platform1", "platform2"]
    res = skeleton.run_processes(platforms, STEPS, record=True, env=dict(os.environ))
    assert res["steps"] == {"object_world": STEPS}
    # each other process ended on its own after its last step (exit 0 = all steps seen)
    assert res["exit_codes"] == {n: 0 for n in [*graph.lockstep_nodes(platforms)[1:], "recorder"]}


@pytest.mark.ros
def test_skeleton_refuses_to_run_without_a_discovery_range() -> None:
    env = {k: v for k, v in os.environ.items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}
    with pytest.raises(RuntimeError, match="ROS_AUTOMATIC_DISCOVERY_RANGE"):
        skeleton.run_composed(["platform1", "platform2"], STEPS, record=False, env=env)
