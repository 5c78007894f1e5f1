"""Suite-wide fixtures: every test run has its own ROS_DOMAIN_ID and stays on loopback."""

from __future__ import annotations

import os

import pytest
from coop_tools.workspace import DOMAIN_CHOSEN, DOMAIN_ID_MAX, free_domain_id


def pytest_configure(config: pytest.Config) -> None:
    # Decide the domain before any test (or subprocess it starts) reads the environment.
    if not os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if not os.environ.get("COOP_TEST_DOMAIN_FIXED"):
        os.environ["ROS_DOMAIN_ID"] = str(free_domain_id())  # one no participant here uses
        os.environ["COOP_TEST_DOMAIN_FIXED"] = "1"
    # The tests' domain is theirs, not one scripts/coop chose: a launcher started by a test must
    # refuse it when busy (and never move to another domain away from the test's tools).
    os.environ.pop(DOMAIN_CHOSEN, None)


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
