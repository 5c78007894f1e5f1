"""The launcher's pure part: command lines, --only, parameter checks (no process is started)."""

from __future__ import annotations

from pathlib import Path

import pytest
from coop_stewart_sim.nodes.graph import (
    PARAMETERS,
    derived_topics,
    expected_publishers,
    expected_subscribers,
    lockstep_nodes,
    recorded_topics,
    role_of,
    wiring,
)
from coop_stewart_sim.scenario import ScenarioError
from coop_stewart_sim.topics import run_topics
from coop_tools.launcher import (
    LaunchError,
    RunOptions,
    build_commands,
    compose_commands,
    deployment_groups,
    describe_exit,
    node_command,
    parse_groups,
    parse_only,
    run,
)

PLATFORMS = ["platform1", "platform2"]
SCN = Path("/x/scenarios/paper.yaml")
BAG = Path("/tmp/out/bag")
PY = "/venv/bin/python"


def _params(argv: tuple[str, ...]) -> dict[str, str]:
    out = {}
    for i, a in enumerate(argv):
        if a == "-p":
            key, value = argv[i + 1].split(":=", 1)
            out[key] = value
    return out


@pytest.mark.unit
def test_every_node_gets_a_command_recorder_first_object_world_last() -> None:
    cmds = build_commands(RunOptions(), SCN, PLATFORMS, BAG, PY)
    names = [c.name for c in cmds]
    assert names[0] == "recorder" and names[-1] == "object_world"
    assert sorted(names) == sorted(["recorder", *lockstep_nodes(PLATFORMS)])
    by_name = {c.name: c for c in cmds}
    p2 = by_name["platform2"].argv
    assert p2[:3] == (PY, "-m", "coop_stewart_sim.nodes.platform_node")
    assert "__node:=platform2" in p2
    assert _params(p2)["platform_index"] == "2"
    assert _params(p2)["scenario_file"] == f"'{SCN}'"
    assert by_name["recorder"].argv[2] == "coop_tools.recorder"
    assert _params(by_name["recorder"].argv)["bag_path"] == f"'{BAG}'"
    assert by_name["position_controller"].argv[2] == (
        "coop_stewart_control.nodes.position_controller_node"
    )


@pytest.mark.unit
def test_options_reach_the_nodes_as_typed_parameters() -> None:
    opts = RunOptions(
        duration_s=2,
        law="distributed",
        storage="sqlite3",
        real_time=1.0,
        step_timeout_s=3,
        wait_for=("observer",),
    )
    cmds = {c.name: _params(c.argv) for c in build_commands(opts, SCN, PLATFORMS, BAG, PY)}
    assert cmds["object_world"]["real_time_factor"] == "1.0"
    assert cmds["object_world"]["wait_for"] == "'observer'"
    assert cmds["object_world"]["duration_s"] == "2.0"  # a double, not the integer 2
    assert cmds["position_controller"]["law"] == "'distributed'"
    assert cmds["recorder"]["storage"] == "'sqlite3'"
    assert cmds["coordinator"]["step_timeout_s"] == "3.0"
    assert cmds["coordinator"]["record"] == "true"
    assert "law" not in cmds["coordinator"]


@pytest.mark.unit
def test_three_platforms_are_named_from_the_scenario() -> None:
    names = ["platform1", "platform2", "platform3"]
    cmds = build_commands(RunOptions(), SCN, names, BAG, PY)
    idx = {c.name: _params(c.argv).get("platform_index") for c in cmds}
    assert idx["platform3"] == "3" and idx["platform1"] == "1"


@pytest.mark.unit
def test_only_starts_a_subset_in_run_order() -> None:
    only = parse_only("object_world, platform1,recorder", PLATFORMS)
    assert only == ("recorder", "object_world", "platform1")
    cmds = build_commands(RunOptions(only=only), SCN, PLATFORMS, BAG, PY)
    assert [c.name for c in cmds] == ["recorder", "platform1", "object_world"]


@pytest.mark.unit
@pytest.mark.parametrize("text", ["platfrom1", "object_world,platform3", "coordinator,plant"])
def test_only_rejects_unknown_names(text: str) -> None:
    with pytest.raises(LaunchError, match="unknown node"):
        parse_only(text, PLATFORMS)


@pytest.mark.unit
def test_only_rejects_empty() -> None:
    with pytest.raises(LaunchError, match="no node name"):
        parse_only(" , ", PLATFORMS)


@pytest.mark.unit
def test_undeclared_or_bad_parameters_are_rejected_before_start() -> None:
    with pytest.raises(LaunchError, match="undeclared parameter 'platfrom_index'"):
        node_command("platform1", "platform", {"platfrom_index": 1}, PY)
    with pytest.raises(LaunchError, match="platform_index: 0 < minimum 1"):
        node_command("platform1", "platform", {"platform_index": 0}, PY)
    with pytest.raises(LaunchError, match="is not a double"):
        node_command("object_world", "object_world", {"real_time_factor": "fast"}, PY)
    with pytest.raises(LaunchError, match="not one of"):
        node_command("recorder", "recorder", {"storage": "rosbag1"}, PY)
    with pytest.raises(ValueError, match="unknown node 'plant'"):
        role_of("plant", PLATFORMS)


