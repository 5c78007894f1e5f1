"""Message <-> core conversions of the nodes (coop_stewart_sim.nodes.convert): round trips
against scipy's rotations, the errors that name a bad field, and the one-message memo that
serves the subscribers of one published object in a container."""

from __future__ import annotations

import math

import numpy as np
import pytest
from coop_stewart_sim.nodes import convert as cv
from scipy.spatial.transform import Rotation


def _state(seed: int) -> tuple[object, np.ndarray]:
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    s = cv.State(p_W=rng.normal(size=3), R_WO=R, v_W=rng.normal(size=3), w_W=rng.normal(size=3))
    return s, rng.normal(size=6)


def test_object_state_round_trip_equals_scipy_rotation() -> None:
    s, a = _state(1)
    msg = cv.object_state(7, 0.001, s, a)
    q = msg.pose.orientation
    ref = Rotation.from_matrix(s.R_WO).as_quat()  # [x, y, z, w]
    assert np.allclose([q.x, q.y, q.z, q.w], ref, atol=1e-15) or np.allclose(
        [q.x, q.y, q.z, q.w], -ref, atol=1e-15
    )
    k, got, acc = cv.object_state_from_msg(msg)
    assert k == 7
    np.testing.assert_allclose(got.R_WO, s.R_WO, atol=1e-15)
    for name in ("p_W", "v_W", "w_W"):
        np.testing.assert_array_equal(getattr(got, name), getattr(s, name))
    np.testing.assert_array_equal(acc, a)


@pytest.mark.parametrize(
    ("path", "field"),
    [
        ("pose.position.y", "pose.position"),
        ("twist.linear.z", "twist.linear"),
        ("twist.angular.x", "twist.angular"),
        ("accel.angular.z", "accel"),
        ("pose.orientation.w", "orientation"),
    ],
)
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_state_names_its_field(path: str, field: str, bad: float) -> None:
    s, a = _state(2)
    msg = cv.object_state(3, 0.001, s, a)
    *parents, leaf = path.split(".")
    obj = msg
    for p in parents:
        obj = getattr(obj, p)
    setattr(obj, leaf, bad)
    with pytest.raises(cv.ConversionError, match=rf"^/object/state: {field} is not finite"):
        cv.object_state_from_msg(msg)


def test_a_non_unit_quaternion_and_a_wrong_frame_are_refused() -> None:
    s, a = _state(3)
    msg = cv.object_state(3, 0.001, s, a)
    msg.pose.orientation.w *= 1.01
    with pytest.raises(cv.ConversionError, match="is not a unit quaternion"):
        cv.object_state_from_msg(msg)
    msg = cv.object_state(3, 0.001, s, a)
    msg.header.frame_id = "map"
    with pytest.raises(cv.ConversionError, match="frame_id 'map', expected 'world'"):
        cv.object_state_from_msg(msg)


def test_the_memo_serves_the_same_object_only_and_its_arrays_are_read_only() -> None:
    s1, a1 = _state(4)
    s2, a2 = _state(5)
    m1, m2 = cv.object_state(1, 0.001, s1, a1), cv.object_state(2, 0.001, s2, a2)
    first = cv.object_state_from_msg(m1)
    assert cv.object_state_from_msg(m1) is first  # a container's second subscriber
    k, got, acc = cv.object_state_from_msg(m2)  # another object: converted, never the memo
    assert k == 2
    np.testing.assert_array_equal(got.p_W, s2.p_W)
    np.testing.assert_array_equal(acc, a2)
    with pytest.raises(ValueError, match="read-only"):
        acc[0] = 0.0
    # a message changed in place is a new conversion only if it is a new object: the
    # contract of intra-process delivery (never modify a published message) is what holds it
    m3 = cv.object_state(9, 0.001, s1, a1)
    assert cv.object_state_from_msg(m3)[0] == 9


def test_contact_wrenches_memo_checks_the_frames_each_time() -> None:
    F = np.arange(12.0)
    msg = cv.contact_wrenches(4, 0.001, F, ["platform1_grasp", "platform2_grasp"])
    k, got = cv.contact_wrenches_from_msg(msg, ["platform1_grasp", "platform2_grasp"])
    assert k == 4
    np.testing.assert_array_equal(got, F)
    assert cv.contact_wrenches_from_msg(msg, ["platform1_grasp", "platform2_grasp"])[1] is got
    with pytest.raises(cv.ConversionError, match="grasp frames"):
        cv.contact_wrenches_from_msg(msg, ["platform2_grasp", "platform1_grasp"])
    msg2 = cv.contact_wrenches(5, 0.001, F, ["platform1_grasp", "platform2_grasp"])
    msg2.wrench[1].torque.y = math.nan
    with pytest.raises(cv.ConversionError, match="wrench is not finite"):
        cv.contact_wrenches_from_msg(msg2, ["platform1_grasp", "platform2_grasp"])
