"""Suite-wide fixtures: every test run has its own ROS_DOMAIN_ID and stays on loopback."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import pytest
from coop_tools.workspace import DOMAIN_CHOSEN, DOMAIN_ID_MAX, free_domain_id

#: The ROS_DOMAIN_IDs of pytest-xdist's workers, one each, chosen by the controller.
WORKER_DOMAINS = "COOP_TEST_WORKER_DOMAINS"


def _workers(config: pytest.Config) -> int:
    n = getattr(config.option, "numprocesses", None)
    if n in ("auto", "logical"):
        return os.cpu_count() or 1
    return int(n or 0)


def pytest_configure(config: pytest.Config) -> None:
    # Decide the domain before any test (or subprocess it starts) reads the environment.
    if not os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    worker = os.environ.get("PYTEST_XDIST_WORKER")  # "gw0", "gw1", ... in an xdist worker
    if worker is not None:  # each worker its own domain: tests in parallel must not meet
        os.environ["ROS_DOMAIN_ID"] = os.environ[WORKER_DOMAINS].split(",")[int(worker[2:])]
        os.environ["COOP_TEST_DOMAIN_FIXED"] = "1"
    elif _workers(config) > 0:  # the xdist controller: one free domain per worker
        fixed = os.environ.get("COOP_TEST_DOMAIN_FIXED") and os.environ.get("ROS_DOMAIN_ID")
        if fixed:  # the caller's domain and the next ones (a developer's chosen range)
            chosen = [int(fixed) + i for i in range(_workers(config))]
            assert chosen[-1] <= DOMAIN_ID_MAX, f"ROS_DOMAIN_ID {fixed} + workers is too large"
        else:
            chosen = []
            while len(chosen) < _workers(config):
                chosen.append(free_domain_id(exclude=chosen))
        os.environ[WORKER_DOMAINS] = ",".join(map(str, chosen))
    elif not os.environ.get("COOP_TEST_DOMAIN_FIXED"):
        os.environ["ROS_DOMAIN_ID"] = str(free_domain_id())  # one no participant here uses
        os.environ["COOP_TEST_DOMAIN_FIXED"] = "1"
    # The tests' domain is theirs, not one scripts/coop chose: a launcher started by a test must
    # refuse it when busy (and never move to another domain away from the test's tools).
    os.environ.pop(DOMAIN_CHOSEN, None)


@pytest.fixture
def spare_domain() -> int:
    """A ROS_DOMAIN_ID no participant here uses and that is none of this test session's (its
    own, each xdist worker's): a test that needs a second domain must not take a worker's
    domain while that worker is between runs (a node there makes the worker's next run
    refuse it as busy)."""
    ours = [int(os.environ["ROS_DOMAIN_ID"])]
    ours += [int(d) for d in os.environ.get(WORKER_DOMAINS, "").split(",") if d]
    return free_domain_id(exclude=ours)


@pytest.fixture(scope="session", autouse=True)
def ros_isolation() -> str:
    """Assert the loopback-only rule and return this run's ROS_DOMAIN_ID."""
    rng = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    assert rng == "LOCALHOST", (
        f"tests must run with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, not {rng!r}"
    )
    domain = os.environ["ROS_DOMAIN_ID"]
    assert 0 <= int(domain) <= DOMAIN_ID_MAX
    return domain


def _statuses(items: Iterable[tuple[int, Any]]) -> dict[tuple[int, str], tuple[Any, ...]]:
    """(step, status name) -> (level, message, hardware id, [(key, number, rest of text)]) of
    DiagnosticStatus-like items: the core's tuples or rosbags' messages."""
    from coop_stewart_sim.runtime import monitors as mon

    out: dict[tuple[int, str], tuple[Any, ...]] = {}
    for k, st in items:
        pairs = st.values if isinstance(st, mon.DiagnosticStatus) else [
            (kv.key, kv.value) for kv in st.values]  # fmt: skip
        values = []
        for key, text in pairs:
            number, _, rest = text.partition(" ")
            values.append((key, float(number), rest))
        assert (k, st.name) not in out, (k, st.name)
        out[(k, st.name)] = (int(st.level), st.message, st.hardware_id, values)
    return out


def _same_diagnostics(bag_path: Path, published: Sequence[tuple[int, str, Any]]) -> set[int]:
    """Assert that the /diagnostics of a ROS run's bag are what the embedded loop's
    ``on_diagnostics`` gave (``published``: (step, node, events)): the same statuses at the same
    steps, numbers to 1e-6; returns the steps."""
    from coop_stewart_sim.runtime import monitors as mon
    from coop_tools import bag

    embedded = _statuses(
        (k, st) for k, node, events in published for st in mon.diagnostic_statuses(node, events)
    )
    recorded = _statuses(
        (round((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1e6), st)
        for _, m in bag.iter_topic(bag_path, "/diagnostics")
        for st in m.status
    )
    assert sorted(recorded) == sorted(embedded)
    for key, (level, message, hw, values) in embedded.items():
        r_level, r_message, r_hw, r_values = recorded[key]
        assert (r_level, r_message, r_hw) == (level, message, hw), key
        assert [v[0] for v in r_values] == [v[0] for v in values], key
        for (name, x, rest), (_, y, r_rest) in zip(values, r_values, strict=True):
            assert r_rest == rest, (key, name)
            assert y == pytest.approx(x, rel=1e-6, abs=1e-9), (key, name)
    return {k for k, _ in embedded}


@pytest.fixture
def same_diagnostics() -> Callable[[Path, Sequence[tuple[int, str, Any]]], set[int]]:
    """:func:`_same_diagnostics`: a ROS bag's /diagnostics against the embedded loop's."""
    return _same_diagnostics