@pytest.mark.unit
def test_unknown_node_in_only_fails_before_any_process(tmp_path: Path) -> None:
    with pytest.raises(LaunchError):
        run(RunOptions(only=("nobody",), out=tmp_path), echo=lambda s: None)
    assert not (tmp_path / "logs").exists()


@pytest.mark.unit
def test_bad_scenario_fails_before_any_process(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("extends: paper\nduratoin_s: 1.0\n")
    with pytest.raises(ScenarioError, match="duratoin_s"):
        run(RunOptions(scenario=str(bad), out=tmp_path / "out"), echo=lambda s: None)
    assert not (tmp_path / "out").exists()


@pytest.mark.unit
def test_every_role_declares_the_common_parameters_once() -> None:
    for role, specs in PARAMETERS.items():
        names = [s.name for s in specs]
        assert len(names) == len(set(names)), role
        assert {"scenario_file", "duration_s", "step_timeout_s"} <= set(names), role
        assert all(s.description for s in specs), role


@pytest.mark.unit
def test_wiring_every_input_has_a_publisher_and_counts_include_the_recorder() -> None:
    g = wiring(PLATFORMS)
    for name, w in g.items():
        for topic in w.subscribes:
            assert expected_publishers(g, topic) == 1, (name, topic)
    assert expected_subscribers(g, "/object/state", record=True) == 5  # 2 ctrl, 2 plants, rec
    assert expected_subscribers(g, "/object/state", record=False) == 4
    # the nodes' clocks follow the steps, and the bag's /clock is derived from the steps: no
    # one reads /clock in a run (object_world publishes it for tools and users' own nodes)
    assert expected_subscribers(g, "/clock", record=True) == 0
    assert expected_subscribers(g, "/clock", record=False) == 0
    assert "/clock" not in recorded_topics(g)
    assert "/clock" in derived_topics(g) and "/clock" in g["object_world"].publishes
    # every topic of the bag is recorded or derived, once
    both = [*recorded_topics(g), *derived_topics(g)]
    assert sorted(both) == sorted(run_topics(PLATFORMS)) and len(set(both)) == len(both)
    # every platform and the three control nodes report their monitors
    assert expected_publishers(g, "/diagnostics") == 2 + 3


@pytest.mark.unit
def test_describe_exit() -> None:
    assert describe_exit(-9) == "killed by SIGKILL"
    assert "FAULT" in describe_exit(1)
    assert "finished" in describe_exit(0)


@pytest.mark.unit
def test_stall_root_follows_the_waits_to_the_node_that_stopped_first() -> None:
    from coop_tools.launcher import stall_root

    # coordinator froze: the platforms wait for it, object_world for the platforms, the
    # controllers for object_world (the first deadline to fire may be any of them).
    waits = {
        "platform1": ["coordinator"],
        "platform2": ["coordinator"],
        "object_world": ["platform1", "platform2"],
        "position_controller": ["object_world"],
    }
    root, chain = stall_root(waits)  # type: ignore[misc]
    assert root == "coordinator"
    assert chain == ["platform1", "object_world", "position_controller"]
    # Only the farthest waiter has fired yet: the root is still named from its wait.
    assert stall_root({"internal_force_controller": ["object_world"]}) == (
        "object_world",
        ["internal_force_controller"],
    )
    assert stall_root({"a": ["b"], "b": ["a"]}) is None  # a cycle names nobody
    assert stall_root({}) is None


@pytest.mark.unit
def test_compose_puts_every_node_in_one_container_with_its_own_ros_args() -> None:
    import json

    from coop_tools.container import parse_member

    cmds = build_commands(RunOptions(), SCN, PLATFORMS, BAG, PY)
    names = [c.name for c in cmds]
    groups = deployment_groups(RunOptions(compose=True), names, {})
    assert groups == (tuple(names),)
    logs = Path("/tmp/out/logs")
    (box,) = compose_commands(cmds, groups, PY, logs)
    assert box.name == "container" and box.role == "container" and box.holds_recorder()
    assert box.argv[:3] == (PY, "-m", "coop_tools.container")
    assert [m.name for m in box.members] == names
    specs = [parse_member(box.argv[i + 1]) for i, a in enumerate(box.argv) if a == "--node"]
    by_name = {c.name: c for c in cmds}
    for spec in specs:  # the same name and parameters as the node's own process gets
        assert spec.args == by_name[spec.name].ros_args()
        assert spec.role == by_name[spec.name].role
    assert json.dumps(list(specs[0].args))  # round-trips as JSON
    assert box.argv[box.argv.index("--codes") + 1] == str(logs / "container.codes.json")


@pytest.mark.unit
def test_groups_compose_chosen_sets_and_the_rest_keep_their_processes() -> None:
    cmds = build_commands(RunOptions(), SCN, PLATFORMS, BAG, PY)
    groups = parse_groups(
        ["coordinator,position_controller,internal_force_controller", "platform1,platform2"],
        PLATFORMS,
    )
    out = compose_commands(cmds, groups, PY, Path("/l"))
    assert [c.name for c in out] == ["recorder", "container2", "container1", "object_world"]
    by_name = {c.name: c for c in out}
    assert [m.name for m in by_name["container1"].members] == [
        "position_controller", "internal_force_controller", "coordinator"
    ]  # fmt: skip
    assert not by_name["container1"].holds_recorder()
    with pytest.raises(LaunchError, match="more than one group"):
        parse_groups(["platform1,coordinator", "coordinator"], PLATFORMS)
    with pytest.raises(LaunchError, match="unknown"):
        parse_groups(["platform9"], PLATFORMS)
    with pytest.raises(LaunchError, match="--compose"):
        deployment_groups(RunOptions(compose=True, groups=groups), [c.name for c in cmds], {})


@pytest.mark.unit
def test_a_killed_node_keeps_its_own_process_when_composed() -> None:
    cmds = build_commands(RunOptions(), SCN, PLATFORMS, BAG, PY, kills={"platform2": 40})
    names = [c.name for c in cmds]
    groups = deployment_groups(RunOptions(compose=True), names, {"platform2": 40})
    out = compose_commands(cmds, groups, PY, Path("/l"))
    assert [c.name for c in out] == ["container", "platform2"]
    assert "platform2" not in [m.name for m in out[0].members]


@pytest.mark.unit
def test_container_exit_code_is_its_worst_member() -> None:
    from coop_tools.container import container_code

    assert container_code({"a": 0, "b": 0}) == 0
    assert container_code({"a": 3, "b": 1, "c": 0}) == 1
    assert container_code({"a": 3, "b": 4}) == 4
    assert container_code({"a": 3, "b": 130}) == 130
    assert container_code({"a": 3}) == 3


@pytest.mark.unit
def test_container_routes_each_members_lines_to_its_own_log() -> None:
    import io

    from coop_tools.container import _LogRouter

    out, a, b = io.StringIO(), io.StringIO(), io.StringIO()
    router = _LogRouter(out, {"platform1": a, "recorder": b})
    router.write("coop platform1: FAULT: no /platform1/command step 3 within 2 s\ncoop rec")
    router.write("order: bag closed\nTraceback (most recent call last):\ncoop other: x\n")
    assert a.getvalue() == "coop platform1: FAULT: no /platform1/command step 3 within 2 s\n"
    assert b.getvalue() == "coop recorder: bag closed\n"  # a line written in two parts
    assert out.getvalue().count("\n") == 4  # the process's own output keeps every line


_ECHO_AFTER_THE_READER_LEFT = """
import sys
from pathlib import Path
from coop_tools.workspace import echo
echo("first line")
sys.stdin.readline()  # the test has closed the pipe's read end by now
for k in range(3):
    echo(f"line {k}")  # into a pipe nobody reads: EPIPE, and SIGPIPE is ignored by Python
Path(sys.argv[1]).write_text("went on")
"""


def _after_the_reader_left(script: str, *args: str) -> tuple[int, str]:
    """Run ``script`` with its stdout on a pipe: read its first line (``first line``), close
    the pipe's read end, then let it go on (a line on its stdin). Its exit code and stderr."""
    import os
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-c", script, *args],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        env=dict(os.environ),
    )  # fmt: skip
    assert proc.stdout is not None and proc.stdin is not None and proc.stderr is not None
    assert proc.stdout.readline() == b"first line\n"
    proc.stdout.close()
    proc.stdin.write(b"go\n")
    proc.stdin.close()
    code = proc.wait(timeout=60)
    return code, proc.stderr.read().decode()


