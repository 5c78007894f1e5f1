"""The launcher's look at its domain's graph, in a thread while it checks the scenario."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from coop_tools.isolation import DomainBusyError, DomainLook
from coop_tools.workspace import DOMAIN_CHOSEN, coop_environment


@pytest.fixture
def someone(spare_domain: int) -> Iterator[int]:
    """A node named ``someone`` in a domain of its own (a run already there); its domain."""
    import rclpy
    from rclpy.context import Context
    from rclpy.utilities import try_shutdown

    domain = spare_domain
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("someone", context=ctx)
    try:
        yield domain
    finally:
        node.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown(context=ctx)


def _env(domain: int, *, chosen: bool) -> dict[str, str]:
    env = coop_environment(dict(os.environ), domain_id=domain)
    if chosen:
        env[DOMAIN_CHOSEN] = "1"
    return env


@pytest.mark.ros
def test_a_domain_the_user_gave_and_someone_uses_is_refused_naming_the_node(
    someone: int,
) -> None:
    look = DomainLook(_env(someone, chosen=False))
    with pytest.raises(DomainBusyError, match=f"ROS_DOMAIN_ID {someone} \\(node someone"):
        look.result()


@pytest.mark.ros
def test_a_domain_scripts_coop_chose_and_someone_uses_is_chosen_again(someone: int) -> None:
    env = DomainLook(_env(someone, chosen=True)).result()
    assert env["ROS_DOMAIN_ID"] != str(someone)
    assert int(env["ROS_DOMAIN_ID"]) > 0


@pytest.mark.ros
def test_a_free_domain_is_kept_and_a_cancelled_look_gives_no_environment(
    spare_domain: int,
) -> None:
    domain = spare_domain
    env = _env(domain, chosen=False)
    assert DomainLook(env).result()["ROS_DOMAIN_ID"] == str(domain)
    look = DomainLook(env)
    look.cancel()
    with pytest.raises(RuntimeError, match="cancelled"):
        look.result()
