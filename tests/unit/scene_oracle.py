"""Check a bag's ``/scene`` legs against the plant's inverse kinematics (shared by two tests).

The markers are decoded from the bag with rosbags; the oracle is
``coop_stewart_sim.model.platform.inverse_kinematics`` of the scenario's platform models at the
object pose the bag's ``/object/state`` holds for the same step: U joint ``b_k`` (model) and S
joint ``a_k = b_k + l_k s_k`` (IK lengths and unit vectors).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from coop_stewart_sim.model.platform import inverse_kinematics
from coop_stewart_sim.scenario import Scenario
from coop_tools import bag
from scipy.spatial.transform import Rotation

from coop_stewart_sim import build

TOL_M = 1e-9


def _ends(marker: object) -> tuple[np.ndarray, np.ndarray]:
    """Start and end of a CYLINDER marker along its z axis."""
    p = marker.pose.position  # type: ignore[attr-defined]
    o = marker.pose.orientation  # type: ignore[attr-defined]
    centre = np.array([p.x, p.y, p.z])
    z = Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()[:, 2]
    half = 0.5 * marker.scale.z * z  # type: ignore[attr-defined]
    return centre - half, centre + half


def check_scene_legs(bag_path: Path, scn: Scenario) -> int:
    """Assert every leg of every /scene message to TOL_M; return the number of messages."""
    dt_ns = scn.dt_s * 1e9
    states = {}
    for _, m in bag.iter_topic(bag_path, "/object/state"):
        states[int(m.step)] = m.pose
    gps = build.grasped_platforms(scn)
    n_msgs = 0
    for _, msg in bag.iter_topic(bag_path, "/scene"):
        stamp = msg.markers[0].header.stamp
        k = round((stamp.sec * 1e9 + stamp.nanosec) / dt_ns)
        pose = states[k]
        p_W = np.array([pose.position.x, pose.position.y, pose.position.z])
        o = pose.orientation
        R_WO = Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()
        by_ns: dict[str, dict[int, object]] = {}
        for mk in msg.markers:
            assert mk.header.frame_id == "world"
            by_ns.setdefault(mk.ns.split(" ")[0], {})[mk.id] = mk
        for gp in gps:
            name = gp.model.name
            kin = inverse_kinematics(gp.model, p_W + R_WO @ gp.grasp_O, R_WO @ gp.R_OG)
            cyl, rod = by_ns[f"{name}/leg_cylinder"], by_ns[f"{name}/leg_rod"]
            assert sorted(cyl) == sorted(rod) == list(range(6))
            for j in range(6):
                b_j = gp.model.base_joints_W[j]
                a_j = b_j + kin.lengths[j] * kin.unit_W[j]
                u_start, _ = _ends(cyl[j])
                _, s_end = _ends(rod[j])
                assert np.abs(u_start - b_j).max() < TOL_M, (k, name, j, u_start, b_j)
                assert np.abs(s_end - a_j).max() < TOL_M, (k, name, j, s_end, a_j)
                # the cylinder is thicker than the rod: the two parts can be told apart
                assert cyl[j].scale.x > rod[j].scale.x  # type: ignore[attr-defined]
        n_msgs += 1
    return n_msgs
