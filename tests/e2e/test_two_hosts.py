"""The README's "Two machines" recipe, for real: two network namespaces joined by a veth pair.

Each namespace is a "host" with one private address that exists only inside it (no route out,
nothing on the machine's own interfaces). Host A runs the plants (``--only platform1,platform2``),
host B the world, the controllers and the recorder; discovery is SUBNET in both, over the veth
only, and Fast DDS is held to UDP (its shared-memory transport would otherwise cross the
"hosts" through /dev/shm and no link cut could be seen). The namespaces are removed in every
exit path (the fixture's ``finally``), and the children of both launchers are checked gone.

Needs root (CI runs as root); elsewhere the test is skipped and says why.
"""

from __future__ import annotations

import os
import secrets
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from coop_tools import bag
from coop_tools.workspace import ROOT, coop_environment

from .test_run_cli import _marked, marker  # noqa: F401  (fixture)

COOP = ROOT / "scripts" / "coop"
PLANTS = "platform1,platform2"
REST = "recorder,object_world,position_controller,internal_force_controller,coordinator"
DEADLINE_S = 300.0
STEP_TIMEOUT_S = 3.0
# one worker at a time builds network namespaces (their private subnets are drawn at random)
pytestmark = [
    pytest.mark.e2e,
    pytest.mark.slow,
    pytest.mark.usefixtures("marker"),
    pytest.mark.xdist_group("netns"),
]


@dataclass(frozen=True)
class Hosts:
    a: str  # namespace of host A (plants)
    b: str  # namespace of host B (world, controllers, recorder)


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, timeout=30, capture_output=True)


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    if os.geteuid() != 0:
        pytest.skip("needs root to create network namespaces (CI runs as root)")
    tag = secrets.token_hex(3)
    h = Hosts(a=f"coopA{tag}", b=f"coopB{tag}")
    net = f"10.{200 + secrets.randbelow(50)}.{secrets.randbelow(250)}"
    try:
        _ip("netns", "add", h.a)
        _ip("netns", "add", h.b)
        _ip(
            "link",
            "add",
            f"va{tag}",
            "netns",
            h.a,
            "type",
            "veth",
            "peer",
            "name",
            f"vb{tag}",
            "netns",
            h.b,
        )
        for ns, dev, host in ((h.a, f"va{tag}", 1), (h.b, f"vb{tag}", 2)):
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "addr", "add", f"{net}.{host}/24", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", dev, "multicast", "on")
        yield h
    finally:
        for ns in (h.a, h.b):  # deleting a namespace deletes its end of the veth pair too
            subprocess.run(["ip", "netns", "del", ns], check=False, timeout=30, capture_output=True)
        left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=30)
        assert h.a not in left.stdout and h.b not in left.stdout, left.stdout


def _half(ns: str, only: str, out: Path, duration: str, domain: int) -> subprocess.Popen[str]:
    env = coop_environment(domain_id=domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"  # inside the namespace: the veth only
    env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"  # no shared memory between the "hosts"
    cmd = ["ip", "netns", "exec", ns, sys.executable, str(COOP), "run", "--only", only,
           "--duration", duration, "--out", str(out), "--no-report",
           "--step-timeout", str(STEP_TIMEOUT_S)]  # fmt: skip
    return subprocess.Popen(
        cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _finish(proc: subprocess.Popen[str], deadline_s: float = DEADLINE_S) -> str:
    try:
        out, _ = proc.communicate(timeout=deadline_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    return out


def _domain() -> int:
    return int(os.environ["ROS_DOMAIN_ID"])


def test_two_hosts_give_the_one_host_bag(hosts: Hosts, tmp_path: Path) -> None:
    a = _half(hosts.a, PLANTS, tmp_path / "A", "1", _domain())
    b = _half(hosts.b, REST, tmp_path / "B", "1", _domain())
    out_b, out_a = _finish(b), _finish(a)
    assert b.returncode == 0, out_b + "\n--- host A ---\n" + out_a
    assert a.returncode == 0, out_a
    assert "1000 of 1000 steps in the bag" in out_b, out_b
    two = bag.read_bag(tmp_path / "B" / "bag")
    one_dir = tmp_path / "one"
    r = subprocess.run(
        [sys.executable, str(COOP), "sim", "--duration", "1", "--out", str(one_dir), "--no-report"],
        capture_output=True, text=True, timeout=DEADLINE_S, check=False, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    one = bag.read_bag(one_dir / "bag")
    assert two.n_steps == one.n_steps == 1000
    for name in ("p_W", "q_WO", "F_e", "leg_force", "theta_hat", "leg_length"):
        np.testing.assert_allclose(getattr(two, name), getattr(one, name), rtol=0, atol=1e-9)


def test_link_cut_ends_both_halves_naming_the_missing_peers(hosts: Hosts, tmp_path: Path) -> None:
    a = _half(hosts.a, PLANTS, tmp_path / "A", "20", _domain())
    b = _half(hosts.b, REST, tmp_path / "B", "20", _domain())
    log = tmp_path / "B" / "logs" / "object_world.log"
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        if log.is_file() and "peers ready" in log.read_text(errors="replace"):
            break
        assert b.poll() is None and a.poll() is None, _finish(b) + _finish(a)
        time.sleep(0.1)
    else:
        raise AssertionError("the two halves did not start within 120 s")
    time.sleep(1.0)
    tag = hosts.a[len("coopA") :]
    _ip("-n", hosts.a, "link", "set", f"va{tag}", "down")
    t_cut = time.monotonic()
    out_b, out_a = _finish(b, 60.0), _finish(a, 60.0)
    took = time.monotonic() - t_cut
    # Within the step deadline (plus the launchers' stop and the recorder's close).
    assert took < 3 * STEP_TIMEOUT_S + 15.0, (took, out_b, out_a)
    assert b.returncode == 1 and a.returncode == 1, out_b + "\n--- host A ---\n" + out_a
    assert "Traceback" not in out_b + out_a
    # Host B names the silent peers (the platforms, which run elsewhere) and their topic.
    assert "stopped answering first (not started here" in out_b, out_b
    assert "/contribution from platform" in out_b, out_b
    # Host A names the coordinator it no longer hears.
    assert "waited for /platform" in out_a and "from coordinator" in out_a, out_a
    series = bag.read_bag(tmp_path / "B" / "bag")
    assert 0 < series.n_steps < 20_000
    assert not _marked(), _marked()
