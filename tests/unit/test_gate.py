"""The step gate of a lockstep node (pure logic, no rclpy): order, lags, what is missing."""

from __future__ import annotations

import pytest
from coop_stewart_sim.runtime.gate import LockstepError, StepGate


@pytest.mark.unit
def test_step_gate_order_lag_and_missing() -> None:
    g = StepGate("position_controller", {"/object/state": 0, "/object/contact_wrenches": 1})
    assert g.pop() is None
    g.put("/object/state", 0, "s0")
    assert g.pop() == {"/object/state": "s0"}  # step 0 needs no contact wrenches
    g.put("/object/state", 1, "s1")
    assert g.pop() is None and g.missing() == ["/object/contact_wrenches step 0"]
    g.put("/object/contact_wrenches", 0, "c0")
    assert g.pop() == {"/object/state": "s1", "/object/contact_wrenches": "c0"}
    with pytest.raises(LockstepError, match="delivered step 3, expected step 2"):
        g.put("/object/state", 3, "s3")


@pytest.mark.unit
def test_step_gate_a_late_lag_waits_and_a_repeat_is_refused() -> None:
    g = StepGate("coordinator", {"/a": 0, "/b": 0})
    g.put("/a", 0, "a0")
    g.put("/a", 1, "a1")  # /a runs ahead: kept until /b catches up
    assert g.pop() is None and g.missing() == ["/b step 0"]
    g.put("/b", 0, "b0")
    assert g.pop() == {"/a": "a0", "/b": "b0"} and g.k == 1
    assert g.pop() is None and g.missing() == ["/b step 1"]
    with pytest.raises(LockstepError, match="/b delivered step 0, expected step 1"):
        g.put("/b", 0, "b0 again")


@pytest.mark.unit
def test_first_says_whether_a_topic_has_delivered_yet() -> None:
    """What a node reads a later step first as: another run's (``LockstepNode._on_input``)."""
    g = StepGate("platform1", {"/object/state": 0, "/platform1/command": 0})
    assert g.first("/object/state") and g.first("/platform1/command")
    with pytest.raises(LockstepError, match="delivered step 2556, expected step 0"):
        g.put("/object/state", 2556, None)
    assert g.first("/object/state")  # a refused message is not delivered
    g.put("/object/state", 0, None)
    assert not g.first("/object/state") and g.first("/platform1/command")
