"""Both kinds of bag hold the 3D scene: ``scripts/coop run`` and ``scripts/coop sim``.

Each CLI is run as a subprocess; the /scene markers are decoded from its bag and every leg is
checked against the plant's inverse kinematics to 1e-9 m (tests/unit/scene_oracle.py).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from coop_stewart_sim.scenario import load_scenario
from coop_tools import bag
from coop_tools.workspace import ROOT
from unit.scene_oracle import check_scene_legs

from .test_run_cli import marker  # noqa: F401  (fixture: no process left behind)

COOP = ROOT / "scripts" / "coop"
DURATION_S = 0.2
DEADLINE_S = 180.0


def _coop(command: str, out: Path, *args: str) -> None:
    cmd = [sys.executable, str(COOP), command, "--duration", str(DURATION_S), "--out", str(out)]
    r = subprocess.run(
        [*cmd, "--no-report", *args],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
        check=False,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def _check(path: Path) -> None:
    n = check_scene_legs(path, load_scenario("paper"))
    assert n >= 30 * DURATION_S + 1
    counts = bag.message_counts(path)
    assert counts["/tf"] == n and counts["/tf_static"] == 1


@pytest.mark.e2e
def test_run_bag_holds_the_scene(tmp_path: Path, marker: str) -> None:  # noqa: F811
    _coop("run", tmp_path, "--storage", "mcap")
    _check(tmp_path / "bag")


@pytest.mark.e2e
def test_sim_bag_holds_the_scene(tmp_path: Path) -> None:
    # the other storage (tests/unit/test_scene.py writes both from the same series)
    _coop("sim", tmp_path, "--storage", "sqlite3")
    _check(tmp_path / "bag")
