"""Metrics against values computed independently from the raw bag messages.

The oracle decodes the mcap bag with ``mcap`` + ``mcap_ros2`` (no coop_tools code) and computes
each metric by hand with plain quaternion algebra; compute_metrics gets the series read back by
coop_tools.bag. Where a metric is rotation invariant (norms), the grasp-frame messages serve as
they are.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from coop_tools.bag import read_bag, write_bag
from coop_tools.metrics import (
    compute_metrics,
    internal_physical,
    orientation_error_rad,
    theta_true_series,
    window_steps,
    write_metrics,
)
from coop_tools.series import RunSeries
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from scipy.spatial.transform import Rotation

from coop_stewart_sim import topics as tp

from .synthetic_series import LEG_MAX_M, LEG_MIN_M, make_series

pytestmark = pytest.mark.unit

DT_S = 0.02
WINDOW = round(5.0 / DT_S)  # 250 of 300 steps


def _decode(bag: Path) -> dict[str, list[Any]]:
    (path,) = bag.glob("*.mcap")
    out: dict[str, list[Any]] = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append(msg)
    return out


def _qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def _angle(q: tuple[float, ...], q_d: tuple[float, ...]) -> float:
    """Rotation angle of q q_d^-1 (unit quaternions [x, y, z, w])."""
    x, y, z, w = _qmul(q, (-q_d[0], -q_d[1], -q_d[2], q_d[3]))
    return 2.0 * math.atan2(math.sqrt(x * x + y * y + z * z), abs(w))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunSeries, dict[str, list[Any]]]:
    bag = write_bag(make_series(300, 2, dt_s=DT_S), tmp_path_factory.mktemp("m") / "bag")
    return read_bag(bag), _decode(bag)


def test_tracking_metrics_from_raw_poses(run: tuple[RunSeries, dict[str, list[Any]]]) -> None:
    series, msgs = run
    m = compute_metrics(series)
    poses = [(p.pose.position, p.pose.orientation) for p in msgs[tp.OBJECT_POSE]]
    desired = [(p.pose.position, p.pose.orientation) for p in msgs[tp.OBJECT_POSE_DESIRED]]
    pos_err, ori_err = [], []
    for (p, q), (pd, qd) in zip(poses, desired, strict=True):
        pos_err.append(math.dist((p.x, p.y, p.z), (pd.x, pd.y, pd.z)))
        ori_err.append(_angle((q.x, q.y, q.z, q.w), (qd.x, qd.y, qd.z, qd.w)))
    last = slice(len(pos_err) - WINDOW, None)
    tr = m["tracking"]
    assert tr["pos_err_final_m"] == pytest.approx(pos_err[-1], rel=1e-12)
    assert tr["pos_err_rms_last5s_m"] == pytest.approx(
        math.sqrt(sum(e * e for e in pos_err[last]) / WINDOW), rel=1e-12
    )
    assert tr["ori_err_final_rad"] == pytest.approx(ori_err[-1], rel=1e-9)
    assert tr["ori_err_rms_last5s_rad"] == pytest.approx(
        math.sqrt(sum(e * e for e in ori_err[last]) / WINDOW), rel=1e-9
    )
    assert m["steps"] == 300 and m["dt_s"] == DT_S and m["duration_s"] == pytest.approx(6.0)
    assert m["window_last_s"] == pytest.approx(5.0)
    assert (m["scenario"], m["law"], m["mode"]) == ("synthetic", "paper", "embedded")


def test_internal_wrench_metrics_from_raw_messages(
    run: tuple[RunSeries, dict[str, list[Any]]],
) -> None:
    series, msgs = run
    iw = compute_metrics(series)["internal_wrench"]
    norms_f, norms_t = [], []
    for topic in ("/platform1/internal_wrench", "/platform2/internal_wrench"):
        w = [msg.wrench for msg in msgs[topic]]
        norms_f.append([math.hypot(x.force.x, x.force.y, x.force.z) for x in w])
        norms_t.append([math.hypot(x.torque.x, x.torque.y, x.torque.z) for x in w])
    K = len(norms_f[0])
    assert iw["force_max_last5s_N"] == pytest.approx(
        max(max(n[K - WINDOW :]) for n in norms_f), rel=1e-12
    )
    assert iw["moment_max_last5s_Nm"] == pytest.approx(
        max(max(n[K - WINDOW :]) for n in norms_t), rel=1e-12
    )
    # grasp frame = object axes here, so the grasp line is r_2 - r_1 in object coordinates
    e = np.array([0.0, 2.2, 0.0]) / 2.2
    f1 = msgs["/platform1/internal_wrench"][-1].wrench
    f_G = np.array([f1.force.x, f1.force.y, f1.force.z])
    t_G = np.array([f1.torque.x, f1.torque.y, f1.torque.z])
    assert iw["squeeze_final_N"] == pytest.approx(f_G @ e, rel=1e-9)
    assert iw["shear_final_N"] == pytest.approx(math.hypot(f_G[0], f_G[2]), rel=1e-9)
    assert iw["torsion_final_Nm"] == pytest.approx(t_G @ e, rel=1e-9)
    assert iw["bending_final_Nm"] == pytest.approx(math.hypot(t_G[0], t_G[2]), rel=1e-9)


def test_leg_estimate_and_cond_metrics_from_raw_messages(
    run: tuple[RunSeries, dict[str, list[Any]]],
) -> None:
    series, msgs = run
    m = compute_metrics(series)
    lengths, forces = [], []
    for p in ("platform1", "platform2"):
        for js in msgs[f"/{p}/legs"]:
            lengths += list(js.position)
            forces += list(js.effort)
    legs = m["legs"]
    assert legs["length_min_m"] == min(lengths)
    assert legs["length_max_m"] == max(lengths)
    assert legs["force_min_N"] == min(forces)
    assert legs["force_max_N"] == max(forces)
    margin = min(min(x - LEG_MIN_M, LEG_MAX_M - x) for x in lengths)
    assert legs["stroke_margin_min_m"] == pytest.approx(margin, abs=1e-12)
    assert legs["stroke_margin_min_m"] == pytest.approx(-0.01, abs=1e-9)  # the planted sample
    sat = [any(lf.saturated) for lf in msgs[tp.COMMAND_FORCES]]
    assert legs["saturated_steps"] == sum(sat) > 0
    cond = [c.cond_h for p in ("platform1", "platform2") for c in msgs[f"/{p}/contribution"]]
    assert m["cond_H_max"] == max(cond) == 150.0
    est = msgs[tp.ESTIMATE][-1].inertia
    true = msgs[tp.OBJECT_INERTIA_TRUE][-1].inertia
    assert m["estimate"]["mass_err_final_rel"] == pytest.approx(abs(est.m - true.m) / true.m)
    assert m["estimate"]["theta_final"] == [
        est.m,
        est.ixx,
        est.ixy,
        est.ixz,
        est.iyy,
        est.iyz,
        est.izz,
    ]
    assert m["estimate"]["theta_true"] == [
        true.m,
        true.ixx,
        true.ixy,
        true.ixz,
        true.iyy,
        true.iyz,
        true.izz,
    ]


def test_short_run_window_is_the_whole_run() -> None:
    s = make_series(100, 2, dt_s=DT_S)  # 2 s < 5 s
    assert window_steps(s) == 100
    m = compute_metrics(s)
    err = np.linalg.norm(s.p_W - s.p_d_W, axis=1)
    assert m["tracking"]["pos_err_rms_last5s_m"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert m["window_last_s"] == pytest.approx(2.0)
    one = compute_metrics(s.truncated(1))
    assert one["steps"] == 1 and one["complete"] is False
    with pytest.raises(ValueError, match="no step"):
        compute_metrics(s.truncated(0))


def test_real_time_factor() -> None:
    s = make_series(50, 2, dt_s=DT_S)
    assert compute_metrics(s)["real_time_factor"] is None
    m = compute_metrics(s, wall_s=0.5)
    assert m["wall_s"] == 0.5
    assert m["real_time_factor"] == pytest.approx(50 * DT_S / 0.5)


def test_internal_physical_components_on_a_built_wrench() -> None:
    s = make_series(20, 2, dt_s=DT_S)
    rot = Rotation.from_quat(s.q_WO)
    e_W = rot.apply([0.0, 1.0, 0.0])  # grasp line of the synthetic grasps, world
    n_W = rot.apply([0.0, 0.0, 1.0])  # a direction normal to it
    s.F_int[:, 0, :3] = 3.0 * e_W + 4.0 * n_W
    s.F_int[:, 0, 3:] = -2.0 * e_W + 1.5 * rot.apply([1.0, 0.0, 0.0])
    phys = internal_physical(s)
    np.testing.assert_allclose(phys["squeeze"], 3.0, rtol=1e-12)
    np.testing.assert_allclose(phys["shear"], 4.0, rtol=1e-12)
    np.testing.assert_allclose(phys["torsion"], -2.0, rtol=1e-12)
    np.testing.assert_allclose(phys["bending"], 1.5, rtol=1e-12)


def test_orientation_error_is_the_rotation_vector_norm() -> None:
    s = make_series(5, 2)
    s.q_d_WO[:] = [0.0, 0.0, 0.0, 1.0]
    s.q_WO[:] = Rotation.from_rotvec([[0.0, 0.0, 0.3]] * 5).as_quat()
    np.testing.assert_allclose(orientation_error_rad(s), 0.3, rtol=1e-12)


def test_theta_true_series_from_extra() -> None:
    s = make_series(10, 2)
    assert theta_true_series(s.info, 10).shape == (10, 7)
    changed = np.tile(np.asarray(s.info.theta_true), (10, 1))
    changed[5:, 0] = 250.0  # a fault adds 50 kg at step 5
    s.info.extra["theta_true_series"] = changed.tolist()
    m = compute_metrics(s)
    assert m["estimate"]["theta_true"][0] == 250.0
    s.info.extra["theta_true_series"] = changed[:, :6].tolist()
    with pytest.raises(ValueError, match="theta_true_series"):
        compute_metrics(s)


def test_three_platforms() -> None:
    m = compute_metrics(make_series(120, 3, dt_s=DT_S))
    assert sorted(m["legs"]["per_platform"]) == ["platform1", "platform2", "platform3"]
    assert m["platforms"] == ["platform1", "platform2", "platform3"]
    assert "squeeze_final_N" in m["internal_wrench"]


def test_write_metrics_is_nested_sorted_json(tmp_path: Path) -> None:
    m = compute_metrics(make_series(60, 2, dt_s=DT_S))
    m["tracking"]["pos_err_final_m"] = float("nan")
    path = write_metrics(m, tmp_path / "metrics.json")
    text = path.read_text()
    data = json.loads(text)  # strict JSON: NaN became null
    assert "NaN" not in text
    assert data["tracking"]["pos_err_final_m"] is None
    assert isinstance(data["tracking"]["pos_err_rms_last5s_m"], float)
    assert isinstance(data["estimate"]["theta_final"], list)
    assert data["real_time_factor"] is None
    assert list(data) == sorted(data)
    assert list(data["legs"]) == sorted(data["legs"])
    assert "tracking.pos_err_final_m" not in data