def test_the_run_goes_on_when_the_reader_of_its_stdout_goes_away(tmp_path: Path) -> None:
    """``scripts/coop run | head -1``: what the run says after the reader left is dropped, and
    it goes on to write its outputs (before, the first line after raised BrokenPipeError and
    the run ended with no metrics)."""
    done = tmp_path / "done"
    code, err = _after_the_reader_left(_ECHO_AFTER_THE_READER_LEFT, str(done))
    assert code == 0, err
    assert done.read_text() == "went on"


_LIVE_TOOL_AFTER_THE_READER_LEFT = """
import sys
from coop_tools import live

def topics(_args):
    print("first line", flush=True)
    sys.stdin.readline()  # the test has closed the pipe's read end by now
    for k in range(3):
        print(f"line {k}", flush=True)
    return 3

live.TOOLS["topics"] = topics
sys.exit(live.main(["topics"]))
"""


def test_a_live_tool_ends_quietly_when_the_reader_of_its_stdout_goes_away() -> None:
    """``scripts/coop echo /object/pose | head``: the tool ends with exit 0 and says nothing
    more (before, a BrokenPipeError traceback and exit 1)."""
    code, err = _after_the_reader_left(_LIVE_TOOL_AFTER_THE_READER_LEFT)
    assert (code, err) == (0, ""), err
