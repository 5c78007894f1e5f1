"""Online estimation of the object's inertial parameters (PHYSICS.md section 3).

The estimate ``theta_hat = [m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`` is updated from the prediction
error ``E = Y theta_hat - F*`` where ``F*`` is the measured object wrench (``G F_e`` from the
grasp sensors) and ``Y`` the regressor at the measured acceleration ("ideal" mode) or a
filtered pair ``(Y_f, F_f)`` that needs no acceleration ("filtered" mode, see
:class:`FilteredRegressor`).

Laws (``Gamma = diag(gains)``):

- ``"gradient"``: the paper's (22), ``theta_dot = -Gamma Y^T E``, explicit Euler over ``dt``.
- ``"rls"``: recursive least squares with a per-update forgetting factor ``lambda``:
  ``K = P Y^T (lambda I + Y P Y^T)^-1``, ``theta <- theta - K E``, ``P <- (P - K Y P) / lambda``.
- ``"none"``: the estimate is frozen (E is still reported).

Every update is followed by :func:`project_theta` (mass within bounds, inertia physically
consistent) and skipped while ``|E| <= dead_zone``. The gradient law projects its own estimate;
RLS keeps its unconstrained least-squares estimate (``theta_raw``) and reports the projection
of it, because a Euclidean projection inside the RLS recursion can make it diverge.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np
from coop_stewart_sim.control_config import AdaptationConfig
from coop_stewart_sim.model import _kernels as pk
from numpy.typing import ArrayLike, NDArray

from . import _kernels as ck
from .errors import ConfigError, ControlError, as_finite_array, as_finite_scalar
from .regressor import N_PARAMS, inertia_from_theta

__all__ = [
    "AdaptationConfig",
    "AdaptationState",
    "FilteredRegressor",
    "adaptation_step",
    "adaptation_step_filtered",
    "finish_gradient_update",
    "is_physically_consistent",
    "project_inertia",
    "project_theta",
]


#: Relative tolerance (times the inertia scale) of the consistency checks.
CONSISTENCY_RTOL = 1e-10
#: A projected inertia lands this far (relative to the input's scale) inside the consistent set.
_PROJECTION_MARGIN = 1e-12
_TINY = float(np.finfo(np.float64).tiny)


# --------------------------------------------------------------------------------------------
# Physical consistency and projection
# --------------------------------------------------------------------------------------------


def _tolerance(moments: NDArray[np.float64], eps: float) -> float:
    scale = max(max(abs(float(x)) for x in moments.tolist()), eps, _TINY)
    return CONSISTENCY_RTOL * scale


def _moments_consistent(moments: NDArray[np.float64], eps: float) -> bool:
    """Floors ``l_i >= eps`` and triangle inequalities ``2 l_i <= sum l``, both to ``tol``."""
    l0, l1, l2 = moments.tolist()
    return bool(ck.moments_consistent(l0, l1, l2, float(eps)))


def is_physically_consistent(
    theta: ArrayLike,
    *,
    eps: float = 0.0,
    mass_min: float = 0.0,
    mass_max: float = math.inf,
) -> bool:
    """True if ``theta`` describes a realizable rigid body.

    Mass ``> 0`` and within ``[mass_min, mass_max]``; inertia eigenvalues ``>= eps`` and principal
    moments obeying the triangle inequality (each <= sum of the other two), both to a relative
    tolerance :data:`CONSISTENCY_RTOL`.
    """
    th = as_finite_array("theta", theta, (N_PARAMS,))
    m = float(th[0])
    if not (m > 0.0 and mass_min <= m <= mass_max):
        return False
    moments = np.asarray(np.linalg.eigvalsh(inertia_from_theta(th)), dtype=np.float64)
    return _moments_consistent(moments, eps)


#: Half-spaces ``A l >= b`` of consistent principal moments: three floors ``l_i >= eps`` and
#: three triangle inequalities ``l_j + l_k - l_i >= 0``.
_MOMENT_A = np.array(
    [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [-1.0, 1.0, 1.0],
        [1.0, -1.0, 1.0],
        [1.0, 1.0, -1.0],
    ]
)


def _face_operators() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """For every linearly independent active set S of 1-3 constraints: ``Q_S`` (3, 6) with
    ``x = l + Q_S (b - A l)`` the projection of ``l`` onto ``{A_S x = b_S}`` (zero columns off
    S), stacked as (n_sets, 3, 6), and the masks (n_sets, 6)."""
    ops: list[NDArray[np.float64]] = []
    masks: list[NDArray[np.float64]] = []
    for size in (1, 2, 3):
        for active in itertools.combinations(range(6), size):
            idx = list(active)
            A_s = _MOMENT_A[idx]
            gram = A_s @ A_s.T
            if abs(float(np.linalg.det(gram))) < 1e-9:
                continue
            Q = np.zeros((3, 6))
            Q[:, idx] = A_s.T @ np.linalg.inv(gram)
            mask = np.zeros(6)
            mask[idx] = 1.0
            ops.append(Q)
            masks.append(mask)
    return np.array(ops), np.array(masks)


_FACE_Q, _FACE_MASK = _face_operators()


def _project_moments(moments: NDArray[np.float64], eps: float) -> NDArray[np.float64]:
    """Euclidean projection of principal moments onto ``{l_i >= eps, l_i <= l_j + l_k}``.

    The feasible set is a polyhedron in R^3 with six half-spaces; its projection is the closest
    feasible one among the projections onto its faces (active sets of up to three independent
    constraints). Exhaustive, exact and vectorised over the 38 faces.
    """
    if _moments_consistent(moments, eps):
        return moments.copy()
    return _project_moments_outside(moments, eps)


def _project_moments_outside(moments: NDArray[np.float64], eps: float) -> NDArray[np.float64]:
    """:func:`_project_moments` of moments known to be inconsistent."""
    # Aim a hair inside the set so that round-off of the rebuild (relative to the INPUT's
    # scale, which may be far larger than the result's) cannot push the result outside.
    l0, l1, l2 = moments.tolist()
    margin = _PROJECTION_MARGIN * max(max(abs(l0), abs(l1), abs(l2)), eps)
    b = np.array([eps, eps, eps, 0.0, 0.0, 0.0]) + margin
    residual = b - _MOMENT_A @ moments  # (6,)
    candidates = moments + np.einsum("sij,sj->si", _FACE_Q, _FACE_MASK * residual)  # (S, 3)
    tol = 1e-3 * _tolerance(moments, eps)
    feasible = (candidates @ _MOMENT_A.T >= b - tol).all(axis=1)
    if not feasible.any():  # pragma: no cover - the set is non-empty for every eps >= 0
        raise ControlError(f"inertia projection found no feasible point for moments {moments}")
    d = candidates - moments
    dist = np.where(feasible, np.sqrt(np.add.reduce(d * d, axis=1)), np.inf)  # |d| per face
    out: NDArray[np.float64] = candidates[int(dist.argmin())]
    return out


def project_inertia(inertia_b: ArrayLike, eps: float = 0.0) -> NDArray[np.float64]:
    """Closest (Frobenius) physically consistent inertia matrix to ``inertia_b`` (3, 3).

    The matrix is symmetrised, diagonalised ``I = V diag(l) V^T``, its principal moments ``l``
    are moved minimally onto ``{l_i >= eps, l_i <= l_j + l_k}`` and it is rebuilt with the same
    principal axes (for a spectral convex set this is the Frobenius projection). A consistent
    input is returned unchanged.
    """
    i_b = as_finite_array("inertia_b", inertia_b, (3, 3))
    eps = as_finite_scalar("eps", eps, minimum=0.0)
    return _project_inertia_checked_input(i_b, eps)


def _project_inertia_checked_input(i_b: NDArray[np.float64], eps: float) -> NDArray[np.float64]:
    """:func:`project_inertia` of a finite float64 (3, 3) with ``eps >= 0``."""
    sym = 0.5 * (i_b + i_b.T)
    moments, axes = np.linalg.eigh(sym)
    if _moments_consistent(moments, eps):
        return sym
    fixed = _project_moments_outside(moments, eps)
    out: NDArray[np.float64] = (axes * fixed) @ axes.T
    return 0.5 * (out + out.T)


def project_theta(theta: ArrayLike, cfg: AdaptationConfig) -> NDArray[np.float64]:
    """Project ``theta`` onto physically consistent parameters under ``cfg``.

    Mass clipped to ``[cfg.mass_min_kg, cfg.mass_max_kg]``; inertia by :func:`project_inertia` with
    floor ``cfg.eps``. Parameters that are already consistent are returned unchanged (a copy).
    """
    th = as_finite_array("theta", theta, (N_PARAMS,)).copy()
    return _project_theta_exact(th, cfg)


def _project_theta_exact(th: NDArray[np.float64], cfg: AdaptationConfig) -> NDArray[np.float64]:
    """:func:`project_theta` of a finite float64 (7,) array, modified in place."""
    th[0] = min(max(th[0], cfg.mass_min_kg), cfg.mass_max_kg)
    _, ixx, ixy, ixz, iyy, iyz, izz = th.tolist()
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments = np.asarray(np.linalg.eigvalsh(inertia), dtype=np.float64)
    if not _moments_consistent(moments, cfg.inertia_eps_kg_m2):
        p = _project_inertia_checked_input(inertia, cfg.inertia_eps_kg_m2)
        th[1:] = [p[0, 0], p[0, 1], p[0, 2], p[1, 1], p[1, 2], p[2, 2]]
    return th


# --------------------------------------------------------------------------------------------
# Filtered regressor
# --------------------------------------------------------------------------------------------


def _readonly(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.array(arr, dtype=np.float64, copy=True)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class FilteredRegressor:
    """``a/(s + a)``-filtered momentum-form regressor; no acceleration needed.

    From ``F_o = d/dt(Y1 theta) + Yg theta`` every signal is passed through ``a/(s + a)``:
    ``Y_f = a/(s+a)[d/dt Y1] + a/(s+a)[Yg]``, ``F_f = a/(s+a)[F*]``, so ``Y_f theta = F_f``.

    Discretisation (exact, zero-order hold): over a step ``[t_k, t_k + dt]`` the inputs are held
    at ``F*_k``, ``Yg_k`` and the mean derivative ``(Y1_{k+1} - Y1_k)/dt``, and each state moves
    as ``x <- phi x + (1 - phi) u`` with ``phi = exp(-a dt)``. For a plant whose object wrench
    is held over the step, momentum balance ``Y1_{k+1} theta - Y1_k theta = dt (F*_k - Yg_k
    theta)`` then gives ``Y_f theta - F_f = phi (previous mismatch) = 0`` exactly. The filter
    starts with zero states (the filter is switched on at the first sample), which satisfies
    the identity from the start: no hold-off time is needed.

    Instances are immutable; :meth:`step` returns the next one.
    """

    bandwidth: float
    dY1_f: NDArray[np.float64] = field(repr=False)
    Yg_f: NDArray[np.float64] = field(repr=False)
    F_f: NDArray[np.float64] = field(repr=False)
    Y1_held: NDArray[np.float64] = field(repr=False)
    Yg_held: NDArray[np.float64] = field(repr=False)
    F_held: NDArray[np.float64] = field(repr=False)
    elapsed: float = 0.0

    @classmethod
    def start(
        cls, bandwidth: float, Y1: ArrayLike, Yg: ArrayLike, F_star: ArrayLike
    ) -> FilteredRegressor:
        """Switch the filter on at the first sample ``(Y1, Yg, F*)`` (all filter states zero)."""
        a = as_finite_scalar("bandwidth", bandwidth, minimum=0.0, strict_minimum=True)
        zeros_y = np.zeros((6, N_PARAMS))
        return cls(
            bandwidth=a,
            dY1_f=_readonly(zeros_y),
            Yg_f=_readonly(zeros_y),
            F_f=_readonly(np.zeros(6)),
            Y1_held=_readonly(as_finite_array("Y1", Y1, (6, N_PARAMS))),
            Yg_held=_readonly(as_finite_array("Yg", Yg, (6, N_PARAMS))),
            F_held=_readonly(as_finite_array("F_star", F_star, (6,))),
        )

    def step(self, Y1: ArrayLike, Yg: ArrayLike, F_star: ArrayLike, dt: float) -> FilteredRegressor:
        """Advance by ``dt`` [s] to the new sample ``(Y1, Yg, F*)`` taken at the step's end.

        ``F*`` and ``Yg`` of the new sample are held over the NEXT step (they enter the filter
        output one call later), ``Y1`` enters now through the mean derivative.
        """
        dt = as_finite_scalar("dt", dt, minimum=0.0, strict_minimum=True)
        Y1_new = as_finite_array("Y1", Y1, (6, N_PARAMS))
        Yg_new = as_finite_array("Yg", Yg, (6, N_PARAMS))
        F_new = as_finite_array("F_star", F_star, (6,))
        return self._advance(_readonly(Y1_new), _readonly(Yg_new), _readonly(F_new), dt)

    def _advance(
        self,
        Y1: NDArray[np.float64],
        Yg: NDArray[np.float64],
        F_star: NDArray[np.float64],
        dt: float,
    ) -> FilteredRegressor:
        """:meth:`step` on checked inputs; the new sample's arrays are kept (made read-only),
        so the caller must not hold writable references to them."""
        phi = math.exp(-self.bandwidth * dt)
        gain = -math.expm1(-self.bandwidth * dt)  # 1 - phi, accurate for small a dt
        dY1_f = phi * self.dY1_f + gain * (Y1 - self.Y1_held) / dt
        Yg_f = phi * self.Yg_f + gain * self.Yg_held
        F_f = phi * self.F_f + gain * self.F_held
        for arr in (dY1_f, Yg_f, F_f, Y1, Yg, F_star):
            arr.flags.writeable = False
        return FilteredRegressor(
            bandwidth=self.bandwidth,
            dY1_f=dY1_f,
            Yg_f=Yg_f,
            F_f=F_f,
            Y1_held=Y1,
            Yg_held=Yg,
            F_held=F_star,
            elapsed=self.elapsed + dt,
        )

    @property
    def Y_f(self) -> NDArray[np.float64]:
        """Filtered regressor (6, 7)."""
        return np.asarray(self.dY1_f + self.Yg_f, dtype=np.float64)

    def pair(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(Y_f (6, 7), F_f (6,))`` with ``Y_f theta = F_f`` for the true theta."""
        return self.Y_f, np.array(self.F_f, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# State and update
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class AdaptationState:
    """State of the estimator (immutable; every step returns a new one).

    Attributes:
        theta_hat: the estimate used by the controller (7,), always physically consistent.
        theta_raw: the law's own recursion variable (7,). For the gradient law it equals
            ``theta_hat`` (projection in place). For RLS it is the unconstrained least-squares
            estimate and ``theta_hat = project_theta(theta_raw)``: a Euclidean projection
            inside the RLS recursion breaks its ``P^-1``-metric contraction and can diverge.
        cov: RLS covariance (7, 7) (kept for every law).
        filter: the :class:`FilteredRegressor` in filtered mode (None until the first sample).
        updates: number of updates applied (dead-zone and "none" steps not counted).
    """

    theta_hat: NDArray[np.float64]
    theta_raw: NDArray[np.float64]
    cov: NDArray[np.float64]
    filter: FilteredRegressor | None = None
    updates: int = 0

    @classmethod
    def initial(
        cls, theta0: ArrayLike, cfg: AdaptationConfig, *, project: bool = True
    ) -> AdaptationState:
        """Start from ``theta0`` (projected onto consistent parameters unless ``project=False``)."""
        th = as_finite_array("theta0", theta0, (N_PARAMS,))
        if project:
            th = project_theta(th, cfg)
        return cls(
            theta_hat=_readonly(th),
            theta_raw=_readonly(th),
            cov=_readonly(cfg.initial_cov),
        )


def adaptation_step(
    state: AdaptationState,
    cfg: AdaptationConfig,
    Y: ArrayLike,
    F_star: ArrayLike,
    dt: float,
) -> tuple[AdaptationState, NDArray[np.float64]]:
    """One update from the pair ``(Y (6, 7), F* (6,))``; returns ``(new_state, E)``.

    ``E = Y theta_hat - F*`` (6,) is evaluated with the estimate before the update. In ideal
    mode ``Y`` is the regressor at the measured acceleration and ``F*`` the measured object
    wrench; in filtered mode pass :meth:`FilteredRegressor.pair` (or use
    :func:`adaptation_step_filtered`). ``dt`` [s] > 0 scales the gradient law; RLS uses a
    per-update forgetting factor and ignores ``dt``. No update while the law's own prediction
    error ``|Y theta_raw - F*|`` is within ``cfg.dead_zone_N``.
    """
    Y_arr = as_finite_array("Y", Y, (6, N_PARAMS))
    F_arr = as_finite_array("F_star", F_star, (6,))
    dt = as_finite_scalar("dt", dt, minimum=0.0, strict_minimum=True)
    return _update(state, cfg, Y_arr, F_arr, dt)


def finish_gradient_update(
    state: AdaptationState,
    cfg: AdaptationConfig,
    Y: NDArray[np.float64],
    F_star: NDArray[np.float64],
    dt: float,
) -> tuple[AdaptationState, NDArray[np.float64]]:
    """The gradient law's update (paper (22), explicit Euler, then :func:`project_theta`) on
    checked float64 ``Y`` (6, 7), ``F*`` (6,) and ``dt > 0``: the compiled
    ``gradient_update``; the exact projection only when its consistency test fails."""
    theta = np.array(state.theta_hat, dtype=np.float64)
    theta_new = np.empty(N_PARAMS)
    E = np.empty(6)
    code = ck.gradient_update(
        pk.arg(Y),
        pk.arg(F_star),
        theta,
        cfg.gain_array,
        float(dt),
        cfg.dead_zone_N,
        cfg.mass_min_kg,
        cfg.mass_max_kg,
        cfg.inertia_eps_kg_m2,
        theta_new,
        E,
    )
    return gradient_result(state, cfg, code, theta_new), E


def gradient_result(
    state: AdaptationState, cfg: AdaptationConfig, code: int, theta_new: NDArray[np.float64]
) -> AdaptationState:
    """The state after the compiled ``gradient_update`` returned ``code`` and ``theta_new``:
    unchanged (0), updated (1), updated with the exact projection of the inertia (2)."""
    if code == 0:
        return state
    if code == 2:
        theta_new = project_theta(theta_new, cfg)
    theta_new.flags.writeable = False
    cov = state.cov
    if not isinstance(cov, np.ndarray) or cov.flags.writeable:
        cov = _readonly(np.asarray(cov, dtype=np.float64))
    return AdaptationState(
        theta_hat=theta_new,
        theta_raw=theta_new,
        cov=cov,
        filter=state.filter,
        updates=state.updates + 1,
    )


def _update(
    state: AdaptationState,
    cfg: AdaptationConfig,
    Y_arr: NDArray[np.float64],
    F_arr: NDArray[np.float64],
    dt: float,
) -> tuple[AdaptationState, NDArray[np.float64]]:
    """:func:`adaptation_step` on checked inputs."""
    if cfg.law == "gradient":
        return finish_gradient_update(state, cfg, Y_arr, F_arr, dt)
    theta_hat = np.asarray(state.theta_hat, dtype=np.float64)
    theta = np.asarray(state.theta_raw, dtype=np.float64)
    E = Y_arr @ theta_hat - F_arr
    E_raw = Y_arr @ theta - F_arr
    if cfg.law == "none" or math.sqrt(float(E_raw.dot(E_raw))) <= cfg.dead_zone_N:
        return state, E
    cov = np.asarray(state.cov, dtype=np.float64)
    # rls
    lam = cfg.rls_forgetting
    S = lam * np.eye(6) + Y_arr @ cov @ Y_arr.T
    K = np.linalg.solve(S, Y_arr @ cov).T  # P Y^T S^-1 (S and P symmetric)
    theta_raw = theta - K @ E_raw
    cov = (cov - K @ Y_arr @ cov) / lam
    cov = 0.5 * (cov + cov.T)
    trace = float(np.trace(cov))
    cap = cfg.rls_cov_max_trace
    if cap is not None and trace > cap:
        cov = cov * (cap / trace)
    theta_hat = project_theta(theta_raw, cfg)
    theta_hat.flags.writeable = False
    theta_raw.flags.writeable = False
    cov.flags.writeable = False
    new_state = AdaptationState(
        theta_hat=theta_hat,
        theta_raw=theta_raw,
        cov=cov,
        filter=state.filter,
        updates=state.updates + 1,
    )
    return new_state, E


def adaptation_step_filtered(
    state: AdaptationState,
    cfg: AdaptationConfig,
    Y1: ArrayLike,
    Yg: ArrayLike,
    F_star: ArrayLike,
    dt: float,
) -> tuple[AdaptationState, NDArray[np.float64]]:
    """Filtered-mode update from the momentum regressor ``Y1``, ``Yg`` and ``F*`` of this sample.

    The first call switches the filter on and applies no update (E = 0); later calls advance the
    filter by ``dt`` and apply :func:`adaptation_step` to its pair. Raises ConfigError unless
    ``cfg.regressor == "filtered"``.
    """
    if cfg.regressor != "filtered":
        raise ConfigError(
            f"regressor: {cfg.regressor!r}, adaptation_step_filtered needs 'filtered'"
        )
    if state.filter is None:
        flt = FilteredRegressor.start(cfg.filter_rad_s, Y1, Yg, F_star)
        return replace(state, filter=flt), np.zeros(6)
    flt = state.filter.step(Y1, Yg, F_star, dt)
    Y_f, F_f = flt.pair()
    new_state, E = adaptation_step(replace(state, filter=flt), cfg, Y_f, F_f, dt)
    return new_state, E
