"""The 3D scene (/scene, /tf, /tf_static) of the embedded bag, and the recorder's stream of it.

Oracles: the plant's inverse kinematics for the leg endpoints (tests/unit/scene_oracle.py), the
uniform-box inertia formula for the object box, the embedded bag's own bytes for the recorder's
SceneStream fed with that bag's recorded messages.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from coop_stewart_sim.scenario import load_scenario
from coop_tools import bag
from coop_tools.scene import leg_force_color
from coop_tools.scene_geometry import SceneError, SceneGeometry, box_from_inertia, scene_every
from coop_tools.scene_stream import SceneStream, geometry_of
from coop_tools.sim import simulate
from rosbags.rosbag2 import Reader
from scipy.spatial.transform import Rotation

from coop_stewart_sim import build

from .scene_oracle import check_scene_legs

pytestmark = pytest.mark.unit

DURATION_S = 0.3


@pytest.fixture(scope="module")
def paper_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    scn = load_scenario("paper").with_overrides(duration_s=DURATION_S)
    series, outcome = simulate(scn)
    assert outcome.state == "FINISHED"
    out = {}
    for storage in ("mcap", "sqlite3"):
        path = tmp_path_factory.mktemp(storage) / "bag"
        bag.write_bag(series, path, storage=storage)
        out[storage] = path
    return out


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_embedded_scene_legs_match_inverse_kinematics(
    paper_bags: dict[str, Path], storage: str
) -> None:
    scn = load_scenario("paper")
    n = check_scene_legs(paper_bags[storage], scn)
    # at least 30 Hz of sim time, first and last step included
    assert n >= 30 * DURATION_S + 1
    counts = bag.message_counts(paper_bags[storage])
    assert counts["/scene"] == counts["/tf"] == n
    assert counts["/tf_static"] == 1


def test_scene_rate_is_settable(tmp_path: Path) -> None:
    scn = load_scenario("paper").with_overrides(
        duration_s=0.1, **{"visualization.scene_rate_hz": 100.0}
    )
    series, _ = simulate(scn)
    bag.write_bag(series, tmp_path / "bag")
    assert bag.message_counts(tmp_path / "bag")["/scene"] == 100 * 0.1 + 1  # steps 0, 10, .., 99
    assert scene_every(100.0, 1e-3) == 10
    assert scene_every(30.0, 1e-3) == 33  # 30.3 Hz >= 30 Hz
    assert scene_every(5000.0, 1e-3) == 1


def test_tf_frames_place_every_named_frame(paper_bags: dict[str, Path]) -> None:
    path = paper_bags["mcap"]
    (static,) = [m for _, m in bag.iter_topic(path, "/tf_static")]
    edges = {(t.header.frame_id, t.child_frame_id) for t in static.transforms}
    assert edges == {
        ("world", "platform1_base"),
        ("world", "platform2_base"),
        ("object", "platform1_grasp"),
        ("object", "platform2_grasp"),
    }
    scn = load_scenario("paper")
    gps = build.grasped_platforms(scn)
    states = {int(m.step): m.pose for _, m in bag.iter_topic(path, "/object/state")}
    dyn = list(bag.iter_topic(path, "/tf"))
    assert dyn
    for _, msg in dyn:
        tfs = {(t.header.frame_id, t.child_frame_id): t for t in msg.transforms}
        assert set(tfs) == {
            ("world", "object"),
            *((f"{n}_base", n) for n in ("platform1", "platform2")),
        }
        st = tfs[("world", "object")].header.stamp
        k = round((st.sec * 1e9 + st.nanosec) / 1e6)
        pose = states[k]
        t_obj = tfs[("world", "object")].transform.translation
        assert (t_obj.x, t_obj.y, t_obj.z) == (pose.position.x, pose.position.y, pose.position.z)
        R_WO = Rotation.from_quat(
            [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]
        ).as_matrix()
        p_W = np.array([pose.position.x, pose.position.y, pose.position.z])
        for i, gp in enumerate(gps):
            name = scn.platforms[i].name
            tr = tfs[(f"{name}_base", name)].transform
            base = np.asarray(scn.platforms[i].base_center_W_m)
            got = np.array([tr.translation.x, tr.translation.y, tr.translation.z]) + base
            np.testing.assert_allclose(got, p_W + R_WO @ gp.grasp_O, atol=1e-12)
            q = tr.rotation
            R = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
            np.testing.assert_allclose(R, R_WO @ gp.R_OG, atol=1e-12)


def test_recorder_stream_rebuilds_the_embedded_scene_bytes(paper_bags: dict[str, Path]) -> None:
    path = paper_bags["mcap"]
    info = bag.read_bag(path).info
    stream = SceneStream(info, bag.make_typestore())
    expected: dict[tuple[str, int], bytes] = {}
    got: dict[tuple[str, int], bytes] = {}
    with Reader(path) as reader:
        for conn, stamp, raw in reader.messages():
            if conn.topic in ("/scene", "/tf", "/tf_static"):
                expected[(conn.topic, stamp)] = bytes(raw)
            else:
                for topic, t_ns, data in stream.feed(conn.topic, bytes(raw)):
                    got[(topic, t_ns)] = data
    assert len(expected) > 10
    assert got.keys() == expected.keys()
    for key, data in expected.items():
        assert got[key] == data, key


def test_object_box_has_the_true_inertia() -> None:
    scn = load_scenario("paper")
    edges, axes = box_from_inertia(scn.object.mass_kg, scn.object.inertia_O_kg_m2)
    np.testing.assert_allclose(np.abs(np.linalg.det(axes)), 1.0)
    a = axes @ np.diag(edges**2) @ axes.T  # second moments of the box, object axes
    m = scn.object.mass_kg
    inertia = m / 12.0 * (np.trace(a) * np.eye(3) - a)
    np.testing.assert_allclose(inertia, scn.object.inertia_O_kg_m2, atol=1e-9)
    # the scenario's comment: a slab 0.995 x 1.50 x 0.173 m, long along y
    along = np.abs(axes) @ edges
    np.testing.assert_allclose(along, [0.995, 1.5, 0.173], atol=1e-3)
    with pytest.raises(SceneError, match="mass"):
        box_from_inertia(0.0, np.eye(3))


def test_leg_colour_scale() -> None:
    grey = leg_force_color(0.0, 3000.0)
    push = leg_force_color(3000.0, 3000.0)
    pull = leg_force_color(-4000.0, 3000.0)
    assert grey == pytest.approx((0.75, 0.75, 0.75))
    assert push[0] > 0.8 > push[2] and pull[2] > 0.8 > pull[0]
    half = leg_force_color(1500.0, 3000.0)
    assert push[0] >= half[0] >= grey[0] and push[2] <= half[2] <= grey[2]


def test_geometry_round_trips_and_rejects_bad_input(paper_bags: dict[str, Path]) -> None:
    geom = geometry_of(bag.read_bag(paper_bags["mcap"]).info)
    assert geom is not None
    again = SceneGeometry.from_dict(geom.as_dict())
    np.testing.assert_array_equal(again.base_joints_W, geom.base_joints_W)
    raw = geom.as_dict()
    raw["grasp_O"] = [[0.0, 0.0]] * 2
    with pytest.raises(SceneError, match="grasp_O"):
        SceneGeometry.from_dict(raw)
    with pytest.raises(SceneError, match="missing keys"):
        SceneGeometry.from_dict({"platforms": []})


def test_non_finite_steps_have_no_scene_and_the_bag_is_written(tmp_path: Path) -> None:
    scn = load_scenario("paper").with_overrides(duration_s=0.1)
    series, _ = simulate(scn)
    series.F_e[-1, 0, 2] = np.nan  # as the last step of a run that ended in FAULT
    bag.write_bag(series, tmp_path / "bag", final_state="FAULT", final_message="non-finite")
    counts = bag.message_counts(tmp_path / "bag")
    assert counts["/scene"] == counts["/tf"] == 3  # steps 0, 33, 66 (99 is left out)
    assert counts["/tf_static"] == 1
    stream = SceneStream(series.info, bag.make_typestore())
    with Reader(tmp_path / "bag") as reader:
        out = [
            item
            for conn, _, raw in reader.messages()
            if conn.topic not in ("/scene", "/tf", "/tf_static")
            for item in stream.feed(conn.topic, bytes(raw))
        ]
    assert sorted({t for t, _, _ in out}) == ["/scene", "/tf", "/tf_static"]
    assert len([1 for t, _, _ in out if t == "/scene"]) == 3


def test_path_points_are_the_given_rows_across_messages_and_cache_resets() -> None:
    """The Point objects a scene shares between messages (scene._Builder.points) always carry
    the rows they were made for: every message's lines, read back by rosbags from its bytes,
    equal the trail and the desired path given, also after the cache filled and was cleared."""
    from coop_tools import scene
    from coop_tools.cdr import encoder
    from coop_tools.scene_geometry import StepData
    from coop_tools.scene_stream import scene_geometry

    store = bag.make_typestore()
    enc = encoder(scene.SCENE_TYPE, store)
    geom = scene_geometry(load_scenario("paper"))
    n = len(geom.platforms)
    rng = np.random.default_rng(5)
    trail: list[np.ndarray] = []
    msgs = []
    for i in range(3 * scene.POINT_CACHE_MAX // scene.PATH_POINTS_MAX + 8):
        # a new trail each time after a few: more distinct points than the cache holds
        trail = [*trail, rng.normal(size=3)] if i % 4 else list(rng.normal(size=(400, 3)))
        step = StepData(
            t_s=0.01 * i,
            p_W=np.array([0.0, 0.0, 1.0]),
            q_WO=np.array([0.0, 0.0, 0.0, 1.0]),
            leg_force_N=np.zeros((n, 6)),
            F_e_W=np.zeros((n, 6)),
            path_W=np.array(trail[-scene.PATH_POINTS_MAX :]),
        )
        markers, _ = scene.scene_messages(geom, step, store)
        msgs.append((enc(markers), np.array(trail[-scene.PATH_POINTS_MAX :])))
    cache = scene._POINTS[store.types["geometry_msgs/msg/Point"]]
    assert len(cache) <= scene.POINT_CACHE_MAX + 2 * scene.PATH_POINTS_MAX  # cleared when full
    desired_rows = scene._resample(geom.desired_path_W, scene.PATH_POINTS_MAX)
    for raw, expected in msgs:  # read after all were built: nothing changed a built message
        lines = {m.ns: m for m in store.deserialize_cdr(raw, scene.SCENE_TYPE).markers}
        got = np.array([[p.x, p.y, p.z] for p in lines["object_path"].points])
        np.testing.assert_array_equal(got, expected)
        desired = np.array([[p.x, p.y, p.z] for p in lines["desired_path"].points])
        np.testing.assert_array_equal(desired, desired_rows)
