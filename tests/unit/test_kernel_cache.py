"""The compiled kernels: compiled once by set-up, loaded (not compiled) by every later process,
and a stale cross-module cache is dropped when a kernel source changes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coop_stewart_sim import kernel_cache


def _fresh_process(*args: str) -> dict[str, int]:
    """The JSON line a new python process with ``args`` prints last."""
    proc = subprocess.run(
        [sys.executable, *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env=dict(os.environ),
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    result: dict[str, int] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.unit
def test_a_fresh_process_loads_every_kernel_from_the_cache() -> None:
    """scripts/coop setup (run before the tests) warmed the cache: a new process running every
    kernel path compiles none of them."""
    result = _fresh_process("-m", "coop_tools.warmup")
    assert result["kernels"] >= 30
    assert result["cache_misses"] == 0, result


NODE_LIKE_CALLS = """
import json
import numpy as np
from coop_stewart_control import build
from coop_stewart_sim import build as plant_build
from coop_stewart_sim.scenario import load_scenario
from coop_tools.warmup import _dispatchers

def ro(a):
    a = np.array(a, dtype=np.float64)
    a.flags.writeable = False
    return a

scn = load_scenario("paper")
world = plant_build.object_world(scn)
plants = plant_build.plants(scn)
pos = build.position_controller(scn)
ifc = build.internal_force_controller(scn)
st = world.state
F_e = ro(np.zeros(12))
pos.step(0.0, st, previous=(st, ro(np.zeros(6)), F_e), dt=1e-3)
ifc.step(st, F_e, 1e-3)
outs = [pl.step(st, ro(np.zeros(12))[6 * i : 6 * i + 6]) for i, pl in enumerate(plants)]
world.step([o.contribution for o in outs])
misses = sum(int(sum(d.stats.cache_misses.values())) for d in _dispatchers())
print(json.dumps({"cache_misses": misses}))
"""


@pytest.mark.unit
def test_the_nodes_calls_with_read_only_messages_compile_nothing() -> None:
    """What a node does with arrays decoded from messages (read-only, views) reaches the
    kernels as the cached signature: no compilation on the first step of a run."""
    assert _fresh_process("-c", NODE_LIKE_CALLS) == {"cache_misses": 0}


@pytest.mark.unit
def test_drop_stale_deletes_a_modules_cache_only_when_a_source_changed(tmp_path: Path) -> None:
    module = tmp_path / "_kernels.py"
    callee = tmp_path / "callee.py"
    module.write_text("x = 1\n")
    callee.write_text("y = 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()

    def cached(name: str) -> Path:
        path = cache / name
        path.write_bytes(b"machine code")
        return path

    other = cached("other.f-1.py311.nbi")  # another module's cache: never touched
    first = cached("_kernels.f-10.py311.nbi")
    assert kernel_cache.drop_stale(str(module), [str(callee), str(module)])  # no stamp yet
    assert not first.exists() and other.exists()
    second = cached("_kernels.f-10.py311.1.nbc")
    assert not kernel_cache.drop_stale(str(module), [str(callee), str(module)])  # unchanged
    assert second.exists()
    callee.write_text("y = 2\n")  # the inlined callee changed: the caller's code is stale
    assert kernel_cache.drop_stale(str(module), [str(callee), str(module)])
    assert not second.exists() and other.exists()


@pytest.mark.unit
def test_kernels_take_any_array_layout_through_the_public_functions() -> None:
    """Read-only, strided and float32 inputs reach the kernels as the one compiled type (no new
    compilation) and give the same numbers as plain arrays."""
    from coop_stewart_sim.model import _kernels as pk
    from coop_stewart_sim.model.platform import inverse_kinematics, reference_hexapod

    model = reference_hexapod("p", (0.0, -1.1, -1.39))
    p = np.array([0.0, -1.1, -0.1])
    R = np.eye(3)
    ref = inverse_kinematics(model, p, R)
    ro = p.copy()
    ro.flags.writeable = False
    strided = np.zeros((3, 2))
    strided[:, 0] = p
    for p_in in (ro, strided[:, 0], p.astype(np.float32)):
        got = inverse_kinematics(model, p_in, np.asfortranarray(R))
        np.testing.assert_allclose(got.lengths, ref.lengths, rtol=1e-7)
    assert len(pk.inverse_kinematics.signatures) == 1
