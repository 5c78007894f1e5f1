"""The one environment helper every subcommand, test and CI uses."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from coop_tools.workspace import DOMAIN_ID_MAX, ROOT, coop_environment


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
    assert all(1 <= d <= DOMAIN_ID_MAX for d in drawn)
    assert len(drawn) > 1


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
