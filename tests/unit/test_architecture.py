"""The numeric core must not depend on ROS: it is importable and testable without rclpy."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CORE_PACKAGES = {
    "coop_stewart_sim.model": ROOT / "src/coop_stewart_sim/coop_stewart_sim/model",
    "coop_stewart_control.core": ROOT / "src/coop_stewart_control/coop_stewart_control/core",
}


def _core_modules() -> list[str]:
    mods = []
    for pkg, path in CORE_PACKAGES.items():
        mods.append(pkg)
        mods += [f"{pkg}.{m.name}" for m in pkgutil.iter_modules([str(path)])]
    return mods


@pytest.mark.unit
def test_core_has_modules() -> None:
    # Guard against the next test passing vacuously on an empty core.
    assert len(_core_modules()) >= 6


@pytest.mark.unit
def test_core_imports_without_rclpy() -> None:
    mods = _core_modules()
    code = (
        "import sys, importlib\n"
        "sys.modules['rclpy'] = None  # any import of rclpy now raises ImportError\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        "roots = ('rclpy', 'rosidl_runtime_py')\n"
        "loaded = [k for k, v in sys.modules.items() if v is not None]\n"
        "bad = sorted(k for k in loaded if k.split('.')[0] in roots)\n"
        "print('LOADED', bad)\n"
    )
    src = [str(ROOT / "src/coop_stewart_sim"), str(ROOT / "src/coop_stewart_control")]
    env = {"PYTHONPATH": ":".join(src), "PATH": "/usr/bin:/bin"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "LOADED []" in out.stdout, out.stdout
