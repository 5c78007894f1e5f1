"""The one environment helper every subcommand, test and CI uses."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from coop_tools.workspace import (
    DOMAIN_CHOSEN,
    DOMAIN_ID_MAX,
    DOMAIN_IDS,
    ROOT,
    SetupError,
    coop_environment,
    domain_in_use,
    free_domain_id,
)


@pytest.mark.unit
def test_discovery_range_defaults_to_localhost() -> None:
    env = coop_environment({"PATH": "/usr/bin"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


@pytest.mark.unit
def test_discovery_range_respects_an_explicit_choice() -> None:
    env = coop_environment({"PATH": "/usr/bin", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


@pytest.mark.unit
def test_domain_id_given_kept_or_drawn() -> None:
    assert coop_environment({}, domain_id=7)["ROS_DOMAIN_ID"] == "7"
    assert coop_environment({"ROS_DOMAIN_ID": "42"})["ROS_DOMAIN_ID"] == "42"
    drawn = {int(coop_environment({})["ROS_DOMAIN_ID"]) for _ in range(50)}
    assert all(d in DOMAIN_IDS for d in drawn)
    assert len(drawn) > 1
    assert coop_environment({})[DOMAIN_CHOSEN] == "1"
    assert DOMAIN_CHOSEN not in coop_environment({}, domain_id=7)
    # the whole valid range (0..232) without 0 and the ephemeral-port span 102..214
    assert DOMAIN_IDS[0] == 1 and DOMAIN_IDS[-1] == DOMAIN_ID_MAX == 232
    assert 101 in DOMAIN_IDS and 215 in DOMAIN_IDS and 150 not in DOMAIN_IDS


@pytest.mark.unit
def test_a_domain_with_a_participant_is_seen_and_not_chosen(spare_domain: int) -> None:
    import socket

    # Hold the discovery unicast port of participant 3 of some free domain, as Fast DDS would
    # (none of the test session's: a worker's run there could need that port).
    d = spare_domain
    port = 7400 + 250 * d + 10 + 2 * 3
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", port))
        assert domain_in_use(d)
        others = [x for x in DOMAIN_IDS if x != d]
        with pytest.raises(SetupError, match="in use"):  # d is the only one left: taken
            free_domain_id(exclude=others)
    assert not domain_in_use(d)


@pytest.mark.unit
def test_overlay_and_venv_on_paths() -> None:
    env = coop_environment({"PATH": "/usr/bin"})
    assert env["PATH"].split(":")[0] == str(ROOT / ".venv" / "bin")
    pp = env["PYTHONPATH"].split(":")
    assert str(ROOT / "install/lib/python3.11/site-packages") in pp
    assert str(ROOT / "scripts") in pp
    assert str(ROOT / "install") in env["AMENT_PREFIX_PATH"].split(":")


@pytest.mark.unit
def test_processes_started_by_coop_see_localhost() -> None:
    # The environment a child actually receives, read back from inside the child.
    env = coop_environment({"PATH": "/usr/bin:/bin"})
    code = "import os; print(os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'])"
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.stdout.strip() == "LOCALHOST", out.stderr


@pytest.mark.unit
def test_help_lists_commands() -> None:
    out = subprocess.run(
        [sys.executable, str(Path(ROOT, "scripts", "coop")), "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0
    for cmd in ("setup", "test"):
        assert f"  {cmd} " in out.stdout
