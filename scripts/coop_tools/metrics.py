"""Metrics of a run: pure functions of a :class:`RunSeries`, SI units, JSON-ready.

:func:`compute_metrics` returns a nested dict (``metrics["tracking"]["pos_err_final_m"]``);
:class:`MetricsAccumulator` gives the same of a run streamed block by block (memory flat in the
duration); :func:`write_metrics` writes it as JSON. "last 5 s" means the last
:func:`window_steps` steps: ``min(K, round(5 s / dt))``, i.e. the whole run when it is shorter
than 5 s. Orientation errors are rotation-vector norms ``|log(R R_d^T)|`` (PHYSICS.md section
4); the internal wrench's physical components are those of PHYSICS.md section 2 for grasp 1
against grasp 2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from coop_tools.series import RunInfo, RunSeries

__all__ = [
    "LAST_WINDOW_S",
    "MetricsAccumulator",
    "compute_metrics",
    "euler_zyx_rad",
    "internal_physical",
    "jsonable",
    "orientation_error_rad",
    "position_error_m",
    "stroke_margin_m",
    "theta_true_series",
    "window_steps",
    "write_metrics",
]

F64 = NDArray[np.float64]

#: Length of the final window of the "..._last5s" metrics (s).
LAST_WINDOW_S = 5.0
#: Names and units of theta = [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (inertia matrix entries).
THETA_NAMES = ("m", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
THETA_UNITS = ("kg", "kg m^2", "kg m^2", "kg m^2", "kg m^2", "kg m^2", "kg m^2")
N_THETA = 7


def theta_true_series(info: RunInfo, n_steps: int) -> F64:
    """True parameters at every step, (n_steps, 7).

    ``info.extra["theta_true_series"]`` ((K, 7), e.g. when a fault changes the load) if present,
    else ``info.theta_true`` at every step.

    Raises:
        ValueError: the series has another shape or fewer than ``n_steps`` rows.
    """
    raw = info.extra.get("theta_true_series")
    if raw is None:
        return np.tile(np.asarray(info.theta_true, dtype=np.float64), (n_steps, 1))
    arr = np.asarray(raw, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != N_THETA or arr.shape[0] < n_steps:
        raise ValueError(
            f"RunInfo.extra['theta_true_series'] has shape {arr.shape}, expected ({n_steps}, 7)"
        )
    return arr[:n_steps].copy()


def window_steps(series: RunSeries, seconds: float = LAST_WINDOW_S) -> int:
    """Number of final steps that make the last ``seconds`` (at least 1, at most all)."""
    return int(min(series.n_steps, max(1, round(seconds / series.info.dt_s))))


def position_error_m(series: RunSeries) -> F64:
    """``|p - p_d|`` per step (K,), m."""
    return np.asarray(np.linalg.norm(series.p_W - series.p_d_W, axis=1), dtype=np.float64)


def orientation_error_rad(series: RunSeries) -> F64:
    """``|log(R R_d^T)|`` per step (K,), rad."""
    from scipy.spatial.transform import Rotation  # here: its import takes 0.7 s

    err = Rotation.from_quat(series.q_WO) * Rotation.from_quat(series.q_d_WO).inv()
    return np.asarray(np.linalg.norm(err.as_rotvec().reshape(-1, 3), axis=1), dtype=np.float64)


def euler_zyx_rad(q_xyzw: F64) -> F64:
    """Z-Y-X angles ``[alpha (yaw), beta (pitch), gamma (roll)]`` per row (K, 3), unwrapped."""
    from scipy.spatial.transform import Rotation  # here: its import takes 0.7 s

    angles = Rotation.from_quat(q_xyzw).as_euler("ZYX").reshape(-1, 3)
    return np.asarray(np.unwrap(angles, axis=0), dtype=np.float64)


def stroke_margin_m(series: RunSeries) -> F64:
    """``min(l - l_min, l_max - l)`` per step, platform and leg (K, N, 6), m; < 0 outside."""
    l_min = np.asarray(series.info.leg_min_m, dtype=np.float64)[None, :, None]
    l_max = np.asarray(series.info.leg_max_m, dtype=np.float64)[None, :, None]
    return np.asarray(
        np.minimum(series.leg_length - l_min, l_max - series.leg_length), dtype=np.float64
    )


def internal_physical(series: RunSeries, a: int = 0, b: int = 1) -> dict[str, F64]:
    """PHYSICS.md section 2 components of the internal wrench at grasp ``a`` against ``b``.

    With ``e = (r_b - r_a) / |r_b - r_a|`` (``r_i = R r_i_b``) and ``F_int`` of grasp ``a``:
    ``squeeze = e . f`` (N, > 0 pushes towards grasp b), ``shear = |(I - e e^T) f|`` (N),
    ``torsion = e . tau`` (N m), ``bending = |(I - e e^T) tau|`` (N m); each (K,).

    Raises:
        ValueError: the two grasps coincide.
    """
    from scipy.spatial.transform import Rotation  # here: its import takes 0.7 s

    r_O = np.asarray(series.info.grasp_O_m, dtype=np.float64)
    d_O = r_O[b] - r_O[a]
    if np.linalg.norm(d_O) == 0.0:
        raise ValueError(f"grasps {a + 1} and {b + 1} coincide at {r_O[a].tolist()} m")
    e_O = d_O / np.linalg.norm(d_O)
    e = Rotation.from_quat(series.q_WO).apply(e_O).reshape(-1, 3)
    f = series.F_int[:, a, :3]
    tau = series.F_int[:, a, 3:]
    squeeze = np.einsum("ki,ki->k", e, f)
    torsion = np.einsum("ki,ki->k", e, tau)
    return {
        "squeeze": squeeze,
        "shear": np.linalg.norm(f - squeeze[:, None] * e, axis=1),
        "torsion": torsion,
        "bending": np.linalg.norm(tau - torsion[:, None] * e, axis=1),
    }


def _rms(x: F64) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def compute_metrics(series: RunSeries, *, wall_s: float | None = None) -> dict[str, Any]:
    """Metrics of one run (nested dict, SI units; see the module docstring for "last 5 s"):
    a :class:`MetricsAccumulator` given the whole series as one block.

    ``wall_s`` is the wall-clock time the run took; without it ``real_time_factor`` is None.

    Raises:
        ValueError: the series has no step; two grasps coincide.
    """
    acc = MetricsAccumulator(series.info)
    acc.update(series, 0)
    return acc.result(wall_s=wall_s)


class MetricsAccumulator:
    """The metrics of :func:`compute_metrics` of a run handed over block by block.

    :meth:`update` takes steps ``k0 ..`` in order; it keeps running extrema and counts, the
    last row, and the per-step quantities of the final window only (``round(5 s / dt)`` steps),
    so memory does not grow with the run. :meth:`result` gives exactly the dict that
    :func:`compute_metrics` gives of the whole series.
    """

    def __init__(self, info: RunInfo) -> None:
        self.info = info
        self.steps = 0
        N = len(info.platforms)
        self._window = int(max(1, round(LAST_WINDOW_S / info.dt_s)))
        self._tail: dict[str, F64] = {}
        self._theta_final: F64 | None = None
        self._ext: dict[str, Any] = {}  # running min / max
        self._count = {"over_continuous": 0, "saturated": 0}
        self._f_cont = np.asarray(info.force_continuous_N, dtype=np.float64)[None, :, None]
        r_O = np.asarray(info.grasp_O_m, dtype=np.float64)
        self._physical = N >= 2 and bool(np.linalg.norm(r_O[1] - r_O[0]) != 0.0)

    def update(self, block: RunSeries, k0: int) -> None:
        """Take steps ``k0 .. k0 + block.n_steps - 1`` (row 0 of ``block`` is step ``k0``).

        Raises:
            ValueError: ``k0`` is not the next step.
        """
        if k0 != self.steps:
            raise ValueError(f"block starts at step {k0}, expected step {self.steps}")
        if block.n_steps == 0:
            return
        self.steps += block.n_steps
        err = block.int_meas - block.int_ref
        per_step: dict[str, F64] = {
            "pos_err": position_error_m(block),
            "ori_err": orientation_error_rad(block),
            "f_int": np.linalg.norm(block.F_int[:, :, :3], axis=2),  # (K, N)
            "m_int": np.linalg.norm(block.F_int[:, :, 3:], axis=2),
            "err_f": np.linalg.norm(err[:, :, :3], axis=2),
            "err_m": np.linalg.norm(err[:, :, 3:], axis=2),
        }
        if self._physical:
            phys = internal_physical(block, 0, 1)
            per_step.update({f"phys_{k}": v for k, v in phys.items()})
        for name, value in per_step.items():
            old = self._tail.get(name)
            joined = value if old is None else np.concatenate([old, value])
            self._tail[name] = joined[-self._window :].copy()
        self._theta_final = np.array(block.theta_hat[-1], dtype=np.float64)

        margin = stroke_margin_m(block)
        force = block.leg_force
        self._extreme("force_min", np.minimum, force.min())
        self._extreme("force_max", np.maximum, force.max())
        self._extreme("force_abs_max", np.maximum, np.abs(force).max())
        self._extreme("length_min", np.minimum, block.leg_length.min())
        self._extreme("length_max", np.maximum, block.leg_length.max())
        self._extreme("margin_min", np.minimum, margin.min())
        self._extreme("cond_max", np.maximum, block.cond_H.max())
        self._extreme("margin_min_i", np.minimum, margin.min(axis=(0, 2)))
        self._extreme("force_abs_max_i", np.maximum, np.abs(force).max(axis=(0, 2)))
        self._extreme("cond_max_i", np.maximum, block.cond_H.max(axis=0))
        self._count["over_continuous"] += int(
            np.count_nonzero(np.any(np.abs(force) > self._f_cont, axis=(1, 2)))
        )
        self._count["saturated"] += int(np.count_nonzero(np.any(block.saturated, axis=(1, 2))))

    def _extreme(self, name: str, pick: Any, value: Any) -> None:
        old = self._ext.get(name)
        self._ext[name] = value if old is None else pick(old, value)

    def result(self, *, wall_s: float | None = None, info: RunInfo | None = None) -> dict[str, Any]:
        """The metrics of the steps so far. ``info``: the run's final description (when the
        true parameters are only known at the end: ``theta_true_series``), else the one given
        to the constructor.

        Raises:
            ValueError: no step was handed over; two grasps coincide.
        """
        info = self.info if info is None else info
        K, N = self.steps, len(info.platforms)
        if K == 0:
            raise ValueError("RunSeries has no step")
        if N >= 2 and not self._physical:
            r = info.grasp_O_m[0]
            raise ValueError(f"grasps 1 and 2 coincide at {list(r)} m")
        n_win = int(min(K, self._window))
        duration = K * info.dt_s
        tail, ext, count = self._tail, self._ext, self._count

        pos_err, ori_err = tail["pos_err"], tail["ori_err"]
        f_int, m_int = tail["f_int"], tail["m_int"]
        internal: dict[str, Any] = {
            "force_max_last5s_N": float(f_int.max()),
            "moment_max_last5s_Nm": float(m_int.max()),
            "force_final_N": float(f_int[-1].max()),
            "moment_final_Nm": float(m_int[-1].max()),
            "error_force_max_last5s_N": float(tail["err_f"].max()),
            "error_moment_max_last5s_Nm": float(tail["err_m"].max()),
        }
        if N >= 2:
            sq, sh = tail["phys_squeeze"], tail["phys_shear"]
            to, be = tail["phys_torsion"], tail["phys_bending"]
            internal.update(
                {
                    "squeeze_final_N": float(sq[-1]),
                    "squeeze_mean_last5s_N": float(sq.mean()),
                    "squeeze_max_abs_last5s_N": float(np.abs(sq).max()),
                    "shear_final_N": float(sh[-1]),
                    "shear_max_last5s_N": float(sh.max()),
                    "torsion_final_Nm": float(to[-1]),
                    "torsion_max_abs_last5s_Nm": float(np.abs(to).max()),
                    "bending_final_Nm": float(be[-1]),
                    "bending_max_last5s_Nm": float(be.max()),
                }
            )

        theta_true = theta_true_series(info, K)[-1]
        theta_final = self._theta_final
        assert theta_final is not None
        I_true = _inertia_matrix(theta_true)
        I_final = _inertia_matrix(theta_final)
        I_norm = float(np.linalg.norm(I_true))
        estimate = {
            "theta_final": theta_final.tolist(),
            "theta_true": theta_true.tolist(),
            "theta_err_final": (theta_final - theta_true).tolist(),
            "mass_err_final_rel": abs(float(theta_final[0] - theta_true[0])) / abs(theta_true[0])
            if theta_true[0] != 0.0
            else None,
            "inertia_err_final_rel": float(np.linalg.norm(I_final - I_true)) / I_norm
            if I_norm > 0.0
            else None,
        }

        legs = {
            "force_min_N": float(ext["force_min"]),
            "force_max_N": float(ext["force_max"]),
            "force_abs_max_N": float(ext["force_abs_max"]),
            "force_over_continuous_steps": int(count["over_continuous"]),
            "length_min_m": float(ext["length_min"]),
            "length_max_m": float(ext["length_max"]),
            "stroke_margin_min_m": float(ext["margin_min"]),
            "saturated_steps": int(count["saturated"]),
            "per_platform": {
                name: {
                    "stroke_margin_min_m": float(ext["margin_min_i"][i]),
                    "force_abs_max_N": float(ext["force_abs_max_i"][i]),
                    "cond_H_max": float(ext["cond_max_i"][i]),
                }
                for i, name in enumerate(info.platforms)
            },
        }

        return {
            "scenario": info.scenario,
            "law": info.law,
            "mode": info.mode,
            "platforms": list(info.platforms),
            "dt_s": float(info.dt_s),
            "duration_s": float(duration),
            "steps": int(K),
            "steps_requested": int(info.steps),
            "complete": bool(K >= info.steps),
            "window_last_s": float(n_win * info.dt_s),
            "wall_s": None if wall_s is None else float(wall_s),
            "real_time_factor": duration / wall_s if wall_s else None,
            "tracking": {
                "pos_err_final_m": float(pos_err[-1]),
                "pos_err_rms_last5s_m": _rms(pos_err),
                "pos_err_max_last5s_m": float(pos_err.max()),
                "ori_err_final_rad": float(ori_err[-1]),
                "ori_err_rms_last5s_rad": _rms(ori_err),
                "ori_err_max_last5s_rad": float(ori_err.max()),
            },
            "internal_wrench": internal,
            "estimate": estimate,
            "legs": legs,
            "cond_H_max": float(ext["cond_max"]),
        }


def _inertia_matrix(theta: F64) -> F64:
    _, ixx, ixy, ixz, iyy, iyz, izz = (float(x) for x in theta)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars as plain lists and floats, NaN/inf as None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN or inf
    return value


def write_metrics(metrics: dict[str, Any], path: Path | str) -> Path:
    """Write ``metrics`` as JSON (nested objects, sorted keys, NaN/inf as null). Returns path."""
    path = Path(path)
    text = json.dumps(jsonable(metrics), sort_keys=True, indent=2, allow_nan=False)
    path.write_text(text + "\n", encoding="utf-8")
    return path
