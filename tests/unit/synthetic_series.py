"""A synthetic RunSeries for the bag, metrics and analysis tests: analytic motion, seeded noise.

Nothing here is physically consistent (the wrenches do not move the object); it only has to fill
every field with distinct, finite, known values of the right shape and frame.
"""

from __future__ import annotations

import numpy as np
from coop_tools.series import RunInfo, RunSeries
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

LEG_MIN_M = 1.74
LEG_MAX_M = 3.04
THETA_TRUE = (200.0, 38.0, 0.0, 0.0, 17.0, 0.0, 54.0)
THETA_0 = (150.0, 30.0, 2.0, -1.0, 25.0, 0.5, 40.0)
GRASPS_O_M = ((0.0, -1.10, -0.10), (0.0, 1.10, -0.10), (0.9, 0.0, -0.10), (-0.9, 0.0, -0.10))


def make_series(
    n_steps: int = 300,
    n_platforms: int = 2,
    *,
    dt_s: float = 0.02,
    seed: int = 0,
    R_OG: NDArray[np.float64] | None = None,
    law: str = "paper",
    scenario: str = "synthetic",
) -> RunSeries:
    """``n_steps`` steps of ``n_platforms`` platforms at ``dt_s``; ``R_OG`` goes to info.extra."""
    rng = np.random.default_rng(seed)
    names = tuple(f"platform{i + 1}" for i in range(n_platforms))
    extra: dict[str, object] = {"generator": "tests/unit/synthetic_series.py", "seed": seed}
    if R_OG is not None:
        extra["R_OG"] = np.asarray(R_OG).tolist()
    info = RunInfo(
        scenario=scenario,
        law=law,
        dt_s=dt_s,
        duration_s=n_steps * dt_s,
        steps=n_steps,
        platforms=names,
        grasp_O_m=GRASPS_O_M[:n_platforms],
        leg_min_m=(LEG_MIN_M,) * n_platforms,
        leg_max_m=(LEG_MAX_M,) * n_platforms,
        force_continuous_N=(2000.0,) * n_platforms,
        force_peak_N=(3000.0,) * n_platforms,
        theta_true=THETA_TRUE,
        mode="embedded",
        scenario_yaml=f"name: {scenario}\nduration_s: {n_steps * dt_s}\n",
        extra=extra,
    )
    s = RunSeries.allocate(info, n_steps)
    K, N = n_steps, n_platforms
    t = np.arange(K) * dt_s
    s.t[:] = t
    s.p_W[:] = np.stack(
        [0.1 * np.sin(0.5 * t), 0.05 * np.sin(t), 1.0 + 0.05 * np.sin(1.5 * t)], axis=1
    )
    s.v_W[:] = np.stack([0.05 * np.cos(0.5 * t), 0.05 * np.cos(t), 0.075 * np.cos(1.5 * t)], axis=1)
    phi = np.stack([0.05 * np.sin(1.3 * t), 0.04 * np.sin(1.7 * t), 0.3 * np.sin(0.4 * t)], axis=1)
    s.q_WO[:] = Rotation.from_rotvec(phi).as_quat()
    s.w_W[:] = np.stack(
        [0.065 * np.cos(1.3 * t), 0.068 * np.cos(1.7 * t), 0.12 * np.cos(0.4 * t)], axis=1
    )
    s.acc_W[:] = rng.normal(0.0, 0.3, (K, 6))
    decay = np.exp(-t / 1.5)[:, None]
    s.p_d_W[:] = s.p_W + decay * np.array([0.02, -0.01, 0.015]) + 1e-4 * rng.normal(size=(K, 3))
    phi_d = phi + decay * np.array([0.01, 0.02, -0.015]) + 1e-4 * rng.normal(size=(K, 3))
    s.q_d_WO[:] = Rotation.from_rotvec(phi_d).as_quat()
    s.F_e[:] = rng.normal(0.0, 500.0, (K, N, 6))
    s.F_int[:] = rng.normal(0.0, 100.0, (K, N, 6))
    s.wrench_cmd[:] = rng.normal(0.0, 800.0, (K, 6))
    theta_true, theta_0 = np.asarray(THETA_TRUE), np.asarray(THETA_0)
    s.theta_hat[:] = theta_true + (theta_0 - theta_true) * np.exp(-t / 2.0)[:, None]
    phase = rng.uniform(0.0, 2.0 * np.pi, (N, 6))
    s.leg_length[:] = 2.39 + 0.6 * np.sin(0.7 * t[:, None, None] + phase)
    s.leg_length[K // 2, N - 1, 2] = LEG_MAX_M + 0.01  # one sample outside the stroke
    s.leg_velocity[:] = 0.42 * np.cos(0.7 * t[:, None, None] + phase)
    s.leg_force[:] = rng.normal(0.0, 900.0, (K, N, 6))
    s.leg_motion[:] = rng.normal(0.0, 800.0, (K, N, 6))
    s.leg_internal[:] = rng.normal(0.0, 100.0, (K, N, 6))
    s.saturated[:] = rng.random((K, N, 6)) < 0.01
    s.cond_H[:] = 8.0 + 4.0 * np.sin(0.3 * t)[:, None] + rng.uniform(0.0, 1.0, (K, N))
    s.cond_H[K // 3, 0] = 150.0  # one sample over the warning threshold
    s.contrib_inertia[:] = rng.normal(0.0, 50.0, (K, N, 6, 6))
    s.contrib_bias[:] = rng.normal(0.0, 300.0, (K, N, 6))
    s.v_cmd[:] = rng.normal(0.0, 1.0, (K, 6))
    s.int_ref[:] = rng.normal(0.0, 50.0, (K, N, 6))
    s.int_meas[:] = rng.normal(0.0, 50.0, (K, N, 6))
    s.int_out[:] = rng.normal(0.0, 50.0, (K, N, 6))
    return s
